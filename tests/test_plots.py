"""The PNGs decode, show the data (pixels change with it) and mark the naive failures."""

from __future__ import annotations

import dataclasses

import matplotlib.image as mpimg
import numpy as np
import pytest

import _vizdata as vd
from posefit.model import Poses
from posefit.viz import plots


def png(path) -> np.ndarray:
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    return img


def test_save_figures_writes_valid_pngs(tmp_path):
    cfg = vd.config()
    tracks, _, results = vd.both(cfg, n_frames=30)
    paths = plots.save_figures(tmp_path, tracks, cfg, results)
    assert sorted(p.name for p in paths) == ["alpha.png", "reprojection.png", "trajectories.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = png(p)
        assert img[..., :3].std() > 0.01  # not a blank canvas
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)


@pytest.mark.parametrize("stem", ["trajectories", "alpha", "reprojection"])
def test_pixels_follow_the_data(tmp_path, stem):
    cfg = vd.config()
    tracks, xyz, results = vd.both(cfg, n_frames=30)
    moved = vd.result(cfg, tracks, xyz * np.array([1.0, 1.0, -1.0]), "optimize")
    moved.uv_fit = moved.uv_fit + 3.0  # a worse reprojection too
    a = plots.save_figure(tmp_path / "a.png", plots.figures(tracks, cfg, results)[stem])
    b = plots.save_figure(
        tmp_path / "b.png",
        plots.figures(tracks, cfg, {**results, "optimize": moved})[stem],
    )
    again = plots.save_figure(tmp_path / "c.png", plots.figures(tracks, cfg, results)[stem])
    assert np.array_equal(png(a), png(again))  # deterministic: a change means the data
    assert not np.array_equal(png(a), png(b))


def test_alpha_marks_naive_failures(tmp_path):
    cfg = vd.config()
    tracks, _, results = vd.both(cfg, n_frames=30, failed=(10, 11, 12))
    fig = plots.alpha_figure(cfg.skeleton, results, tracks.frames)
    ax = fig.axes[1]  # the forearm, where the fixture flags the failures
    marks = [ln for ln in ax.get_lines() if ln.get_label() == "naive: cos α > 1"]
    assert len(marks) == 1
    assert list(marks[0].get_xdata()) == [10, 11, 12]
    naive = next(ln for ln in ax.get_lines() if ln.get_label() == "naive")
    ydata = np.asarray(naive.get_ydata(), dtype=float)
    assert np.isnan(ydata[[10, 11, 12]]).all() and np.isfinite(ydata[9])  # gaps, not zeros
    clean = dataclasses.replace(results["naive"], cos_failures=None)
    fig2 = plots.alpha_figure(cfg.skeleton, {**results, "naive": clean}, tracks.frames)
    assert not [ln for ln in fig2.axes[1].get_lines() if "cos" in ln.get_label()]
    with_marks = plots.save_figure(tmp_path / "m.png", fig)
    without = plots.save_figure(tmp_path / "n.png", fig2)
    assert not np.array_equal(png(with_marks), png(without))


def test_body17_alpha_grid():
    cfg = vd.config(vd.BODY17)
    tracks, _, results = vd.both(cfg, n_frames=20)
    fig = plots.alpha_figure(cfg.skeleton, results, tracks.frames)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 16
    assert visible[0].get_title() == "pelvis-right_hip"


def test_truth_error_figure(tmp_path):
    pytest.importorskip("posefit.metrics")
    cfg = vd.config()
    tracks, xyz, results = vd.both(cfg, n_frames=30)
    truth = Poses(cfg.skeleton.markers, tracks.frames, xyz)
    paths = plots.save_figures(tmp_path, tracks, cfg, results, truth)
    assert "truth_error.png" in [p.name for p in paths]
    fig = plots.truth_error_figure(cfg.skeleton, results, truth)
    err = np.asarray(fig.axes[0].get_lines()[0].get_ydata(), dtype=float)
    np.testing.assert_allclose(err, 0.0, atol=1e-9)  # optimize holds the truth exactly
    off = Poses(truth.markers, truth.frames, xyz + np.array([0.0, 0.0, 0.01]))
    off_xyz = off.xyz.copy()
    off_xyz[:, 0] = 0.0
    off = Poses(truth.markers, truth.frames, off_xyz)
    fig2 = plots.truth_error_figure(cfg.skeleton, results, off)
    err2 = np.asarray(fig2.axes[0].get_lines()[0].get_ydata(), dtype=float)
    np.testing.assert_allclose(err2, 10.0, atol=1e-6)  # 1 cm in depth = 10 mm
