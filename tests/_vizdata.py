"""Synthetic scenes with known 3D motion, and Result objects built from them directly, so the
viz tests depend on neither solver."""

from __future__ import annotations

import numpy as np

from posefit.camera import project_orthographic, project_pinhole
from posefit.model import Camera, Config, Poses, Result, Segment, Tracks
from posefit.skeleton import forward_kinematics, make_skeleton, segment_vectors

ARM = [
    ("right_shoulder", "right_elbow", 0.30),
    ("right_elbow", "right_wrist", 0.25),
]

BODY17 = [
    ("pelvis", "right_hip", 0.12),
    ("right_hip", "right_knee", 0.45),
    ("right_knee", "right_ankle", 0.43),
    ("pelvis", "left_hip", 0.12),
    ("left_hip", "left_knee", 0.45),
    ("left_knee", "left_ankle", 0.43),
    ("pelvis", "spine", 0.23),
    ("spine", "thorax", 0.25),
    ("thorax", "neck", 0.10),
    ("neck", "head", 0.12),
    ("thorax", "left_shoulder", 0.15),
    ("left_shoulder", "left_elbow", 0.29),
    ("left_elbow", "left_wrist", 0.25),
    ("thorax", "right_shoulder", 0.15),
    ("right_shoulder", "right_elbow", 0.29),
    ("right_elbow", "right_wrist", 0.25),
]

ORTHO = Camera(model="orthographic", scale=400.0)
PINHOLE = Camera(model="pinhole", fx=1400.0, fy=1400.0, cx=960.0, cy=540.0, root_depth=4.0)


def config(segments=ARM, camera: Camera = ORTHO) -> Config:
    root = segments[0][0]
    skeleton = make_skeleton(root, [Segment(p, c, L) for p, c, L in segments])
    return Config(skeleton=skeleton, camera=camera)


def directions(n_segments: int, n_frames: int, *, phase: float = 0.0) -> np.ndarray:
    """(F, S, 3) smooth unit directions; every segment's Z swings through the image plane."""
    t = np.linspace(0.0, 2 * np.pi, n_frames)[:, None]
    k = np.arange(n_segments)[None, :]
    theta = 0.6 * np.sin(t + 0.7 * k + phase)  # out-of-plane angle, rad
    phi = 0.5 * k + 0.4 * np.cos(0.5 * t + k)  # in-plane heading, rad
    d = np.stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), -np.sin(theta)], -1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def scene(cfg: Config, n_frames: int = 40, *, phase: float = 0.0, time: bool = False):
    """(tracks, truth xyz (F, M, 3)) for cfg's camera; the root drifts across the image."""
    sk = cfg.skeleton
    xyz = forward_kinematics(sk, directions(len(sk.segments), n_frames, phase=phase))
    frames = np.arange(n_frames)
    uv = project(cfg, xyz, frames)
    tracks = Tracks(
        sk.markers,
        frames,
        uv,
        np.ones(uv.shape[:2]),
        time=frames / 30.0 if time else None,
    )
    return tracks, xyz


def root_uv(n_frames: int) -> np.ndarray:
    f = np.arange(n_frames)
    return np.stack([600.0 + 2.0 * f, 400.0 + 0.5 * f], axis=-1)


def project(cfg: Config, xyz: np.ndarray, frames: np.ndarray) -> np.ndarray:
    cam = cfg.camera
    if cam.model == "pinhole":
        rc = np.stack([0.1 + 0.0 * frames, -0.2 + 0.0 * frames, cam.root_depth + 0.0 * frames], -1)
        return project_pinhole(xyz + rc[:, None, :], cam)
    return project_orthographic(xyz, root_uv(len(frames)), cam.scale)


def result(
    cfg: Config,
    tracks: Tracks,
    xyz: np.ndarray,
    method: str,
    *,
    failed: np.ndarray | None = None,
    extra: bool = False,
) -> Result:
    """A Result holding ``xyz`` (NaN in the ``failed`` frames, naive-style) and its
    reprojection."""
    xyz = np.array(xyz, dtype=float)
    F, M = xyz.shape[:2]
    cos_failures = None
    if failed is not None:
        xyz[failed] = np.nan
        cos_failures = np.zeros((F, M - 1), dtype=bool)
        cos_failures[failed, -1] = True
    uv_fit = project(cfg, xyz, tracks.frames)
    pinhole = cfg.camera.model == "pinhole"
    ex = {"sigma_Z": np.full((F, M), 0.01)} if extra else {}
    poses = Poses(cfg.skeleton.markers, tracks.frames, xyz, ex)
    return Result(
        method=method,
        poses=poses,
        uv_fit=uv_fit,
        scale=None if pinhole else cfg.camera.scale,
        scale_source="given",
        root_depth=np.full(F, cfg.camera.root_depth) if pinhole else None,
        cos_failures=cos_failures if method == "naive" else None,
        signs=np.nan_to_num(np.sign(-segment_vectors(cfg.skeleton, xyz)[..., 2])).astype(int),
    )


def both(cfg: Config, n_frames: int = 40, *, failed=(3, 4, 5), time: bool = False):
    """(tracks, truth, {"optimize": ..., "naive": ...}) with naive NaN in ``failed`` frames."""
    tracks, xyz = scene(cfg, n_frames, time=time)
    bad = np.zeros(n_frames, dtype=bool)
    bad[list(failed)] = True
    results = {
        "optimize": result(cfg, tracks, xyz, "optimize", extra=True),
        "naive": result(cfg, tracks, xyz, "naive", failed=bad),
    }
    return tracks, xyz, results
