"""Missing data, weights, outliers, Ipopt failures: never a crash, never a silent bad frame."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import posefit.solvers.fit as fit_module
from posefit.model import Tracks
from posefit.skeleton import segment_vectors
from posefit.solvers.fit import solve_fit
from scenes import ARM, TREE, first_frame_hints, mpjpe, scene, signs_of


def hinted(config, xyz):
    return dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))


def drop(tracks, mask):
    """Tracks with the (F, M) ``mask`` entries missing."""
    uv = tracks.uv.copy()
    uv[mask] = np.nan
    weight = np.where(mask, 0.0, tracks.weight)
    return Tracks(tracks.markers, tracks.frames, uv, weight)


def _ancestors(parents, m):
    while m > 0:
        m = int(parents[m - 1])
        yield m


def test_missing_markers_and_a_missing_root_are_filled_by_the_fit():
    tracks, config, xyz, _ = scene(TREE, F=150, scale=300.0)
    rng = np.random.default_rng(5)
    mask = rng.random(tracks.weight.shape) < 0.05
    mask[40:55, 0] = True  # the root unseen for 15 frames
    result = solve_fit(drop(tracks, mask), hinted(config, xyz))
    assert set(result.status) == {"ok"}
    # A marker is reconstructed where it, or something beyond it in the tree, is seen; a
    # missing marker with nothing seen beyond it would be guessed from smoothness: empty.
    parents = config.skeleton.parents
    expected = np.zeros(mask.shape, dtype=bool)
    expected[:, 0] = True
    for m in range(mask.shape[1]):
        expected[~mask[:, m], m] = True
        for a in _ancestors(parents, m):
            expected[~mask[:, m], a] = True
    got = np.isfinite(result.poses.xyz).all(axis=-1)
    np.testing.assert_array_equal(got, expected)
    assert (~expected).sum() > 0  # the scene does test the rule
    assert any("left empty" in w for w in result.warnings)
    assert mpjpe(result.poses.xyz, xyz) < 3e-3
    assert mpjpe(result.poses.xyz[40:55], xyz[40:55]) < 5e-3


def test_a_plane_crossing_inside_a_tracking_gap_is_still_judged():
    # the elbow unseen for frames 50-59 while the upper arm crosses the image plane (frame
    # 57): the filled-in elbow made the segment look far from the plane there, so no event
    # was judged and the upper arm stayed mirrored for the remaining 60 frames
    tracks, config, xyz, _ = scene(ARM, F=120, seed=0, noise=0.5)
    truth = signs_of(xyz, config.skeleton)
    assert truth[49, 0] != truth[60, 0]  # the crossing is in the gap
    uv = tracks.uv.copy()
    uv[50:60, 1] = np.nan
    gappy = Tracks(tracks.markers, tracks.frames, uv, tracks.weight)
    result = solve_fit(
        gappy, dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))
    )
    wrong = result.signs != truth
    assert wrong[60:].sum() <= 2
    assert mpjpe(result.poses.xyz[60:], xyz[60:]) < 0.01


def test_frames_with_nothing_seen_are_failed_and_empty():
    tracks, config, xyz, _ = scene(ARM, F=100)
    mask = np.zeros(tracks.weight.shape, dtype=bool)
    mask[30:33] = True
    result = solve_fit(drop(tracks, mask), hinted(config, xyz))
    assert result.status[30:33] == ["failed"] * 3
    assert np.isnan(result.poses.xyz[30:33]).all()
    assert np.isnan(result.uv_fit[30:33]).all() and (result.signs[30:33] == 0).all()
    assert result.status[29] == "ok" and result.status[33] == "ok"
    assert any("show no marker" in w for w in result.warnings)
    keep = np.r_[0:30, 33:100]
    assert mpjpe(result.poses.xyz[keep], xyz[keep]) < 1e-3


def test_frames_before_and_after_the_root_is_seen_are_left_empty():
    # Results are relative to the root: where it is unseen before its first or after its
    # last sighting, its image position would be extrapolated (on this arm the frames
    # 80..119 came out 178 mm off, with no warning).
    tracks, config, xyz, _ = scene(ARM, F=120, noise=0.3)
    mask = np.zeros(tracks.weight.shape, dtype=bool)
    mask[:10, 0] = True
    mask[80:, 0] = True
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton, 10))
    result = solve_fit(drop(tracks, mask), config)
    assert np.isnan(result.poses.xyz[:10]).all() and np.isnan(result.poses.xyz[80:]).all()
    assert result.status[:10] == ["failed"] * 10 and result.status[80:] == ["failed"] * 40
    assert set(result.status[10:80]) == {"ok"}
    assert any(
        "50 frame(s) before the first or after the last sighting of the root" in w
        for w in result.warnings
    )
    assert mpjpe(result.poses.xyz[10:80], xyz[10:80]) < 5e-3


def test_a_marker_never_seen_leaves_it_and_the_markers_beyond_it_empty():
    # With the elbow never seen nothing ties it down but the smoothness prior: it came out
    # 359 mm off (the wrist 291 mm) in every frame, with no warning.
    tracks, config, xyz, _ = scene(TREE, F=100, scale=300.0, noise=0.3)
    sk = config.skeleton
    knee = sk.index("knee_r")
    mask = np.zeros(tracks.weight.shape, dtype=bool)
    mask[:, knee] = True
    result = solve_fit(drop(tracks, mask), hinted(config, xyz))
    got = np.isfinite(result.poses.xyz).all(axis=-1)
    beyond = [knee, sk.index("ankle_r")]
    assert not got[:, beyond].any()
    others = [m for m in range(sk.n_markers) if m not in beyond]
    assert got[:, others].all()
    assert any(
        "never seen: knee_r (and ankle_r beyond it): left empty" in w for w in result.warnings
    )
    assert mpjpe(result.poses.xyz[:, others], xyz[:, others]) < 5e-3


def corrupt(tracks, marker, frames, offset=40.0):
    uv = tracks.uv.copy()
    uv[frames, marker] += offset
    return Tracks(tracks.markers, tracks.frames, uv, tracks.weight.copy())


def test_per_point_weights_discount_bad_detections():
    # two frames off together: not a one-frame spike, which the fit leaves out by itself
    tracks, config, xyz, _ = scene(ARM, F=120, noise=0.3)
    frames = np.concatenate([np.arange(10, 118, 7), np.arange(11, 119, 7)])
    bad = corrupt(tracks, 2, frames)
    plain = solve_fit(bad, hinted(config, xyz))
    bad.weight[frames, 2] = 1e-4
    weighted = solve_fit(bad, hinted(config, xyz))
    assert mpjpe(weighted.poses.xyz, xyz) < 0.5 * mpjpe(plain.poses.xyz, xyz)
    assert mpjpe(weighted.poses.xyz, xyz) < 0.02


def test_robust_loss_resists_outliers_in_the_refinement(monkeypatch):
    """Outliers pull an L2 fit off the good points; the pseudo-Huber fit stays on them.

    (The sign selection is not robust to such outliers: see the report.)"""
    tracks, config, xyz, _ = scene(ARM, F=120, noise=0.3)
    # every 7th frame alone: the fit drops such one-frame spikes before the refinement
    # sees them (test below), so here the spike rule is off to test the loss itself
    frames = np.arange(10, 120, 7)
    bad = corrupt(tracks, 2, frames)
    monkeypatch.setattr(fit_module, "spikes", lambda uv, frames: np.zeros(uv.shape[:2], bool))
    clean = np.ones(tracks.weight.shape, dtype=bool)
    clean[frames, 2] = False

    def inlier_error(result):
        return np.median(np.linalg.norm(result.uv_fit - tracks.uv, axis=-1)[clean])

    l2 = solve_fit(bad, hinted(config, xyz))
    huber = solve_fit(bad, hinted(config, xyz), loss="huber", huber_px=2.0)
    assert inlier_error(huber) < 0.7 * inlier_error(l2)
    assert huber.info["options"]["loss"] == "huber"


def test_newton_giving_up_is_retried_by_ipopt_and_reported():
    tracks, config, xyz, _ = scene(ARM, F=100, noise=0.5)
    result = solve_fit(tracks, hinted(config, xyz), max_iter=1)
    assert set(result.status) == {"recovered"}
    first = result.info["windows"][0]
    assert first["attempt"] == "retry"
    assert first["attempts"][0]["status"] == "Maximum_Iterations_Exceeded"
    assert first["attempts"][1]["solver"] == "ipopt"
    assert first["attempts"][1]["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def test_newton_and_ipopt_failing_keeps_the_branch_solution_and_says_so():
    tracks, config, xyz, _ = scene(ARM, F=100, noise=0.5)
    result = solve_fit(tracks, hinted(config, xyz), max_iter=1, retry_max_iter=1)
    assert set(result.status) == {"fallback"}
    assert any(
        "refinement failed" in w and "newton: Maximum_Iterations_Exceeded" in w and "ipopt:" in w
        for w in result.warnings
    )
    start = solve_fit(tracks, hinted(config, xyz), refine=False)
    assert np.allclose(result.poses.xyz, start.poses.xyz)
    lengths = np.linalg.norm(segment_vectors(config.skeleton, result.poses.xyz), axis=-1)
    assert np.allclose(lengths, config.skeleton.lengths)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 1000),
    noise=st.floats(0.0, 5.0),
    scale_factor=st.floats(0.6, 1.5),
)
def test_lengths_are_exact_whatever_the_data(seed, noise, scale_factor):
    """Even with a wrong given scale (segments longer in the image than possible)."""
    tracks, config, _xyz, _ = scene(ARM, F=30, seed=seed, noise=noise, scale=200.0)
    config = dataclasses.replace(
        config, camera=dataclasses.replace(config.camera, scale=200.0 * scale_factor)
    )
    result = solve_fit(tracks, config)
    lengths = np.linalg.norm(segment_vectors(config.skeleton, result.poses.xyz), axis=-1)
    assert np.allclose(lengths, config.skeleton.lengths, atol=1e-9)
    assert np.allclose(result.poses.xyz[:, 0], 0.0)


def test_a_one_frame_spike_is_left_out_and_reported_but_a_sharp_turn_is_not():
    # one detection 30 px off its course and back: no evidence of depth (at a pendulum's
    # turning point such a jump mirrored the next half swings); a marker that stops dead
    # (a foot landing) changes its second difference at one frame too, but not its
    # neighbours' back the other way
    tracks, config, xyz, _ = scene(ARM, F=120, noise=0.3)
    bad = corrupt(tracks, 2, np.array([40, 80]), offset=30.0)
    result = solve_fit(bad, hinted(config, xyz))
    assert {(d["frame"], d["marker"]) for d in result.info["gross_outliers"]} == {
        (40, "wrist"),
        (80, "wrist"),
    }
    assert any("jumps off its marker's course" in w for w in result.warnings)
    assert mpjpe(result.poses.xyz, xyz) < 0.02
    from posefit.solvers.outliers import spikes

    t = np.arange(60.0)
    x = np.where(t < 30, 20.0 * t, 600.0)  # 20 px a frame, then still
    uv = np.stack([x, 0 * t], 1)[:, None, :]
    assert not spikes(uv, np.arange(60)).any()
    uv[45, 0, 1] += 30.0
    assert np.flatnonzero(spikes(uv, np.arange(60))[:, 0]).tolist() == [45]
