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


# A one-frame spike: the detection's second difference this many times both the noise's
# (SPIKE_NOISE sigmas of it) and the marker's own nearby, its two neighbours' pointing back
SPIKE_BACKGROUND = 6.0
SPIKE_NOISE = 8.0
SPIKE_HALF = 6  # frames either side whose second differences are the marker's background


def spikes(uv: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(F, M) bool: detections of ``uv`` (F, M, 2) px that jump off their marker's course
    for one frame and back (``frames`` (F,) numbers: only three consecutive frames count).

    An isolated glitch of e px makes the second difference 2e at its frame and e, pointing
    the other way, at both neighbours; a real change of motion (a foot landing, a swing
    turning) raises one frame's, or several frames' alike. A spike's second difference
    stands ``SPIKE_BACKGROUND`` times above the marker's own within ``SPIKE_HALF`` frames
    (outside the three it touches) and ``SPIKE_NOISE`` noise sigmas above the noise's (the
    median absolute deviation of all second differences). One 30 px jump at a pendulum's
    turning point, at the edge of two plane passings' windows, had the rest of the swing
    mirrored (336 mm against 7.9 with it left out)."""
    F, M = uv.shape[:2]
    out = np.zeros((F, M), dtype=bool)
    if F < 5:
        return out
    step = np.diff(frames)
    run = np.zeros(F, dtype=bool)
    run[1:-1] = (step[:-1] == 1) & (step[1:] == 1)
    d2 = np.full((F, M, 2), np.nan)
    d2[1:-1] = uv[:-2] - 2 * uv[1:-1] + uv[2:]
    d2[~run] = np.nan
    size = np.linalg.norm(d2, axis=-1)  # (F, M) px
    comp = d2[np.isfinite(d2)]
    if comp.size < 8:
        return out
    sigma = 1.4826 * float(np.median(np.abs(comp - np.median(comp)))) / np.sqrt(6.0)
    floor = SPIKE_NOISE * np.sqrt(6.0) * max(sigma, 0.05)
    # frames 0 and F-1, and frames off a run of three, have no second difference (NaN)
    for t, m in np.argwhere(np.nan_to_num(size, nan=-1.0) > floor):
        if not (np.isfinite(size[t - 1, m]) and np.isfinite(size[t + 1, m])):
            continue
        back = [*range(max(0, t - SPIKE_HALF), t - 1), *range(t + 2, min(F, t + SPIKE_HALF + 1))]
        near = size[back, m]
        near = near[np.isfinite(near)]
        if near.size < 4 or size[t, m] < SPIKE_BACKGROUND * float(np.median(near)):
            continue
        # both neighbours raised about half as much, pointing back: a spike, not a turn
        if all(
            size[u, m] > 0.3 * size[t, m] and float(d2[u, m] @ d2[t, m]) < 0 for u in (t - 1, t + 1)
        ):
            out[t, m] = True
    return out


__all__ = ["GROSS_REL", "gross_outliers", "spikes"]
