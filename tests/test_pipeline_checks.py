"""Results that are consistent in themselves but not with the input are warned about."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posefit.model import Camera
from posefit.pipeline import solve
from scenes import ARM, first_frame_hints, scene


def hinted(config, xyz):
    return dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))


@pytest.mark.parametrize("factor", [0.75, 0.0025])
def test_a_given_scale_too_small_for_the_tracks_is_warned_about(factor):
    # With 3/4 of the true scale (or a scale in the wrong units) the segments cannot reach
    # their markers: the fit's reprojection error was 6.5 / 41 px, without a word.
    tracks, config, xyz, extra = scene(ARM, F=60, noise=0.3)
    config = hinted(config, xyz)
    wrong = dataclasses.replace(config, camera=Camera(scale=extra["scale"] * factor))
    result = solve(tracks, wrong)
    assert any("[camera] scale (px per metre) do not fit the tracks" in w for w in result.warnings)
    assert not any("do not fit" in w for w in solve(tracks, config).warnings)


def test_markers_behind_a_pinhole_camera_are_warned_about():
    camera = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    tracks, config, xyz, _ = scene(ARM, F=60, camera=camera, noise=0.3)
    config = hinted(config, xyz)
    near = dataclasses.replace(config, camera=dataclasses.replace(camera, root_depth=0.3))
    for method in ("optimize", "naive"):
        result = solve(tracks, near, method=method)
        depth = 0.3 if result.root_depth is None else result.root_depth[:, None]
        behind = result.poses.xyz[..., 2] + depth <= 0
        assert behind.any()  # the scene does test the rule
        assert any("behind the camera" in w for w in result.warnings), result.warnings
    far = dataclasses.replace(config, camera=dataclasses.replace(camera, root_depth=3.0))
    assert not any("behind" in w for w in solve(tracks, far).warnings)
    assert not np.isnan(solve(tracks, far).poses.xyz).all()


def test_the_warning_names_the_scale_rule_that_set_a_wrong_scale(repo):
    # The seed's first-frame scale (formula 1.2) is too small for the jump's forearm (Fig. 7).
    from posefit.config import load_config
    from posefit.io import read_tracks

    tracks = read_tracks(repo / "examples" / "tour_jump" / "tracks.csv")
    result = solve(tracks, load_config(repo / "configs" / "tour_jump_fig7.toml"))
    [warning] = [w for w in result.warnings if "do not fit" in w]
    assert 'the scale of [scale] source = "segment_in_plane"' in warning
    ok = solve(tracks, load_config(repo / "configs" / "tour_jump.toml"))
    assert not any("do not fit" in w for w in ok.warnings)


def test_a_pinned_root_depth_the_subject_walks_away_from_is_warned_about():
    # The root walks from 3.0 to 4.0 m from the camera; [camera] root_depth pins 4.0 m in
    # every frame, so where the subject is nearer its markers lie beyond their reach from
    # the root. The fit can only miss them there; this passed without a word (on the CMU
    # walk seen at yaw 60 deg it was reported as detection errors, '[fit] loss = "huber"').
    camera = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    tracks, config, xyz, extra = scene(ARM, F=150, camera=camera, noise=0.3, depth_motion=1.0)
    assert extra["root"][:, 2].min() < 3.05 and extra["root"][:, 2].max() > 3.95
    config = hinted(config, xyz)
    pinned = dataclasses.replace(config, camera=dataclasses.replace(camera, root_depth=4.0))
    warnings = solve(tracks, pinned).warnings
    [reach] = [w for w in warnings if "beyond their reach" in w]
    assert "[camera] root_depth = 4 m" in reach and "leave [camera] root_depth out" in reach
    # the same subject at a constant 3 m with the right depth: no word
    tracks, config, xyz, _ = scene(ARM, F=150, camera=camera, noise=0.3)
    right = dataclasses.replace(
        hinted(config, xyz), camera=dataclasses.replace(camera, root_depth=3.0)
    )
    assert not any("beyond their reach" in w for w in solve(tracks, right).warnings)


def test_a_pinhole_depth_estimated_too_far_for_the_markers_reach_is_warned_about():
    # The arm's root wanders 0.1 m about 3 m from the camera, so its depth may change and
    # follows the apparent size, which shrinks whenever the arm tilts out of the image plane:
    # about 3.4 m, so in the frames where the arm lies flat its markers lie beyond their reach
    # (with only the generic "bound-like estimate" warning, this passed without a word).
    from posefit.model import ScaleSpec
    from posefit.synthetic import tilted_hints

    camera = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    tracks, config, xyz, _ = scene(ARM, F=150, camera=camera, noise=1.0, spec=ScaleSpec())
    config = dataclasses.replace(config, hints=tilted_hints(xyz, config.skeleton, tracks.frames))
    result = solve(tracks, config)
    assert "apparent-size curve" in result.info["scale"]["depth"]
    assert np.median(result.root_depth) > 3.3  # the scene does test the rule
    [reach] = [w for w in result.warnings if "beyond their reach" in w]
    assert "estimated from the apparent size" in reach and "give [camera] root_depth" in reach
    given = dataclasses.replace(config, camera=dataclasses.replace(camera, root_depth=3.0))
    given = dataclasses.replace(given, scale=ScaleSpec("given"))
    assert not any("beyond their reach" in w for w in solve(tracks, given).warnings)


def test_a_root_depth_the_markers_refuse_sets_the_level_of_the_apparent_size():
    # The root walks from 3.0 to 4.0 m; [camera] root_depth states its median. Held in every
    # frame, that depth leaves the markers out of reach where the subject is nearer; taken
    # as the level of the depth that follows the apparent size, the fit comes nearer the
    # truth. root_motion = "fixed" keeps the one depth.
    from posefit.metrics import mpjpe_mm
    from posefit.model import ScaleSpec

    camera = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    tracks, config, xyz, extra = scene(ARM, F=150, camera=camera, noise=0.3, depth_motion=1.0)
    median = float(np.median(extra["root"][:, 2]))
    config = dataclasses.replace(
        hinted(config, xyz), camera=dataclasses.replace(camera, root_depth=median)
    )
    level = solve(tracks, config)
    assert level.info["scale"]["depth"].startswith("the apparent-size curve at the level of")
    assert any("it cannot hold in every frame" in w for w in level.warnings)
    assert np.ptp(level.root_depth) > 0.3
    fixed = solve(
        tracks, dataclasses.replace(config, scale=ScaleSpec("given", root_motion="fixed"))
    )
    assert fixed.info["scale"]["depth"] == "pinned" and np.ptp(fixed.root_depth) < 1e-3
    assert mpjpe_mm(xyz, level.poses.xyz) < mpjpe_mm(xyz, fixed.poses.xyz) - 20.0
    moving = solve(
        tracks, dataclasses.replace(config, scale=ScaleSpec("given", root_motion="moving"))
    )
    assert "[scale] root_motion" in moving.info["scale"]["depth"]


@pytest.mark.parametrize("model", ["orthographic", "pinhole"])
def test_a_segment_a_few_percent_longer_in_the_image_than_its_length_is_warned_about(model):
    # lengths 3 % short of the true ones, the scale (or root depth) given: the segments look
    # longer than they can be wherever they lie near the image plane; the fit's misfit stays
    # under the misfit warning's, so only this says the lengths are wrong
    pinhole = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    camera = pinhole if model == "pinhole" else None
    tracks, config, xyz, _ = scene(ARM, F=90, camera=camera, noise=0.5)
    config = hinted(config, xyz)
    if model == "pinhole":  # the root's depth given, 3 m
        config = dataclasses.replace(config, camera=dataclasses.replace(pinhole, root_depth=3.0))
    short = [dataclasses.replace(s, length=0.97 * s.length) for s in config.skeleton.segments]
    wrong = dataclasses.replace(
        config, skeleton=dataclasses.replace(config.skeleton, segments=tuple(short))
    )
    said = [w for w in solve(tracks, wrong).warnings if "looking longer in the image" in w]
    assert said and not any("do not fit" in w for w in solve(tracks, wrong).warnings)
    assert not any("looking longer" in w for w in solve(tracks, config).warnings)


def test_a_scale_rule_the_tracks_refute_names_the_segment_that_refutes_it():
    # segment_in_plane on the forearm at a frame where it points along the line of sight:
    # a scale 50 times too small; the misfit warning also says which segment looks how many
    # times its length at that scale, so the named one cannot have lain in the image plane
    from posefit.model import ScaleSpec
    from scenes import directions

    d = directions(60, 2, seed=3)
    d[0, 1] = [0.02, 0.0, 0.9998]  # the forearm almost along the line of sight at frame 0
    d[0, 1] /= np.linalg.norm(d[0, 1])
    tracks, config, _, _ = scene(ARM, F=60, d=d, noise=0.5)
    rule = ScaleSpec("segment_in_plane", segment=("elbow", "wrist"), frame=0)
    result = solve(tracks, dataclasses.replace(config, scale=rule))
    said = [w for w in result.warnings if "cannot lie in the image plane at frame 0" in w]
    assert len(said) == 1 and "shoulder-elbow looks" in said[0]
    # a rule the tracks allow says nothing of the kind
    fine = ScaleSpec("widest_segment", segment=("shoulder", "elbow"))
    result = solve(tracks, dataclasses.replace(config, scale=fine))
    assert not any("cannot lie in the image plane" in w for w in result.warnings)


def _side_pendulum(length_error: float):
    """A spherical pendulum (1 m, 8 s at 30 fps, σ 1 px) seen side-on, orthographic, scale
    given: its bob passes through the image plane twice a turn. The config's length is off
    by ``length_error`` (a share of it)."""
    from posefit.model import Segment
    from posefit.skeleton import make_skeleton
    from posefit.synthetic import _view, look_at, observe, pendulum_motion

    bob = pendulum_motion(1.0, theta_range_deg=(5.0, 30.0), n_frames=240)
    world = np.stack([np.zeros_like(bob), bob], axis=1)
    skeleton = make_skeleton("anchor", [Segment("anchor", "bob", 1.0)])
    R, t = look_at(np.array([0.0, -0.5, 5.0]), np.array([0.0, -0.5, 0.0]), np.array([0, 1.0, 0]))
    sc = observe(world, skeleton, _view(R, t, "orthographic", 1400.0, 5.0, "side"), fps=30.0,
                 sigma=1.0, rng=np.random.default_rng(0))  # fmt: skip
    config = sc.config(given=True)
    off = make_skeleton("anchor", [Segment("anchor", "bob", 1.0 + length_error)])
    return sc.tracks, dataclasses.replace(config, skeleton=off)


def test_a_segment_capped_below_its_length_at_a_given_scale_is_warned_about():
    # 1 % long at the given scale, every plane passing of the bob reads as a turn back: half
    # the frames mirrored (the probe's pendulum: 267 mm against 7.9), without a word
    said = "never looking their full length at [camera] scale"
    long = solve(*_side_pendulum(0.01))
    assert any(said in w and "anchor-bob" in w for w in long.warnings), long.warnings
    assert not any(said in w for w in solve(*_side_pendulum(0.0)).warnings)


@pytest.mark.parametrize("F", [3, 5, 6])
def test_the_length_checks_take_clips_shorter_than_their_running_mean(F):
    # the short-segment check's 7-frame running mean gave 7 rows for a 5-frame clip and
    # an IndexError (a reviewer's find)
    tracks, config, xyz, _ = scene(ARM, F=F, noise=0.3)
    result = solve(tracks, hinted(config, xyz))
    assert np.isfinite(result.poses.xyz).all()
