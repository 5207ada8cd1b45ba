"""One marker detected far off in one frame must not set the smallest feasible scale (nor a
pinhole's apparent-size depth): it used to take a synthetic arm's scale 3x too large."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posefit import solve
from posefit.model import Camera, ScaleSpec
from posefit.solvers.scale_estimate import length_spikes
from scenes import ARM, first_frame_hints, scene


def test_length_spikes_flags_a_jump_not_a_fast_smooth_peak():
    t = np.arange(60)
    # a fast swing: the length peaks sharply (|cos| with a period of 20 frames)
    smooth = 100 * np.abs(np.cos(2 * np.pi * t / 20)) + 5
    jumpy = smooth.copy()
    jumpy[31] += 1000
    flags = length_spikes(np.stack([smooth, jumpy], axis=1))
    assert not flags[:, 0].any()
    assert np.flatnonzero(flags[:, 1]).tolist() == [31]
    # a short segment turning toward the line of sight at the very start (CMU walk, top)
    start = np.array([18.4, 14.8, 10.7, 6.8, 3.5, 1.4, 1.2, 1.1, 1.0, 1.0])
    assert not length_spikes(start[:, None]).any()


def outlier(tracks, frame=40, marker=2, px=1000.0):
    uv = tracks.uv.copy()
    uv[frame, marker, 0] += px
    return dataclasses.replace(tracks, uv=uv)


@pytest.mark.parametrize("loss", ["l2", "huber"])
def test_a_1000_px_outlier_leaves_the_min_feasible_scale(loss):
    tracks, config, xyz, _ = scene(ARM, F=80, seed=3, scale=400.0, noise=0.5)
    config = dataclasses.replace(
        config,
        camera=Camera(),
        scale=ScaleSpec("min_feasible"),
        hints=first_frame_hints(xyz, config.skeleton),
        options={"fit": {"loss": loss}},
    )
    clean = solve(tracks, config)
    dirty = solve(outlier(tracks), config)
    assert dirty.scale == pytest.approx(clean.scale, rel=0.01)
    assert dirty.info["scale"]["length_spikes_dropped"] == 1
    if loss == "huber":
        err = np.linalg.norm(dirty.poses.xyz - xyz, axis=-1)[:, 1:]
        assert np.nanmean(err) < 0.02  # m


def test_a_1000_px_outlier_leaves_the_pinhole_depth():
    cam = Camera("pinhole", fx=1400.0, fy=1400.0, cx=640.0, cy=360.0)
    tracks, config, xyz, _ = scene(ARM, F=80, seed=3, camera=cam, noise=0.5)
    config = dataclasses.replace(
        config, scale=ScaleSpec("min_feasible"), hints=first_frame_hints(xyz, config.skeleton)
    )
    clean = solve(tracks, config)
    dirty = solve(outlier(tracks), config)
    assert np.median(dirty.root_depth) == pytest.approx(np.median(clean.root_depth), rel=0.02)
