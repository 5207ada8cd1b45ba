"""Pinhole depth signs the images contradict, flipped after the refinement
(posefit.solvers.sign_repair)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import posefit.solvers.fit as fit_module
from posefit.model import Camera
from posefit.report import build_report, format_summary
from posefit.solvers.fit import solve_fit
from posefit.solvers.sign_repair import passing_frames, stretches
from scenes import TREE, first_frame_hints, mpjpe, scene, signs_of

PINHOLE = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, root_depth=3.0)


def test_misses_are_grouped_into_stretches_and_passings_are_depth_minima():
    bad = np.zeros(30, dtype=bool)
    bad[[2, 3, 4, 10, 12, 13, 20]] = True  # 10..13 with a gap of one: one stretch
    assert stretches(bad) == [(2, 4), (10, 13)]
    assert stretches(np.zeros(5, dtype=bool)) == []
    mag = np.array([0.9, 0.4, 0.2, 0.3, 0.8, 0.7, 0.6, 0.9, 0.95])
    assert passing_frames(mag).tolist() == [2]  # the dip at frame 6 stays far from the plane


def _wrong_stretch(monkeypatch, k: int) -> dict:
    """Make the sign stage mirror segment ``k`` between two of its plane passings (after
    frame 20, at least 15 frames apart), as a misjudged pair of crossings would."""
    state: dict = {}
    choose = fit_module.choose_branches

    def wrong(D, mag, *args, **kwargs):
        branches = choose(D, mag, *args, **kwargs)
        at = passing_frames(mag[:, k])
        lo = int(at[at > 20][0])
        hi = int(at[at > lo + 15][0])
        state["span"] = (lo, hi)
        branches.signs = branches.signs.copy()
        branches.signs[lo : hi + 1, k] *= -1
        return branches

    monkeypatch.setattr(fit_module, "choose_branches", wrong)
    return state


def test_a_thigh_mirrored_over_a_stretch_is_flipped_back(monkeypatch):
    tracks, config, xyz, _ = scene(TREE, F=120, camera=PINHOLE, seed=0, noise=0.5)
    sk = config.skeleton
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, sk))
    k = [s.child for s in sk.segments].index("knee_r")
    state = _wrong_stretch(monkeypatch, k)
    truth = signs_of(xyz, sk)
    kept = solve_fit(tracks, config, sign_repair=False)
    fixed = solve_fit(tracks, config)
    lo, hi = state["span"]
    assert (kept.signs[lo : hi + 1, k] != truth[lo : hi + 1, k]).mean() > 0.8
    assert (fixed.signs[:, k] != truth[:, k]).sum() <= 3
    assert mpjpe(xyz, fixed.poses.xyz) < 0.5 * mpjpe(xyz, kept.poses.xyz)
    [flip] = fixed.info["sign_repair"]
    assert flip["segment"] == "hip_r-knee_r" and flip["gain_px2"] > 1000
    assert abs(flip["first"] - lo) <= 1 and abs(flip["last"] - hi) <= 1
    runs = fixed.info["signs"]["hip_r-knee_r"]["runs"]
    assert [r["by"] for r in runs if r["first"] <= lo + 1 and r["last"] >= hi - 1] == [
        "reprojection"
    ]
    assert all(r["by"] != "hint" or r["first"] == 0 for r in runs)  # the hint is at frame 0
    assert kept.info["sign_repair"] == []
    summary = format_summary(build_report(tracks, config, fixed))
    line = next(x for x in summary.splitlines() if x.startswith("signs flipped (the images)"))
    assert line.endswith(f"1: hip_r-knee_r {flip['first']}..{flip['last']}")
    assert "signs flipped" not in format_summary(build_report(tracks, config, kept))


def test_nothing_is_flipped_where_the_fit_misses_nothing():
    tracks, config, xyz, _ = scene(TREE, F=120, camera=PINHOLE, seed=0, noise=1.0)
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))
    result = solve_fit(tracks, config)
    assert result.info["sign_repair"] == []
    assert all(w["objective_px2"] > 0 for w in result.info["windows"])


def test_an_orthographic_fit_is_never_repaired(monkeypatch):
    # a mirror image reprojects exactly there: nothing to judge by, so nothing is tried
    tracks, config, xyz, _ = scene(TREE, F=120, seed=0, noise=0.5)
    sk = config.skeleton
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, sk))
    _wrong_stretch(monkeypatch, [s.child for s in sk.segments].index("knee_r"))
    assert solve_fit(tracks, config).info["sign_repair"] == []


def test_the_cmu_walk_through_a_pinhole_gets_its_mirrored_thigh_back(mocap_dir):
    # 131_01 from BVH frame 300 seen side-on through a pinhole at 5 m (bench/accuracy.py's
    # window), 1 px, frame-0 hints: the sign stage judges the right thigh's crossings at
    # frames 2 and 46 touches, and the knee and ankle then miss by about 7 px there
    from posefit.metrics import mpjpe_per_marker_mm
    from posefit.mocap import load_clip
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(load_clip(mocap_dir / "scaled_131_01.bvh"), "side", sigma=1.0, start=300,
                     seed=3)  # fmt: skip
    config = sc.config(given=True, hints=sc.truth_hints(0))
    knee = sc.skeleton.markers.index("right_knee")
    truth = sc.ray_signs()[:, knee - 1]
    errors = []
    for on in (False, True):
        result = solve_fit(sc.tracks, config, sign_repair=on)
        wrong = int((result.signs[:, knee - 1] != truth).sum())
        errors.append((mpjpe_per_marker_mm(sc.truth.xyz, result.poses.xyz)[knee], wrong))
    (knee_before, wrong_before), (knee_after, wrong_after) = errors
    assert wrong_before > 60 and wrong_after < wrong_before - 35
    assert knee_after < 0.5 * knee_before


def test_an_accepted_flip_solves_again_only_the_windows_it_changes(monkeypatch):
    # splicing the earlier solution into the windows a flip leaves alone must give what
    # solving every window again gives (the windows are independent problems)
    from posefit.solvers import sign_repair

    tracks, config, xyz, _ = scene(TREE, F=160, camera=PINHOLE, seed=0, noise=0.5)
    sk = config.skeleton
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, sk))
    _wrong_stretch(monkeypatch, [s.child for s in sk.segments].index("knee_r"))
    refine = sign_repair.refine_windows
    spliced = []

    def checked(*args, previous=None, changed=None, **kwargs):
        out = refine(*args, previous=previous, changed=changed, **kwargs)
        if previous is not None:
            full = refine(*args, **kwargs)
            kept = [w for w, p in zip(out[3], previous[3], strict=True) if w is p]
            spliced.append((changed.sum(), len(kept), len(out[3])))
            np.testing.assert_allclose(out[1], full[1], atol=1e-9)
            np.testing.assert_allclose(out[0], full[0], atol=1e-12)
            assert [w["objective_px2"] for w in out[3]] == pytest.approx(
                [w["objective_px2"] for w in full[3]], rel=1e-9
            )
        return out

    monkeypatch.setattr(sign_repair, "refine_windows", checked)
    fit = solve_fit(tracks, config)
    assert fit.info["sign_repair"], "the mirrored knee was not flipped back"
    assert spliced and all(0 < kept < total for _, kept, total in spliced)
