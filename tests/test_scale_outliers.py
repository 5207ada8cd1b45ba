"""One marker detected far off in one frame must not set the smallest feasible scale (nor a
pinhole's apparent-size depth): it used to take a synthetic arm's scale 3x too large."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import posefit.solvers.fit as fit_module
from posefit import solve
from posefit.model import Camera, ScaleSpec
from posefit.solvers.outliers import gross_outliers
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


def arm_min_feasible(loss: str):
    """The synthetic arm (400 px/m, 0.5 px), its scale left to min_feasible, frame-0 hints."""
    tracks, config, xyz, _ = scene(ARM, F=80, seed=3, scale=400.0, noise=0.5)
    config = dataclasses.replace(
        config,
        camera=Camera(),
        scale=ScaleSpec("min_feasible"),
        hints=first_frame_hints(xyz, config.skeleton),
        options={"fit": {"loss": loss}},
    )
    return tracks, config, xyz


@pytest.mark.parametrize("loss", ["l2", "huber"])
def test_a_120_px_outlier_leaves_the_min_feasible_scale(loss, monkeypatch):
    # the forearm (100 px) then looks 1.6 times its length elsewhere: a spike for the scale,
    # not so far that no pose could explain it. By default the fit leaves such a one-frame
    # jump out before the scale is read (a spike of the wrist's track); with that rule off
    # the scale rule must still not take it
    tracks, config, xyz = arm_min_feasible(loss)
    clean = solve(tracks, config)
    dropped = solve(outlier(tracks, px=120.0), config)
    assert dropped.info["gross_outliers"] == [{"frame": 40, "marker": "wrist"}]
    assert dropped.scale == pytest.approx(clean.scale, rel=0.01)
    monkeypatch.setattr(fit_module, "spikes", lambda uv, frames: np.zeros(uv.shape[:2], bool))
    dirty = solve(outlier(tracks, px=120.0), config)
    assert dirty.scale == pytest.approx(clean.scale, rel=0.01)
    assert dirty.info["scale"]["length_spikes_dropped"] == 1
    assert dirty.info["gross_outliers"] == []
    # squared errors are pulled by it, and say so; the pseudo-Huber loss is not
    far = any("lie far from the fit" in w for w in dirty.warnings)
    assert far == (loss == "l2")
    if loss == "huber":
        err = np.linalg.norm(dirty.poses.xyz - xyz, axis=-1)[:, 1:]
        assert np.nanmean(err) < 0.02  # m


@pytest.mark.parametrize("loss", ["l2", "huber"])
def test_a_1000_px_outlier_is_left_out_of_the_fit(loss):
    # ten times the forearm's image length: no pose explains it; with squared errors such a
    # detection pulled its whole window (the seed's tour jump with an elbow at 100,000 px: 19
    # observations far from the fit; from 10^7 px the refinement failed)
    tracks, config, xyz = arm_min_feasible(loss)
    clean = solve(tracks, config)
    dirty = solve(outlier(tracks), config)
    assert dirty.scale == pytest.approx(clean.scale, rel=0.01)
    assert dirty.info["gross_outliers"] == [{"frame": 40, "marker": "wrist"}]
    assert any(
        w.startswith("1 detection(s) left out as missing (wrist at frame 40)")
        for w in dirty.warnings
    )
    assert not any("lie far from the fit" in w for w in dirty.warnings)
    err = np.linalg.norm(dirty.poses.xyz - xyz, axis=-1)[:, 1:]
    assert np.nanmean(err) < 0.01  # m
    # a missing leaf is left empty, as the contract has it, and nothing else
    assert np.isnan(dirty.poses.xyz[40, 2]).all() and np.isfinite(dirty.poses.xyz[40, :2]).all()


def test_a_1000_px_outlier_leaves_the_pinhole_depth():
    cam = Camera("pinhole", fx=1400.0, fy=1400.0, cx=640.0, cy=360.0)
    tracks, config, xyz, _ = scene(ARM, F=80, seed=3, camera=cam, noise=0.5)
    config = dataclasses.replace(
        config, scale=ScaleSpec("min_feasible"), hints=first_frame_hints(xyz, config.skeleton)
    )
    clean = solve(tracks, config)
    dirty = solve(outlier(tracks), config)
    assert np.median(dirty.root_depth) == pytest.approx(np.median(clean.root_depth), rel=0.02)


def test_gross_outliers_blame_the_marker_that_jumped():
    # shoulder -> elbow -> wrist: one elbow far off makes both its segments long; the wrist
    # and the shoulder, each with one long segment, stay
    tracks, config, _, _ = scene(ARM, F=40, seed=1, scale=400.0, noise=0.5)
    uv = tracks.uv.copy()
    uv[20, 1] += (900.0, -400.0)
    uv[33, 2] += (0.0, 700.0)  # and a wrist alone
    flags = gross_outliers(uv, np.asarray(config.skeleton.parents))
    assert sorted(zip(*np.nonzero(flags), strict=True)) == [(20, 1), (33, 2)]
    assert not gross_outliers(tracks.uv, np.asarray(config.skeleton.parents)).any()
