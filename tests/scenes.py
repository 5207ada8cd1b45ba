"""The synthetic tree scenes of :mod:`posefit.tree_scenes`, and the tests' MPJPE in metres."""

from __future__ import annotations

import numpy as np

from posefit.tree_scenes import (
    ARM,
    BODY17,
    TREE,
    directions,
    first_frame_hints,
    scene,
    signs_of,
    skeleton_of,
)

__all__ = [
    "ARM",
    "BODY17",
    "TREE",
    "directions",
    "first_frame_hints",
    "mpjpe",
    "scene",
    "signs_of",
    "skeleton_of",
]


def mpjpe(a: np.ndarray, b: np.ndarray) -> float:
    """Mean per-joint position error (m) over non-root markers."""
    return float(np.nanmean(np.linalg.norm(a[:, 1:] - b[:, 1:], axis=-1)))
