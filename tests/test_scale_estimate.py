"""The smallest-feasible scale stays unbiased under pixel noise on many-segment bodies."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from posefit.model import ScaleSpec
from posefit.solvers.init import estimate_scale
from posefit.solvers.scale_estimate import max_of_normals, mixture_scale, smoothed_lengths
from scenes import ARM, BODY17, TREE, directions, scene

REPO = Path(__file__).resolve().parents[1]


def min_feasible(tracks, config, half=4):
    config = dataclasses.replace(config, scale=ScaleSpec("min_feasible"))
    est, warnings, facts = estimate_scale(tracks, config, half)
    return est, warnings, facts


def test_max_of_normals_matches_known_values():
    # E[max of 2 standard normals] = 1 / sqrt(pi); of 1: the normal itself
    assert max_of_normals(1.0) == pytest.approx((0.0, 1.0), abs=1e-4)
    assert max_of_normals(2.0)[0] == pytest.approx(1 / np.sqrt(np.pi), abs=1e-4)
    assert max_of_normals(10.0)[0] == pytest.approx(1.5388, abs=1e-3)


def test_smoothed_lengths_keep_a_quadratic_and_respect_gaps():
    t = np.arange(30)
    length = 50.0 - 0.02 * (t - 12.3) ** 2
    vals = np.stack([length, length], axis=1)
    vals[5:8, 1] = np.nan
    out = smoothed_lengths(vals, t, 4)
    assert np.allclose(out[:, 0], length, atol=1e-9)
    assert np.allclose(out[np.isfinite(out[:, 1]), 1], length[np.isfinite(out[:, 1])], atol=1e-9)


def test_noise_free_peaks_give_the_largest():
    r = np.array([250.0, 231.0, 180.0])
    s, k = mixture_scale(r, 1e-6 * r)
    assert s == pytest.approx(250.0, rel=1e-9) and k == 0


def test_one_overshooting_peak_does_not_set_the_scale():
    r = np.array([200.0, 200.5, 199.6, 199.8, 216.0, 150.0, 120.0])
    s, k = mixture_scale(r, np.full(7, 1.0))
    assert abs(s - 200.0) < 1.0 and k != 4


def test_exact_without_noise_when_a_segment_lies_in_the_plane():
    d = directions(150, len(TREE), seed=3, in_plane_at_0=True)
    tracks, config, _xyz, _ = scene(TREE, F=150, d=d, scale=250.0)
    est, warnings, facts = min_feasible(tracks, config)
    # the smoothing's model error passes for a little noise: exact to 1e-4, not to rounding
    assert est.scale == pytest.approx(250.0, rel=1e-4)
    assert any("lower bound" in w for w in warnings)
    assert set(facts["segment_peaks"]) == {f"{a}-{b}" for a, b, _ in TREE}


@pytest.mark.parametrize("segments", [ARM, TREE, BODY17], ids=["arm", "tree", "body17"])
@pytest.mark.parametrize("sigma", [1.0, 2.0])
def test_within_a_few_percent_under_noise(segments, sigma):
    """Erring low by design (two standard errors): at most 1 % high, 3 % low."""
    found = []
    for seed in range(3):
        tracks, config, _xyz, _ = scene(segments, F=150, seed=seed, scale=200.0, noise=sigma)
        found.append(min_feasible(tracks, config)[0].scale / 200.0)
    assert -0.03 < np.median(found) - 1.0 < 0.01, found


def test_body17_better_than_the_lowered_max():
    """The old rule (smoothed, lowered by 2 sigma, max over everything) was 6 % high here."""
    tracks, config, _xyz, _ = scene(BODY17, F=150, seed=1, scale=200.0, noise=1.0)
    _est, _w, facts = min_feasible(tracks, config)
    assert facts["lowered_max"] / 200.0 > 1.03
    assert abs(facts["scale"] / 200.0 - 1.0) < 0.015


def _mocap():
    env = os.environ.get("POSEFIT_MOCAP")
    path = (Path(env) if env else REPO.parent / "shared" / "mocap") / "scaled_131_02.bvh"
    if not path.exists():
        pytest.skip(f"{path} not present")
    return path


@pytest.mark.parametrize("markers", ["body17", "arm"])
def test_cmu_walk_side_view_within_two_percent(markers):
    from posefit.mocap import load_clip
    from posefit.synthetic import mocap_scene

    clip = load_clip(_mocap())
    sc = mocap_scene(
        clip, "side_ortho", marker_set="arm" if markers == "arm" else None, sigma=1.0, start=240
    )
    est, _w, _f = estimate_scale(sc.tracks, sc.config(), 4)
    assert abs(est.scale / sc.true_scale - 1.0) < 0.02


def _renumbered(tracks, frames):
    return dataclasses.replace(tracks, frames=np.asarray(frames))


def test_frames_numbered_every_other_give_the_same_scale_and_noise():
    # a 30 fps clip numbered as 60 fps frames (0, 2, 4, ...): the smoothing counted ±4 frame
    # numbers, 2 samples a side, so the noise came out 0 and the scale 7 % too large (a walk:
    # 22 -> 93 mm); it counts sampling steps now
    from posefit.solvers.depth import image_noise_px

    tracks, config, _, _ = scene(BODY17, F=150, noise=1.0, scale=280.0)
    even = _renumbered(tracks, 2 * tracks.frames)
    a, _, _ = min_feasible(tracks, config)
    b, _, _ = min_feasible(even, config)
    assert b.scale == pytest.approx(a.scale, rel=1e-9)
    assert image_noise_px(even) == pytest.approx(image_noise_px(tracks), rel=1e-9)
    assert 0.8 < image_noise_px(even) < 1.2


def test_frames_missing_at_the_ends_of_a_window_do_not_raise_the_scale():
    # every 4th frame absent: the first frame's window held 4 points, its smoothed length
    # unknown, and np.fmin gave it the clip's longest raw length (the scale 7 % too large)
    tracks, config, _, _ = scene(BODY17, F=150, noise=1.0, scale=280.0)
    keep = tracks.frames % 4 != 3
    holes = dataclasses.replace(
        tracks, frames=tracks.frames[keep], uv=tracks.uv[keep], weight=tracks.weight[keep]
    )
    full, _, _ = min_feasible(tracks, config)
    est, _, _ = min_feasible(holes, config)
    assert abs(est.scale / full.scale - 1) < 0.01


def test_one_odd_frame_number_keeps_the_sampling_step():
    # a greatest common divisor would fall back to 1 for 0, 2, 4, ..., 97, ...: the noise
    # read as 0 again and the scale 7 % too large
    from posefit.solvers.smoothing import frame_step

    frames = 2 * np.arange(150)
    frames[50:] += 1
    assert frame_step(frames) == 2
    tracks, config, _, _ = scene(BODY17, F=150, noise=1.0, scale=280.0)
    a, _, _ = min_feasible(tracks, config)
    b, _, _ = min_feasible(_renumbered(tracks, frames), config)
    assert abs(b.scale / a.scale - 1) < 0.01
