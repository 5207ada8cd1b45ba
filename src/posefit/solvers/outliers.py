"""Detections so far off that no pose explains them: left out of the fit as missing.

A tracker's glitch (a blob found across the image, a coordinate typed 100 times too large)
gives one marker a position that makes its segments many times longer than they are in any
other frame. Least squares then pulls the whole pose toward it (the seed's tour jump with
one elbow at x = 100,000 px: 19 observations of 120 far from the fit, the refinement
failing from 10^7 px on), and even the pseudo-Huber loss leaves the marker's segment
guessed. Such a detection is not data about the pose.

Rule: a segment's image length at least twice the median of the frames within two rows
either side and twice its longest length in every other frame (:func:`posefit.solvers.
scale_estimate.length_spikes` with ``rel`` 1) is a gross spike; of its two markers, the one
whose position is farther from its own median over those frames is blamed. No pose of a
rigid segment doubles its image length within two frames unless the subject halves its
distance to the camera in that time.

Shapes: F frames, M markers, K = M - 1 segments; px.
"""

from __future__ import annotations

import warnings

import numpy as np

from .init import segment_vectors_of
from .scale_estimate import SPIKE_HALF, length_spikes

GROSS_REL = 1.0  # a length this fraction above its neighbours and its own peak elsewhere


def gross_outliers(uv: np.ndarray, parents: np.ndarray, half: int = SPIKE_HALF) -> np.ndarray:
    """(F, M) bool: the detections of ``uv`` (F, M, 2) px (NaN where unseen) that a gross
    length spike of one of their segments blames (module docstring); ``parents`` (K,)."""
    F, M = uv.shape[:2]
    out = np.zeros((F, M), dtype=bool)
    if F < 3:
        return out
    length = np.linalg.norm(segment_vectors_of(uv, parents), axis=-1)
    spikes = length_spikes(length, half, rel=GROSS_REL, edge_rel=GROSS_REL)
    if not spikes.any():
        return out
    pad = np.pad(uv, ((half, half), (0, 0), (0, 0)), constant_values=np.nan)
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1, axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a marker unseen all round
        med = np.nanmedian(windows, axis=-1)  # (F, M, 2)
    off = np.nan_to_num(np.linalg.norm(uv - med, axis=-1), nan=-1.0)  # (F, M) px
    for f, k in zip(*np.nonzero(spikes), strict=True):
        child, parent = k + 1, parents[k]
        out[f, child if off[f, child] >= off[f, parent] else parent] = True
    return out


__all__ = ["GROSS_REL", "gross_outliers"]
