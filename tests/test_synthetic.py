"""Synthetic scenes: cameras, projection, noise, subsampling, pendulum, arm motion."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from posefit.metrics import mpjpe_mm, wrong_sign_fraction
from posefit.mocap import load_clip, skeleton_with_lengths
from posefit.model import Camera
from posefit.solvers.naive import solve_naive
from posefit.synthetic import (
    View,
    arm_motion,
    camera_frame_view,
    look_at,
    mocap_scene,
    observe,
    pendulum_motion,
    pendulum_scene,
    self_occlusion,
    side_view,
    subsample,
    without,
)

PAIR = skeleton_with_lengths((("a", "b"),), [0.5])


def mocap_dir() -> Path:
    env = os.environ.get("POSEFIT_MOCAP")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "mocap"


def test_look_at_side_on():
    # camera 5 m out along +X looking back at (0, 1, 0), Y up
    R, t = look_at(np.array([5.0, 1.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0, 1.0, 0]))
    assert pytest.approx(np.array([[0, 0, -1], [0, -1, 0], [-1, 0, 0]])) == R
    view = View(R, t, Camera())
    assert view.to_camera(np.array([0.0, 1.0, 0.0])) == pytest.approx([0, 0, 5])
    assert view.to_camera(np.array([0.0, 2.0, 0.0])) == pytest.approx([0, -1, 5])  # up = -Y
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_projection_by_hand():
    # a 0.5 m vertical segment 5 m from the camera: f = 1400 px -> 140 px tall
    world = np.array([[[0.0, 1.0, 0.0], [0.0, 1.5, 0.0]]])
    world = np.repeat(world, 3, axis=0)
    world[:, :, 2] += [[0.0], [1.0], [2.0]]  # walking along +Z
    pin = observe(world, PAIR, side_view(world, model="pinhole"), fps=30.0)
    # mean root (0,1,1) is 5 m away; frame 1 is at the target
    assert pin.tracks.uv[1] == pytest.approx(np.array([[960, 540], [960, 400]]))
    assert pin.truth.xyz[1, 1] == pytest.approx([0, -0.5, 0])
    assert pin.root_depth == pytest.approx([5, 5, 5])
    assert pin.true_scale == pytest.approx(280.0)
    ortho = observe(world, PAIR, side_view(world, model="orthographic"), fps=30.0)
    # orthographic scale 1400 / 5: the walk moves 280 px per metre across the image
    assert ortho.tracks.uv[:, 1, 1] == pytest.approx([400, 400, 400])
    assert np.diff(ortho.tracks.uv[:, 0, 0]) == pytest.approx([-280, -280])
    assert ortho.camera.scale is None and ortho.true_scale == 280.0
    assert ortho.config(given=True).camera.scale == 280.0
    assert pin.config(given=True).camera.root_depth == pytest.approx(5.0)
    assert pin.config().scale.source == "min_feasible"


def test_noise_is_seeded_gaussian():
    world, skeleton = arm_motion(n_frames=400)
    view = camera_frame_view()
    clean = observe(world, skeleton, view, fps=30.0).tracks.uv
    a = observe(world, skeleton, view, fps=30.0, sigma=2.0, rng=np.random.default_rng(1))
    b = observe(world, skeleton, view, fps=30.0, sigma=2.0, rng=np.random.default_rng(1))
    c = observe(world, skeleton, view, fps=30.0, sigma=2.0, rng=np.random.default_rng(2))
    assert np.array_equal(a.tracks.uv, b.tracks.uv)
    assert not np.array_equal(a.tracks.uv, c.tracks.uv)
    noise = a.tracks.uv - clean
    assert noise.std() == pytest.approx(2.0, rel=0.05)
    assert abs(noise.mean()) < 0.1
    assert np.array_equal(a.truth.xyz, b.truth.xyz)  # the truth carries no noise
    gone = observe(world, skeleton, view, fps=30.0, missing=0.2, rng=np.random.default_rng(3))
    assert (~gone.tracks.observed).mean() == pytest.approx(0.2, abs=0.03)


def test_subsample():
    world = np.arange(100.0)[:, None]
    assert list(subsample(world, 120.0, to_fps=30.0, start=3, n=4)[:, 0]) == [3, 7, 11, 15]
    with pytest.raises(ValueError, match="whole frames"):
        subsample(world, 100.0, to_fps=30.0, start=0, n=3)
    with pytest.raises(ValueError, match="only 25 frames"):
        subsample(world, 120.0, to_fps=30.0, start=0, n=26)


def test_pendulum_conserves_energy_and_stays_in_its_cone():
    L, g = 1.0, 9.81
    bob = pendulum_motion(L, n_frames=300, fps=60.0)
    assert np.linalg.norm(bob, axis=1) == pytest.approx(np.full(300, L), abs=1e-12)
    theta = np.degrees(np.arccos(-bob[:, 1] / L))
    assert theta[0] == pytest.approx(26.0)
    assert theta.min() == pytest.approx(10.0, abs=0.1)  # the other turning point is reached
    assert theta.max() == pytest.approx(26.0, abs=1e-6)
    v = np.gradient(bob, 1 / 60.0, axis=0, edge_order=2)[2:-2]
    energy = 0.5 * (v**2).sum(axis=1) + g * bob[2:-2, 1]
    assert energy.std() / np.abs(energy.mean()) < 2e-3  # finite differences, not the ODE
    # angular momentum about the vertical, x vz - z vx, is conserved
    lz = bob[2:-2, 0] * v[:, 2] - bob[2:-2, 2] * v[:, 0]
    assert lz.std() < 2e-3 * abs(lz.mean())


def test_conical_pendulum_period():
    # theta fixed at 20 degrees: one turn takes 2 pi sqrt(L cos(theta) / g)
    L, g, th = 0.8, 9.81, np.radians(20.0)
    period = 2 * np.pi * np.sqrt(L * np.cos(th) / g)
    fps = 1000.0
    bob = pendulum_motion(L, theta_range_deg=(20.0, 20.0), n_frames=2000, fps=fps, g=g)
    phi = np.unwrap(np.arctan2(bob[:, 2], bob[:, 0]))
    turn = np.interp(2 * np.pi, phi, np.arange(2000) / fps)
    assert turn == pytest.approx(period, rel=1e-4)


def test_pendulum_scene_from_above():
    scene = pendulum_scene(sigma=0.0)
    xyz = scene.truth.xyz
    assert scene.tracks.markers == ("anchor", "bob")
    # the camera looks down: the bob is always farther than the anchor, 10-26 degrees off axis
    off_axis = np.degrees(np.arccos(xyz[:, 1, 2]))
    assert off_axis.min() > 9.9 and off_axis.max() < 26.01
    assert (scene.true_signs() == -1).all()
    radius = np.linalg.norm(scene.tracks.uv[:, 1] - scene.tracks.uv[:, 0], axis=1)
    assert radius == pytest.approx(scene.true_scale * np.linalg.norm(xyz[:, 1, :2], axis=1))


def test_arm_motion_crosses_the_image_plane():
    world, _ = arm_motion()
    seg = world[:, 1:] - world[:, [0, 1]]
    assert np.linalg.norm(seg, axis=-1) == pytest.approx(np.tile([0.30, 0.25], (150, 1)))
    for k in range(2):
        assert (np.diff(np.sign(seg[:, k, 2])) != 0).sum() >= 2
    cos = (seg[:, 0] * seg[:, 1]).sum(-1) / (0.30 * 0.25)
    bend = np.degrees(np.arccos(cos))
    assert bend.min() > 19.9 and bend.max() < 110.1


def test_naive_with_oracle_signs_and_given_scale_is_exact():
    # the conventions of synthetic (signs, Z away) agree with the solver's
    world, skeleton = arm_motion()
    scene = observe(world, skeleton, camera_frame_view(), fps=30.0)
    config = scene.config(given=True)
    result = solve_naive(scene.tracks, config, signs=scene.true_signs())
    assert mpjpe_mm(scene.truth.xyz, result.poses.xyz) < 1e-6
    hinted = scene.config(given=True, hints=scene.truth_hints(0))
    assert {h.child: h.depth for h in hinted.hints} == {
        "right_elbow": "toward" if scene.true_signs()[0, 0] > 0 else "away",
        "right_wrist": "toward" if scene.true_signs()[0, 1] > 0 else "away",
    }
    signs = wrong_sign_fraction(scene.truth.xyz, result.poses.xyz, skeleton.parents)
    assert signs.wrong == 0 and signs.counted > 200
    # hints where each segment is most tilted: the frame of its largest |Z| over length
    seg = world[:, 1:] - world[:, :2]
    tilt = np.abs(seg[..., 2]) / np.linalg.norm(seg, axis=-1)
    for k, h in enumerate(scene.tilted_hints()):
        f = int(np.argmax(tilt[:, k]))
        assert h.frame == f and tilt[f, k] > 0.5
        assert h.depth == ("toward" if scene.true_signs()[f, k] > 0 else "away")


@pytest.mark.parametrize("view", ["side", "side_ortho", "top"])
def test_mocap_scene(view):
    path = mocap_dir() / "scaled_131_02.bvh"
    if not path.exists():
        pytest.skip(f"{path} not present")
    clip = load_clip(path)
    scene = mocap_scene(clip, view, sigma=0.0, n_frames=150, start=240)
    assert scene.tracks.uv.shape == (150, 17, 2)
    assert list(scene.tracks.frames[:3]) == [0, 1, 2]
    assert scene.tracks.time[1] == pytest.approx(1 / 30)
    assert scene.truth.xyz[:, 0] == pytest.approx(np.zeros((150, 3)))
    # the truth is the clip rotated rigidly: per-frame distances are kept
    world = clip.world[240 : 240 + 600 : 4]
    d_world = np.linalg.norm(world[:, 10] - world[:, 0], axis=-1)
    d_truth = np.linalg.norm(scene.truth.xyz[:, 10], axis=-1)
    assert d_truth == pytest.approx(d_world)
    head = scene.skeleton.index("head")
    if view == "top":
        assert (scene.truth.xyz[:, head, 2] < -0.3).all()  # the head is nearest the camera
    else:
        assert (scene.truth.xyz[:, head, 1] < -0.3).all()  # the head is up: -Y in the image
        if view == "side":
            assert np.median(scene.root_depth) == pytest.approx(5.0, abs=0.1)


def test_mocap_arm_subset_shares_the_body_camera():
    path = mocap_dir() / "scaled_131_01.bvh"
    if not path.exists():
        pytest.skip(f"{path} not present")
    clip = load_clip(path)
    body = mocap_scene(clip, "side", sigma=0.0, start=300)
    arm = mocap_scene(clip, "side", marker_set="arm", sigma=0.0, start=300)
    assert arm.tracks.markers == ("right_shoulder", "right_elbow", "right_wrist")
    idx = [body.tracks.markers.index(m) for m in arm.tracks.markers]
    assert np.array_equal(arm.tracks.uv, body.tracks.uv[:, idx])
    assert arm.skeleton.lengths == pytest.approx([0.251781, 0.194402], abs=1e-6)
    assert arm.truth.xyz[:, 0] == pytest.approx(np.zeros((150, 3)))


def test_cmu_rigid_body_is_recovered_exactly_with_true_signs_and_scale():
    # end to end: BVH forward kinematics, the view, projection, truth and metrics agree
    path = mocap_dir() / "scaled_131_02.bvh"
    if not path.exists():
        pytest.skip(f"{path} not present")
    clip = load_clip(path, mapping="rigid")
    for view in ("side_ortho", "top"):
        scene = mocap_scene(clip, view, sigma=0.0, start=240)
        result = solve_naive(scene.tracks, scene.config(given=True), signs=scene.true_signs())
        assert mpjpe_mm(scene.truth.xyz, result.poses.xyz) < 1e-6
        assert np.isfinite(result.poses.xyz).all()


def test_ray_signs_follow_the_pinhole_readings_not_camera_z():
    # an upper arm 0.9 m off the optical axis, tilted 0.05 rad past the normal of its elbow's
    # ray toward the far side: its elbow is still nearer the camera than its shoulder (by
    # where it is in the image), but it is the farther of the ray's two points
    root = np.array([0.9, 0.1, 3.0])
    across = np.array([1.0, 0.3, 0.0]) / np.linalg.norm([1.0, 0.3, 0.0])
    child = root + 0.3 * across
    for _ in range(30):
        ray = child / np.linalg.norm(child)
        across = across - (across @ ray) * ray
        across /= np.linalg.norm(across)
        child = root + 0.3 * (np.cos(0.05) * across + np.sin(0.05) * ray)
    world = np.stack([root, child])[None]
    skeleton = skeleton_with_lengths((("shoulder", "elbow"),), [0.3])
    pinhole = View(np.eye(3), np.zeros(3), Camera("pinhole", fx=1000.0, fy=1000.0, cx=640, cy=360))
    scene = observe(world, skeleton, pinhole, fps=30.0)
    assert scene.true_signs().tolist() == [[1]]  # nearer in camera Z
    assert scene.ray_signs().tolist() == [[-1]]  # the farther point of its ray
    ortho = observe(world, skeleton, View(np.eye(3), np.zeros(3), Camera(scale=300.0)), fps=30.0)
    assert (ortho.ray_signs() == ortho.true_signs()).all()


def test_self_occlusion_hides_what_lies_behind_the_torso_or_a_limb():
    # camera axes (Z away from the camera), metres: a vertical torso, a hip 8 cm behind the
    # pelvis, then beside it, then in front; a hand behind the upper arm, then beside it
    sk = skeleton_with_lengths(
        (("pelvis", "spine"), ("pelvis", "hip"), ("spine", "elbow"), ("elbow", "hand")),
        [0.5, 0.15, 0.3, 0.3],
    )
    world = np.zeros((3, 5, 3))
    world[:, 1] = [0.0, -0.5, 0.0]  # spine
    world[:, 2] = [[0.0, 0.0, 0.08], [0.15, 0.0, 0.0], [0.0, 0.0, -0.08]]  # hip
    world[:, 3] = [0.3, -0.5, 0.0]  # elbow
    world[:, 4] = [[0.3, -0.2, 0.3], [0.3, -0.5, -0.3], [0.6, -0.3, 0.1]]  # hand
    world += [0.0, 0.0, 3.0]
    scene = observe(world, sk, camera_frame_view(), fps=30.0)
    hidden = self_occlusion(scene)
    assert hidden[:, 2].tolist() == [True, False, False]  # behind, beside, in front
    # frame 0: the hand behind the elbow-hand segment is its own, not hidden by it; frame 1:
    # the hand 0.3 m nearer than the elbow; frame 2: beside everything
    assert not hidden[:, 4].any()
    world[1, 4] = [0.15, -0.5, 3.4]  # behind the spine-elbow segment (not its own)
    hidden = self_occlusion(observe(world, sk, camera_frame_view(), fps=30.0))
    assert hidden[:, 4].tolist() == [False, True, False]
    assert not hidden[:, :2].any() and not hidden[:, 3].any()  # the trunk is never hidden
    gone = without(scene, hidden)
    assert np.isnan(gone.tracks.uv[hidden]).all() and (gone.tracks.weight[hidden] == 0).all()
    assert np.array_equal(gone.tracks.uv[~hidden], scene.tracks.uv[~hidden])
