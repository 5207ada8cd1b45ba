"""Marker detection: subpixel centroids of rendered discs, polarity, rejections."""

from __future__ import annotations

import numpy as np
import pytest

from posefit.model import Camera
from posefit.video.detect import DetectorOptions, detect_markers
from posefit.video.render import _disc, project, render_markers


def _image(centres, r=5.0, bg=200.0, ink=30.0, size=(160, 120)):
    img = np.full(size[::-1], bg, np.float32)
    for c in centres:
        _disc(img, np.asarray(c, float), r, ink)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def test_subpixel_centres_of_discs():
    rng = np.random.default_rng(0)
    true = rng.uniform(20, 100, (30, 2))
    errs = []
    for c in true:
        d = detect_markers(_image([c], r=rng.uniform(3, 8)))
        assert len(d) == 1
        errs.append(d.xy[0] - c)
    rms = float(np.sqrt(np.mean(np.sum(np.square(errs), axis=1))))
    # The thresholded mask's own centroid is off by 0.09 px RMS here; the weighted one by less.
    assert rms < 0.05


def test_noise_keeps_centroid_error_small():
    cam = Camera("pinhole", fx=500.0, fy=500.0, cx=160.0, cy=120.0)
    pts = np.array([[[x, y, 2.0] for x in (-0.3, 0.0, 0.3) for y in (-0.2, 0.2)]])
    pts = np.repeat(pts, 10, axis=0) + np.linspace(0, 0.01, 10)[:, None, None]
    uv = project(pts, cam)
    errs = []
    for f, img in enumerate(render_markers(pts, cam, (320, 240), 0.015, noise=4.0, seed=1)):
        d = detect_markers(img)
        assert len(d) == 6
        for m in range(6):
            errs.append(np.min(np.linalg.norm(d.xy - uv[f, m], axis=1)))
    assert np.sqrt(np.mean(np.square(errs))) < 0.3


def test_light_markers_on_dark_and_polarity():
    img = _image([(40, 40), (100, 60)], bg=30.0, ink=220.0)
    assert len(detect_markers(img)) == 2  # auto: dark background -> light markers
    assert len(detect_markers(img, DetectorOptions(polarity="dark"))) == 0
    both = _image([(40, 40)], bg=128.0, ink=20.0)
    _disc_img = both.astype(np.float32)
    _disc(_disc_img, np.array([100.0, 60.0]), 5.0, 240.0)
    both = _disc_img.astype(np.uint8)
    d = detect_markers(both, DetectorOptions(polarity="both"))
    assert len(d) == 2
    assert np.allclose(np.sort(d.xy[:, 0]), [40, 100], atol=0.1)


def test_highlight_inside_marker_does_not_pull_centroid():
    img = _image([(80, 60)], r=12.0).astype(np.float32)
    _disc(img, np.array([74.0, 54.0]), 3.0, 255.0)  # a specular highlight up and left
    d = detect_markers(img.astype(np.uint8))
    assert len(d) == 1
    assert np.linalg.norm(d.xy[0] - (80, 60)) < 0.2


def test_rejects_lines_specks_and_blank_frames():
    img = np.full((120, 160), 200, np.uint8)
    assert len(detect_markers(img)) == 0
    img[60:62, 10:150] = 20  # a thin line: not round
    img[20, 20] = 20  # a speck: too small
    assert len(detect_markers(img)) == 0


@pytest.mark.parametrize("value", [0, 255])
def test_saturated_frames_give_no_markers(value):
    assert len(detect_markers(np.full((50, 60), value, np.uint8))) == 0


def test_heavy_grain_is_cleared_before_the_blobs_are_read_and_they_stay_the_same(monkeypatch):
    # grain of 25 grey levels against the threshold of 40: tens of thousands of specks;
    # clearing those smaller than a marker first must leave every detection as it was
    import posefit.video.detect as detect

    cam = Camera("pinhole", fx=800.0, fy=800.0, cx=320.0, cy=240.0)
    pts = np.array([[[0.0, 0.0, 2.0], [0.2, 0.1, 2.0], [-0.2, 0.15, 2.0]]])
    frame = next(iter(render_markers(pts, cam, (640, 480), 0.02, noise=25.0, seed=3)))
    calls = []
    clear = detect._without_specks
    monkeypatch.setattr(detect, "_without_specks", lambda *a: calls.append(1) or clear(*a))
    cleaned = detect_markers(frame)
    assert calls  # the grain did trigger the clearing
    monkeypatch.setattr(detect, "SPECKLE_SHARE", 2.0)
    plain = detect_markers(frame)
    assert len(cleaned) == len(plain) == 3
    order = np.lexsort(cleaned.xy.T), np.lexsort(plain.xy.T)
    for field in ("xy", "area", "roundness", "contrast", "quality"):
        assert np.allclose(getattr(cleaned, field)[order[0]], getattr(plain, field)[order[1]])
