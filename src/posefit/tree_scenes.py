"""Synthetic scenes with known truth: smooth random motion of a small tree of segments.

The scenes the tests and the benches (``bench/events.py``, ``bench/scale.py``,
``bench/speed.py``) solve.

Each segment's direction is ``(cos e cos ψ, cos e sin ψ, sin e)`` in camera axes, with the
elevation ``e`` out of the image plane and the in-plane angle ``ψ`` smooth sums of sines, so
segments cross the image plane (sign changes) at known frames.
"""

from __future__ import annotations

import numpy as np

from .camera import project_orthographic, project_pinhole
from .model import Camera, Config, Hint, ScaleSpec, Segment, Skeleton, Tracks
from .skeleton import forward_kinematics, make_skeleton

ARM = [("shoulder", "elbow", 0.30), ("elbow", "wrist", 0.25)]
TREE = [
    ("pelvis", "hip_r", 0.12),
    ("pelvis", "hip_l", 0.12),
    ("hip_r", "knee_r", 0.45),
    ("knee_r", "ankle_r", 0.42),
    ("pelvis", "neck", 0.55),
    ("neck", "elbow_r", 0.35),
]


def skeleton_of(segments: list[tuple[str, str, float]]) -> Skeleton:
    """The tree of ``segments`` (parent, child, length m), rooted at the first parent."""
    return make_skeleton(segments[0][0], [Segment(*s) for s in segments])


def directions(
    F: int,
    K: int,
    seed: int = 0,
    tilt: float = 0.9,
    speed: float = 1.0,
    in_plane_at_0: bool = False,
) -> np.ndarray:
    """(F, K, 3) smooth unit directions; elevations cross zero about every 40 / speed frames
    (and at frame 0 for every segment if ``in_plane_at_0``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(F)[:, None]
    w1 = speed * rng.uniform(0.05, 0.09, K)
    w2 = speed * rng.uniform(0.02, 0.05, K)
    phase = np.zeros(K) if in_plane_at_0 else rng.uniform(0, 2 * np.pi, K)
    e = tilt * np.sin(w1 * t + phase)
    psi = rng.uniform(0, 2 * np.pi, K) + 0.8 * np.sin(w2 * t + rng.uniform(0, 2 * np.pi, K))
    return np.stack([np.cos(e) * np.cos(psi), np.cos(e) * np.sin(psi), np.sin(e)], axis=-1)


def scene(
    segments: list[tuple[str, str, float]] = ARM,
    F: int = 120,
    seed: int = 0,
    camera: Camera | None = None,
    scale: float = 400.0,
    noise: float = 0.0,
    d: np.ndarray | None = None,
    spec: ScaleSpec | None = None,
    hints: tuple[Hint, ...] = (),
    options: dict | None = None,
    depth_motion: float = 0.0,
) -> tuple[Tracks, Config, np.ndarray, dict]:
    """(tracks, config, truth xyz (F, M, 3) m root-relative, extra) for a moving tree.

    Orthographic by default (``scale`` px/m, root drifting in the image); with a pinhole
    ``camera`` the root moves in 3D at about 3 m (``depth_motion`` m of depth swing).
    """
    sk = skeleton_of(segments)
    K = len(sk.segments)
    if d is None:
        d = directions(F, K, seed)
    xyz = forward_kinematics(sk, d)
    t = np.arange(F)
    rng = np.random.default_rng(seed + 1000)
    if camera is None or camera.model == "orthographic":
        camera = camera or Camera(scale=scale)
        root_uv = np.stack([640 + 30 * np.sin(0.03 * t), 360 + 20 * np.cos(0.02 * t)], axis=1)
        uv = project_orthographic(xyz, root_uv, scale)
        extra = {"root_uv": root_uv, "scale": scale}
    else:
        root = np.stack(
            [
                0.1 * np.sin(0.03 * t),
                0.05 * np.cos(0.02 * t),
                3.0 + depth_motion * np.sin(0.01 * t),
            ],
            axis=1,
        )
        uv = project_pinhole(xyz + root[:, None, :], camera)
        extra = {"root": root}
    uv = uv + noise * rng.standard_normal(uv.shape)
    tracks = Tracks(sk.markers, t.copy(), uv, np.ones(uv.shape[:2]))
    spec = spec or ScaleSpec("given")
    config = Config(sk, camera, spec, hints, options or {})
    return tracks, config, xyz, extra


def signs_of(xyz: np.ndarray, sk: Skeleton) -> np.ndarray:
    """(F, K) +1 where the child is nearer the camera than its parent."""
    dz = xyz[:, 1:, 2] - xyz[:, sk.parents, 2]
    return np.where(dz < 0, 1, -1)


def first_frame_hints(xyz: np.ndarray, sk: Skeleton, frame: int = 0) -> tuple[Hint, ...]:
    """One hint per segment: its true depth order at ``frame`` (index into ``xyz``)."""
    s = signs_of(xyz, sk)[frame]
    return tuple(
        Hint(frame, seg.child, "toward" if s[k] > 0 else "away")
        for k, seg in enumerate(sk.segments)
    )


BODY17 = [
    ("pelvis", "hip_r", 0.12),
    ("hip_r", "knee_r", 0.45),
    ("knee_r", "ankle_r", 0.42),
    ("pelvis", "hip_l", 0.12),
    ("hip_l", "knee_l", 0.45),
    ("knee_l", "ankle_l", 0.42),
    ("pelvis", "spine", 0.25),
    ("spine", "thorax", 0.25),
    ("thorax", "neck", 0.10),
    ("neck", "head", 0.12),
    ("thorax", "shoulder_l", 0.16),
    ("shoulder_l", "elbow_l", 0.30),
    ("elbow_l", "wrist_l", 0.25),
    ("thorax", "shoulder_r", 0.16),
    ("shoulder_r", "elbow_r", 0.30),
    ("elbow_r", "wrist_r", 0.25),
]
