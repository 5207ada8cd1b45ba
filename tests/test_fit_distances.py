"""Distance limits in the refinement: they hold a marker never seen where its sibling pins
it (the far hip seen side-on), so the markers beyond it are reconstructed."""

from __future__ import annotations

import dataclasses

import numpy as np

from posefit.solvers.fit import held_by_distance, solve_fit
from posefit.solvers.limits import parse_limits
from scenes import TREE, directions, first_frame_hints, mpjpe, scene, skeleton_of

HIPS = {"type": "distance", "between": ["hip_l", "hip_r"], "distance": 0.24}


def _hips_on_one_bone(F: int = 120, seed: int = 0, noise: float = 0.5):
    """TREE with the two hips on one line through the pelvis (as configs/body17.toml's),
    the right hip never seen."""
    sk = skeleton_of(TREE)
    d = directions(F, len(sk.segments), seed)
    hip_r, hip_l = sk.markers.index("hip_r") - 1, sk.markers.index("hip_l") - 1
    d[:, hip_r] = -d[:, hip_l]
    tracks, config, xyz, _ = scene(TREE, F=F, seed=seed, d=d, noise=noise)
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, sk))
    uv = tracks.uv.copy()
    uv[:, hip_r + 1] = np.nan
    weight = tracks.weight.copy()
    weight[:, hip_r + 1] = 0.0
    return dataclasses.replace(tracks, uv=uv, weight=weight), config, xyz, sk


def test_a_distance_pins_a_sibling_on_the_line_through_their_parent_only():
    sk = skeleton_of(TREE)
    seen = np.ones((4, sk.n_markers), dtype=bool)
    seen[2, sk.markers.index("hip_l")] = False

    def pinned(table):
        limits = parse_limits([table], sk, source="t.toml")
        return [
            (sk.markers[m], sk.markers[j], f) for m, j, f, _ in held_by_distance(seen, limits, sk)
        ]

    got = pinned(HIPS)
    assert [(m, j) for m, j, _ in got] == [("hip_l", "hip_r"), ("hip_r", "hip_l")]
    # hip_r is pinned where hip_l (and the pelvis) are seen
    assert got[1][2].tolist() == [True, True, False, True]
    # 0.15 m apart: 77 degrees at the pelvis, a circle of 0.094 m: not pinned
    assert pinned({**HIPS, "distance": 0.15}) == []
    # not siblings: a distance between a hip and a knee pins nothing
    assert pinned({"type": "distance", "between": ["hip_l", "knee_r"], "distance": 0.3}) == []


def test_a_hip_never_seen_is_placed_by_its_distance_and_its_leg_reconstructed():
    tracks, config, xyz, sk = _hips_on_one_bone()
    leg = [sk.markers.index(m) for m in ("hip_r", "knee_r", "ankle_r")]
    without = solve_fit(tracks, config)
    assert np.isnan(without.poses.xyz[:, leg]).all()  # never seen: left empty, as before
    assert any("marker never seen: hip_r (and knee_r, ankle_r" in w for w in without.warnings)
    held = dataclasses.replace(config, options={**config.options, "limits": [HIPS]})
    fit = solve_fit(tracks, held)
    assert np.isfinite(fit.poses.xyz).all()
    assert any("hip_r: placed by its distance to hip_l" in w for w in fit.warnings)
    # read at the left hip's mirror image: about as good as seen (3.4 mm with it seen;
    # read from its filled-in guess instead, the thigh mirrored: 84.6 mm)
    err = np.linalg.norm(fit.poses.xyz - xyz, axis=-1) * 1000  # mm
    assert np.median(err[:, leg]) < 8.0
    assert mpjpe(fit.poses.xyz, xyz) < 0.008


def test_the_sign_report_names_where_the_refinement_moved_a_segment_across_the_plane():
    # CMU 131_01 side-on, 1 px, configs/body17.toml: the sign stage chose the left hip
    # "toward" in frames 38-47 while the hip distance held it opposite the right hip, and
    # the refinement moved it across (0.7 of its length the other way): the runs, the sign
    # stage's, then disagreed with the written result with no word. Every frame where the
    # result's sign differs from its run's, out of the plane band, is now listed.
    import os
    from pathlib import Path

    import pytest

    import posefit
    from posefit.mocap import load_clip
    from posefit.synthetic import mocap_scene

    repo = Path(__file__).resolve().parents[1]
    path = Path(os.environ.get("POSEFIT_MOCAP", repo.parent / "shared" / "mocap"))
    path = path / "scaled_131_01.bvh"
    if not path.exists():
        pytest.skip(f"{path} not present")
    sc = mocap_scene(load_clip(path), "side_ortho", sigma=1.0, n_frames=150)
    config = posefit.load_config(repo / "configs" / "body17.toml")
    result = posefit.solve(sc.tracks, config)
    sk = config.skeleton
    across = {}
    for k, seg in enumerate(sk.segments):
        name = f"{seg.parent}-{seg.child}"
        entry = result.info["signs"][name]
        run_sign = np.zeros(result.signs.shape[0], dtype=int)
        for run in entry["runs"]:
            run_sign[run["first"] : run["last"] + 1] = 1 if run["sign"] == "toward" else -1
        listed = np.zeros_like(run_sign, dtype=bool)
        for a, b in entry["refined_across"]:
            listed[a : b + 1] = True
        v = result.poses.xyz[:, k + 1] - result.poses.xyz[:, sk.parents[k]]
        out_of_band = np.abs(v[:, 2]) / sk.lengths[k] >= result.info["plane_band"][name]
        differ = (result.signs[:, k] != run_sign) & out_of_band
        assert not (differ & ~listed).any(), seg
        across[seg.child] = entry["refined_across"]
    assert across["left_hip"]  # the case that was found
