"""Small known 3D motions to film: a pendulum and a moving arm, in camera coordinates.

Each returns a :class:`posefit.model.Skeleton` and positions (F, M, 3) metres in the camera's
axes (OpenCV: X right, Y down, Z forward), markers in skeleton order, root first. Any other
motion (a motion-capture clip, a simulated scene) renders the same way: pass its arrays to
:func:`posefit.video.render.render_markers`.
"""

from __future__ import annotations

import numpy as np

from ..model import Segment, Skeleton
from ..skeleton import make_skeleton

GRAVITY = 9.81  # m/s²


def pendulum(
    n_frames: int = 120,
    fps: float = 30.0,
    length: float = 0.5,
    amplitude_deg: float = 30.0,
    plane_deg: float = 35.0,
    pivot: tuple[float, float, float] = (0.0, -0.3, 2.0),
) -> tuple[Skeleton, np.ndarray]:
    """A lightly damped pendulum (small-angle frequency sqrt(g/L)) swinging in a vertical
    plane turned ``plane_deg`` from the image plane, so the bob also moves in depth."""
    t = np.arange(n_frames) / fps
    theta = np.radians(amplitude_deg) * np.cos(np.sqrt(GRAVITY / length) * t) * np.exp(-0.05 * t)
    phi = np.radians(plane_deg)
    h = np.array([np.cos(phi), 0.0, np.sin(phi)])
    down = np.array([0.0, 1.0, 0.0])
    p = np.asarray(pivot, float)
    bob = p + length * (np.sin(theta)[:, None] * h + np.cos(theta)[:, None] * down)
    skeleton = make_skeleton("pivot", [Segment("pivot", "bob", length)])
    return skeleton, np.stack([np.broadcast_to(p, bob.shape), bob], axis=1)


def arm(
    n_frames: int = 120,
    fps: float = 30.0,
    upper: float = 0.30,
    fore: float = 0.25,
    shoulder: tuple[float, float, float] = (-0.1, -0.2, 1.6),
) -> tuple[Skeleton, np.ndarray]:
    """Shoulder (fixed) - elbow - wrist: the arm swings forward and back (toward and away
    from the camera), lifts sideways and bends at the elbow, on incommensurate periods."""
    t = np.arange(n_frames) / fps
    flex = np.radians(20 + 50 * np.sin(2 * np.pi * t / 3.0))
    abduct = np.radians(25 + 15 * np.sin(2 * np.pi * t / 4.1))
    bend = np.radians(45 + 35 * np.sin(2 * np.pi * t / 2.3 + 1.0))
    d1 = _direction(flex, abduct)
    d2 = _direction(flex + bend, 0.6 * abduct)
    s = np.asarray(shoulder, float)
    elbow = s + upper * d1
    wrist = elbow + fore * d2
    skeleton = make_skeleton(
        "shoulder",
        [Segment("shoulder", "elbow", upper), Segment("elbow", "wrist", fore)],
    )
    return skeleton, np.stack([np.broadcast_to(s, elbow.shape), elbow, wrist], axis=1)


def _direction(flex: np.ndarray, abduct: np.ndarray) -> np.ndarray:
    """Unit vectors (F, 3): hanging down (+Y) at zero angles; flexion raises it toward the
    camera (-Z), abduction out to the right (+X)."""
    return np.stack(
        [np.sin(abduct), np.cos(abduct) * np.cos(flex), -np.cos(abduct) * np.sin(flex)], axis=1
    )


SCENES = {"pendulum": pendulum, "arm": arm}
