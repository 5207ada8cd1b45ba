"""Objects built in Python check what they are given: a typo in a hint's depth, a camera's
model or a scale rule ran silently as something else (a hint "towards" read as "away", a
"perspective" camera as orthographic), and a wrong shape failed deep inside a solver."""

from __future__ import annotations

import re

import numpy as np
import pytest

import posefit

SK = posefit.make_skeleton(
    "shoulder",
    [posefit.Segment("shoulder", "elbow", 0.30), posefit.Segment("elbow", "wrist", 0.25)],
)


def _tracks(frames=(0, 1, 2), uv=None, weight=None):
    F = len(frames)
    uv = np.zeros((F, 3, 2)) if uv is None else uv
    weight = np.ones((F, 3)) if weight is None else weight
    return posefit.Tracks(SK.markers, np.asarray(frames), uv, weight)


def _half_point():
    uv = np.zeros((3, 3, 2))
    uv[1, 2, 0] = np.nan  # x unseen, y given
    return uv


def _config(*hints):
    return posefit.Config(SK, posefit.Camera(scale=400.0), posefit.ScaleSpec("given"), hints)


@pytest.mark.parametrize(
    "build, words",
    [
        (lambda: posefit.Hint(0, "elbow", "towards"), "depth must be 'toward' or 'away'"),
        (lambda: posefit.Hint(5, "elbow", "away", last=2), "last must be"),
        (lambda: posefit.Camera(model="perspective"), "model must be"),
        (lambda: posefit.Camera("pinhole", fx=1000.0), "needs fy, cx, cy"),
        (lambda: posefit.Camera(scale=-3.0), "scale must be a positive"),
        (lambda: posefit.Camera(distortion=(0.1, 0.0)), "4, 5, 8, 12 or 14"),
        (lambda: posefit.ScaleSpec("widest"), "source must be one of"),
        (lambda: posefit.ScaleSpec("widest_segment"), "needs segment"),
        (lambda: posefit.Segment("a", "b", 0.0), "length must be > 0"),
        (lambda: posefit.Skeleton("a", (posefit.Segment("b", "c", 1.0),)), "make_skeleton"),
        (lambda: _tracks(frames=(0, 0, 1)), "frames must be increasing"),
        (lambda: _tracks(uv=np.zeros((3, 3))), "uv must be (F, M, 2)"),
        (lambda: _tracks(weight=np.ones(3)), "weight must be (F, M)"),
        (lambda: _tracks(weight=np.full((3, 3), 5.0)), "weight must lie in 0..1"),
        (lambda: _tracks(uv=np.full((3, 3, 2), np.inf)), "finite"),
        (lambda: _tracks(weight=np.full((3, 3), np.nan)), "never NaN"),
        (lambda: _tracks(frames=(0.0, 1.5, 2.0)), "whole frame numbers"),
        (lambda: posefit.Hint(True, "elbow", "away"), "frame must be a frame number"),
        (lambda: posefit.Camera("pinhole", fx="900", fy=900.0, cx=0.0, cy=0.0), "fx must be"),
        (lambda: posefit.Camera(image_size=(0, 720)), "image_size must be"),
        # what the CSV reader and the config parser refuse: a hint naming no segment made
        # solve fail with "tuple.index(x): x not in tuple"
        (lambda: _tracks(frames=(-3, -2, -1)), "frames must be frame numbers >= 0, got -3"),
        (lambda: _tracks(uv=_half_point()), "uv[1, 2] ('wrist') has one coordinate NaN"),
        (lambda: _config(posefit.Hint(0, "knee", "toward")), "hints[0] names 'knee', not the"),
        (lambda: _config(posefit.Hint(0, "shoulder", "away")), "hints[0] names the root"),
        (lambda: _config(("elbow", 0, "away")), "hints[0] must be a posefit.Hint"),
        (lambda: posefit.Config("skeleton.toml"), "skeleton must be a posefit.Skeleton"),
        # the config parser's bounds (a root depth of 1e-300 m overflowed in the refinement)
        (lambda: posefit.Segment("a", "b", 1e-300), "length 1e-300 is out of range: below"),
        (lambda: posefit.Segment("a", "b", 1e300), "length 1e+300 is out of range (beyond"),
        (lambda: posefit.Camera(scale=1e-300), "scale 1e-300 is out of range: below 0.001"),
        (
            lambda: posefit.Camera("pinhole", fx=0.5, fy=900.0, cx=0.0, cy=0.0),
            "fx 0.5 is out of range: below 1 px",
        ),
        (
            lambda: posefit.Camera("pinhole", fx=9e2, fy=9e2, cx=0.0, cy=0.0, root_depth=1e-9),
            "root_depth 1e-09 is out of range: below 0.001 m",
        ),
        (
            lambda: posefit.ScaleSpec("reference_distance", points=((0, 0), (9, 0)), distance=0.0),
            "distance must be a positive number",
        ),
        (
            lambda: posefit.ScaleSpec("reference_distance", points=((0, 0), (9, 0)), distance=1e-9),
            "distance 1e-09 is out of range: below 0.0001 m",
        ),
    ],
)
def test_a_wrong_field_is_refused_by_name(build, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        build()


def test_solve_and_save_say_what_they_take():
    with pytest.raises(TypeError, match=r"posefit\.Tracks"):
        posefit.solve("tracks.csv", "config.toml")
    config = posefit.Config(SK, posefit.Camera(scale=400.0), posefit.ScaleSpec("given"))
    t = np.arange(20.0)
    d = np.stack([np.cos(0.1 * t), np.sin(0.1 * t), np.zeros_like(t)], axis=1)
    uv = np.zeros((20, 3, 2))
    uv[:, 1] = 400 * 0.30 * d[:, :2]
    uv[:, 2] = uv[:, 1] + 400 * 0.25 * d[:, :2]
    result = posefit.solve(_tracks(frames=range(20), uv=uv), config, method="naive")
    with pytest.raises(TypeError, match=r"result\.poses"):
        posefit.save_poses("unused.csv", result)


def test_numbers_as_numpy_or_python_give_them_are_taken():
    # lengths read from arrays (float32, int64) and whole frame numbers as floats (a pandas
    # column) are what a student has: they were refused with misleading words
    seg = posefit.Segment("a", "b", np.float32(0.3))
    assert isinstance(seg.length, float) and abs(seg.length - 0.3) < 1e-6
    assert posefit.Segment("a", "b", np.int64(1)).length == 1.0
    tracks = _tracks(frames=np.arange(3.0))
    assert tracks.frames.dtype.kind == "i" and tracks.frames.tolist() == [0, 1, 2]
    assert posefit.Hint(np.int64(4), "elbow", "away").frame == 4


def test_a_config_takes_its_hints_as_a_list_too():
    hint = posefit.Hint(0, "elbow", "toward")
    config = posefit.Config(SK, posefit.Camera(scale=400.0), posefit.ScaleSpec("given"), [hint])
    assert config.hints == (hint,)


def test_tracks_refuse_a_time_that_is_not_a_number():
    # written out as "nan", it could not be read back (the reader refuses NaN times)
    uv = np.zeros((2, 1, 2))
    with pytest.raises(ValueError, match="time must be finite"):
        posefit.Tracks(("a",), np.arange(2), uv, np.ones((2, 1)), np.array([0.0, np.nan]))


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (((1.0, 2.0), (3.0,)), "points must be two finite image points"),
        ((("a", 2.0), (3.0, 4.0)), "points must be two finite image points"),
        (((5.0, 5.0), (5.0, 5.0)), "the two points coincide"),
    ],
)
def test_a_reference_distance_s_points_are_checked_as_the_parser_checks_them(points, message):
    # ragged points gave numpy's "inhomogeneous shape"; coincident ones a scale of 0 px/m
    with pytest.raises(ValueError, match=message):
        posefit.ScaleSpec("reference_distance", points=points, distance=0.5)
