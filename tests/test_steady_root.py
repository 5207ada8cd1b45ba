"""A pinhole root that keeps its place in the image (a pendulum's pivot, a shoulder): one
depth in every frame, fixed by the scale rule read on the children's rays."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posefit.camera import project_pinhole
from posefit.model import Camera, ScaleSpec, Segment, Tracks
from posefit.pipeline import solve
from posefit.scale import bound_lengths
from posefit.skeleton import make_skeleton
from posefit.solvers.depth import root_stays_put
from posefit.synthetic import (
    _view,
    arm_motion,
    camera_frame_view,
    look_at,
    observe,
    pendulum_motion,
    skeleton_with_lengths,
)
from posefit.tree_scenes import ARM, first_frame_hints, scene

CAM = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)


def _one_segment(root: np.ndarray, child: np.ndarray) -> Tracks:
    uv = project_pinhole(np.stack([root, child], axis=-2), CAM)  # (F, 2, 2)
    return Tracks(("a", "b"), np.arange(len(uv)), uv, np.ones(uv.shape[:2]))


def test_a_root_segment_is_bounded_on_its_childs_ray():
    # A segment from a root 3 m away and off the optical axis, in every direction: its bound
    # length never exceeds f L / Z and meets it where the segment is perpendicular to the
    # line of sight to its child; its image length overshoots f L / Z when tilted toward
    # the camera (by 2 % here), which read as a bound put the root too near.
    sk = make_skeleton("a", [Segment("a", "b", 0.5)])
    rng = np.random.default_rng(0)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    root = np.broadcast_to([0.6, 0.4, 3.0], d.shape)
    tracks = _one_segment(root, root + 0.5 * d)
    limit = 1000.0 * 0.5 / 3.0
    bound = bound_lengths(tracks, sk, CAM)[:, 0]
    assert bound.max() <= limit * (1 + 1e-12)
    image = np.linalg.norm(tracks.uv[:, 1] - tracks.uv[:, 0], axis=-1)
    assert image.max() > 1.02 * limit
    # the child where the segment is perpendicular to its ray: |C|² = P·C
    p = np.array([0.6, 0.4, 3.0])
    u = np.cross(p, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    centre, r = p / 2, np.linalg.norm(p) / 2  # Thales: C on the sphere over the diameter OP
    c = centre + r * (np.cos(1.2) * u + np.sin(1.2) * np.cross(p / np.linalg.norm(p), u))
    length = float(np.linalg.norm(c - p))
    sk1 = make_skeleton("a", [Segment("a", "b", length)])
    tight = bound_lengths(_one_segment(p[None], c[None]), sk1, CAM)[0, 0]
    assert tight == pytest.approx(1000.0 * length / 3.0, rel=1e-9)
    # orthographic: the image length itself
    ortho = Camera(scale=300.0)
    assert np.array_equal(bound_lengths(tracks, sk, ortho)[:, 0], image, equal_nan=True)


def test_a_root_that_keeps_its_place_in_the_image_is_told_from_one_that_walks():
    rng = np.random.default_rng(1)
    t = np.arange(150)
    pivot = np.broadcast_to([640.0, 100.0], (150, 2)) + rng.normal(0, 1.0, (150, 2))
    bob = np.stack([640 + 200 * np.sin(0.1 * t), 100 + 300 * np.cos(0.1 * t)], axis=1)
    uv = np.stack([pivot, bob], axis=1)
    parents = np.array([0])
    assert root_stays_put(uv, parents)
    walking = uv + np.stack([3.0 * t, 0 * t], axis=1)[:, None, :]  # 3 px a frame
    assert not root_stays_put(walking, parents)
    uv[:146, 0] = np.nan  # too few sightings to tell
    assert not root_stays_put(uv, parents)


def _pendulum_from_the_side(seed: int):
    bob = pendulum_motion(1.0, theta_range_deg=(10.0, 40.0), n_frames=150)
    world = np.stack([np.zeros_like(bob), bob], axis=1)
    sk = skeleton_with_lengths((("anchor", "bob"),), [1.0])
    R, t = look_at(np.array([0.0, -0.5, 3.0]), np.array([0.0, -0.5, 0.0]), np.array([0, 1.0, 0]))
    view = _view(R, t, "pinhole", 1400.0, 3.0, "pendulum from the side")
    return observe(world, sk, view, fps=30.0, sigma=1.0, rng=np.random.default_rng(seed))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_pinhole_pendulum_from_the_side_gets_its_pivot_depth_from_the_rule(seed):
    # The pivot 3 m away, 1 px noise. The widest frame read by weak perspective put the pivot
    # 1-1.5 % too near and its depth then followed the swing elsewhere (64-208 mm); the
    # smallest feasible depth followed the apparent size (88-112 mm).
    scene = _pendulum_from_the_side(seed)
    for spec in (ScaleSpec("widest_segment", ("anchor", "bob")), ScaleSpec("min_feasible")):
        result = solve(scene.tracks, scene.config(scale=spec, hints=scene.tilted_hints()))
        assert result.info["scale"]["depth"].startswith("one depth in every frame")
        assert np.ptp(result.root_depth) < 1e-3
        assert np.median(result.root_depth) == pytest.approx(3.0, rel=0.005)
        error = np.nanmean(np.linalg.norm(result.poses.xyz - scene.truth.xyz, axis=-1))
        assert error < 0.010, (spec.source, error)


def test_an_arms_smallest_feasible_depth_reads_the_segment_from_the_shoulder():
    # The shoulder 3 m away: the forearm, read at the shoulder's depth, looks up to 10 %
    # longer when its wrist comes nearer the camera, and as a bound it put the shoulder
    # 8 % too near; the depth curve instead drifted to 3.3 m (124-129 mm).
    world, skeleton = arm_motion(n_frames=150, fps=30.0, depth=3.0)
    view = camera_frame_view("pinhole", depth=3.0)
    scene = observe(world, skeleton, view, fps=30.0, sigma=1.0, rng=np.random.default_rng(0))
    result = solve(scene.tracks, scene.config(hints=scene.tilted_hints()))
    assert "right_shoulder-right_elbow" in result.info["scale"]["detail"]
    assert np.median(result.root_depth) == pytest.approx(3.0, rel=0.01)
    error = np.nanmean(np.linalg.norm(result.poses.xyz - scene.truth.xyz, axis=-1))
    assert error < 0.010


def test_root_motion_overrides_the_guess(tmp_path):
    # "moving": the pendulum's pivot follows the apparent-size curve again, as before;
    # "fixed" holds it even where the guess says it moves; both said in the summary
    from posefit.config import parse_config
    from posefit.errors import ConfigError
    from posefit.report import build_report, format_summary

    scene = _pendulum_from_the_side(0)
    spec = ScaleSpec("widest_segment", ("anchor", "bob"), root_motion="moving")
    result = solve(scene.tracks, scene.config(scale=spec, hints=scene.tilted_hints()))
    assert "apparent-size curve" in result.info["scale"]["depth"]
    assert np.ptp(result.root_depth) > 0.01
    spec = ScaleSpec("widest_segment", ("anchor", "bob"), root_motion="fixed")
    result = solve(scene.tracks, scene.config(scale=spec, hints=scene.tilted_hints()))
    assert result.info["scale"]["depth"] == "one depth in every frame ([scale] root_motion)"
    config = scene.config(scale=spec)
    summary = format_summary(build_report(scene.tracks, config, result))
    assert "[one depth in every frame ([scale] root_motion)]" in summary
    base = {"root": "a", "segments": [{"parent": "a", "child": "b", "length": 1.0}]}
    with pytest.raises(ConfigError, match=r"scale\.root_motion.*one number for the sequence"):
        parse_config({**base, "scale": {"root_motion": "moving"}})
    pin = {"model": "pinhole", "fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0, "root_depth": 3.0}
    # a stated depth with a root that moves: the level of the apparent-size curve
    moving = parse_config({**base, "camera": pin, "scale": {"root_motion": "moving"}})
    assert moving.scale.source == "given" and moving.scale.root_motion == "moving"
    with pytest.raises(ConfigError, match="unknown value 'still'"):
        parse_config({**base, "scale": {"root_motion": "still"}})


def test_a_rule_s_depth_for_a_root_moving_sideways_says_how_to_hold_it():
    # the arm's shoulder moves 0.1 m sideways 3 m from the camera, at one depth: the guess
    # takes it for moving in depth and follows the apparent size from the rule's frame, which
    # an arm's two segments seldom bound (116 mm noise-free); the warning names the setting
    # that holds one depth, and that setting is exact
    tracks, config, xyz, _ = scene(ARM, F=150, seed=1, camera=CAM)
    tilt = xyz[:, 1, 2] / 0.30
    frame = int(np.flatnonzero(np.abs(tilt) < 0.02)[0])
    hints = first_frame_hints(xyz, config.skeleton)
    for motion in ("auto", "fixed"):
        spec = ScaleSpec(
            "segment_in_plane", segment=("shoulder", "elbow"), frame=frame, root_motion=motion
        )
        result = solve(tracks, dataclasses.replace(config, scale=spec, hints=hints))
        said = [w for w in result.warnings if 'set [scale] root_motion = "fixed"' in w]
        assert bool(said) == (motion == "auto")
        if motion == "fixed":
            err = np.linalg.norm(result.poses.xyz - xyz, axis=-1)[:, 1:]
            assert np.nanmean(err) < 0.002  # m
