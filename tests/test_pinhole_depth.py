"""A pinhole camera with no root depth given: the depth follows the apparent size instead of
drifting (it drifted 2-8x before, MPJPE 200-400 mm on the CMU side view)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

import posefit
from posefit.metrics import mpjpe_mm
from posefit.solvers.depth import upper_envelope

REPO = Path(__file__).resolve().parents[1]


def test_upper_envelope_follows_a_slow_curve_under_dips():
    # per-frame lower bounds of a scale that changes slowly (a subject walking nearer), with
    # a quarter of the frames, where no segment lies in the image plane, dipping up to 15 %
    # below it (body17 on the CMU side view: 10-90 % of the per-frame bounds span 3 %)
    rng = np.random.default_rng(0)
    t = np.arange(300.0)
    truth = 280.0 * (1 + 0.2 * np.sin(2 * np.pi * t / 250))
    dips = np.where(rng.random(t.size) < 0.25, rng.uniform(0.85, 1.0, t.size), 1.0)
    values = truth * dips * (1 + 0.005 * rng.standard_normal(t.size))
    values[100:110] = np.nan  # a gap: the curve carries across
    env = upper_envelope(values, 20, 0.4)
    # it follows the 20 % swing to within 2.5 %, on the low (far) side as a bound should
    assert np.abs(env / truth - 1).max() < 0.025
    assert 0.975 < np.median(env / truth) < 1.0


def _clip(name: str):
    from posefit.mocap import load_clip

    folder = Path(os.environ.get("POSEFIT_MOCAP", REPO.parent / "shared" / "mocap"))
    path = folder / f"scaled_{name}.bvh"
    if not path.exists():
        pytest.skip(f"{path} not present")
    return load_clip(path, mapping="h36m")


def test_cmu_side_pinhole_without_root_depth_is_sane():
    from posefit.synthetic import mocap_scene

    scene = mocap_scene(_clip("131_02"), "side", sigma=1.0, n_frames=150, start=240, seed=0)
    config = scene.config(hints=scene.truth_hints(0))  # min_feasible, no root depth
    assert config.camera.root_depth is None
    result = posefit.solve(scene.tracks, config, method="optimize")
    ratio = np.median(result.root_depth) / np.median(scene.root_depth)
    # measured 0.998; before: 0.119 (the depth drifted to 0.6 m)
    assert abs(ratio - 1) < 0.03
    assert result.info["scale"]["depth"].startswith("near the apparent-size curve")
    # the same scene orthographic with its min_feasible scale: 56 mm; pinhole with the true
    # root depth given: 49 mm; before this change: 385 mm. 80 mm leaves room for the sign
    # choices, which move MPJPE by tens of mm between noise draws.
    assert mpjpe_mm(scene.truth.xyz, result.poses.xyz) < 80.0


def test_widest_segment_pins_its_frame_and_follows_the_curve_elsewhere():
    from posefit.model import ScaleSpec
    from posefit.scale import focal_px
    from posefit.synthetic import mocap_scene

    scene = mocap_scene(_clip("131_02"), "side", sigma=1.0, n_frames=150, start=240, seed=0)
    spec = ScaleSpec("widest_segment", segment=("pelvis", "left_hip"))
    result = posefit.solve(scene.tracks, scene.config(hints=scene.truth_hints(0), scale=spec))
    depth = result.info["scale"]["depth"]
    assert depth.startswith("pinned at frame")
    frame = int(depth.split()[3].rstrip(","))
    z_rule = focal_px(scene.camera) / result.info["scale"]["scale"]
    assert result.root_depth[frame] == pytest.approx(z_rule, rel=1e-3)
    # measured 77 mm; before (free elsewhere, no curve): 129 mm
    assert mpjpe_mm(scene.truth.xyz, result.poses.xyz) < 100.0


def test_a_segment_off_the_axis_is_read_on_its_childs_ray():
    # A root 1.5 m right of and 1 m below the optical axis walking from 4 to 6 m, with one
    # segment perpendicular to its child's ray (its longest possible image at that depth),
    # pointing outward in the image and tilted toward the camera: read on the child's ray it
    # gives f / Z exactly; its image length over L (weak perspective) puts the root nearer.
    from posefit.camera import project_pinhole
    from posefit.model import Camera, Tracks
    from posefit.solvers.depth import per_frame_scale

    camera = Camera(model="pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    L, F = 0.4, 40
    z = np.linspace(4.0, 6.0, F)
    root = np.stack([np.full(F, 1.5), np.full(F, 1.0), z], axis=1)
    unit = root / np.linalg.norm(root, axis=1, keepdims=True)
    # in the plane of the root's ray and the optical axis: outward in the image
    across = np.cross(unit, np.cross(unit, [0.0, 0.0, 1.0]))
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    a = -L / np.linalg.norm(root, axis=1, keepdims=True)  # u . root = -L: u ⊥ the child
    child = root + L * (a * unit + np.sqrt(1 - a**2) * across)
    assert np.allclose(np.sum((child - root) * child, axis=1), 0.0, atol=1e-12)
    assert np.all(child[:, 2] < root[:, 2])  # the child nearer the camera
    uv = project_pinhole(np.stack([root, child], axis=1), camera)
    tracks = Tracks(("root", "child"), np.arange(F), uv, np.ones((F, 2)))
    parents, lengths = np.array([0]), np.array([L])
    exact = per_frame_scale(tracks, parents, lengths, camera=camera)
    weak = per_frame_scale(tracks, parents, lengths)
    truth = 1000.0 / z
    assert np.abs(exact / truth - 1).max() < 1e-3
    assert np.min(weak / truth) > 1.05  # 7-15 % here: the root that much too near


@pytest.mark.parametrize(
    "segment, warned", [(("elbow", "wrist"), True), (("shoulder", "elbow"), False)]
)
def test_a_pinhole_rule_on_a_segment_not_from_the_root_is_warned_about(segment, warned):
    # the seed's arm experiment scaled by the forearm: through a pinhole the rule gives the
    # elbow's depth and the root is put there (an outside tester's arm at 45 deg, 2.5 m:
    # the shoulder 13 % too near, 122-134 mm, with no warning)
    import dataclasses

    from posefit.model import Camera, ScaleSpec
    from posefit.tree_scenes import ARM, scene

    cam = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640, cy=360)
    tracks, config, _, _ = scene(ARM, F=60, camera=cam, noise=0.5)
    config = dataclasses.replace(config, scale=ScaleSpec("widest_segment", segment=segment))
    result = posefit.solve(tracks, config)
    said = [w for w in result.warnings if "does not start at the root" in w]
    assert bool(said) == warned


@pytest.mark.parametrize("fy", [1010.0, 1200.0, 900.0])
def test_non_square_pixels_give_the_square_pixels_result(fy):
    # fx != fy: the solvers read image lengths as if pixels were square (fy / fx = 1.01 put
    # a noise-free arm 131 mm off, 35 % of its signs wrong; fx = fy: 0.1 mm)
    from posefit.model import Camera
    from posefit.tree_scenes import first_frame_hints, scene

    cam = Camera("pinhole", fx=1000.0, fy=fy, cx=640.0, cy=360.0, root_depth=3.0)
    tracks, config, xyz, _ = scene(F=120, camera=cam)
    config = posefit.model.Config(
        config.skeleton, cam, config.scale, first_frame_hints(xyz, config.skeleton)
    )
    result = posefit.solve(tracks, config)
    assert mpjpe_mm(xyz, result.poses.xyz) < 1.0
    # the reprojection is in the camera's own pixels
    fit = np.asarray(result.uv_fit)
    assert np.nanmax(np.abs(fit - tracks.uv)) < 0.05


def test_a_reference_distance_through_non_square_pixels():
    # the reference points are measured in the same square pixels as the tracks
    from posefit.camera import project_pinhole
    from posefit.model import Camera, ScaleSpec
    from posefit.tree_scenes import first_frame_hints, scene

    cam = Camera("pinhole", fx=1000.0, fy=1150.0, cx=640.0, cy=360.0)
    tracks, config, xyz, extra = scene(F=120, camera=cam)
    root = extra["root"][0]
    ends = project_pinhole(np.array([root, root + np.array([0.3, 0.4, 0.0])]), cam)  # 0.5 m apart
    spec = ScaleSpec("reference_distance", points=tuple(map(tuple, ends)), distance=0.5)
    spec = dataclasses.replace(spec, root_motion="fixed")
    config = posefit.model.Config(
        config.skeleton, cam, spec, first_frame_hints(xyz, config.skeleton)
    )
    result = posefit.solve(tracks, config)
    # the root's depth at frame 0 from the stick: 3 m up to the root's own slow drift
    assert abs(float(np.median(result.root_depth)) - 3.0) < 0.05


def test_a_low_weight_detection_beyond_reach_is_its_noise_not_a_subject_moving_in_depth():
    # 20 % of a walk's detections 6 px off, weighted 0.1 by their detector, made one stated
    # root depth "not hold in every frame": the fit followed the apparent size (32 mm
    # against 28 with the depth held)
    from posefit.solvers.depth import over_reach

    reach = np.array([0.5])
    metres_per_px = np.full((2, 1), 1 / 200.0)  # 200 px per metre
    dist = np.full((2, 1), 0.5 + 12 / 200.0)  # 12 px beyond reach (3 % slack: 3 px)
    over, _ = over_reach(dist, reach, 1.0, metres_per_px)
    assert over.all()
    over, _ = over_reach(dist, reach, 1.0, metres_per_px, np.array([[1.0], [0.1]]))
    assert over[:, 0].tolist() == [True, False]


def test_a_reference_distance_through_a_distorting_lens_is_undistorted():
    # the stick's end points are image pixels like the tracks: left distorted with fx = fy
    # they put the root 3.048 m away instead of 3 (22.9 mm), fixed only where fx != fy
    from posefit.camera import distort_points, project_pinhole
    from posefit.model import Camera, ScaleSpec
    from posefit.tree_scenes import first_frame_hints, scene

    lens = (-0.3, 0.1, 0.0, 0.0, 0.0)
    ideal = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    cam = dataclasses.replace(ideal, distortion=lens)
    tracks, config, xyz, extra = scene(F=120, camera=ideal)
    tracks = dataclasses.replace(tracks, uv=distort_points(tracks.uv, cam))
    root = extra["root"][0]
    ends = project_pinhole(np.array([root + np.array([-0.6, 0.3, 0.0]), root]), ideal)
    ends = distort_points(ends, cam)
    spec = ScaleSpec("reference_distance", points=tuple(map(tuple, ends)),
                     distance=float(np.hypot(0.6, 0.3)), root_motion="fixed")  # fmt: skip
    config = posefit.model.Config(
        config.skeleton, cam, spec, first_frame_hints(xyz, config.skeleton)
    )
    result = posefit.solve(tracks, config)
    assert abs(float(np.median(result.root_depth)) - 3.0) < 0.01
