"""Smoothing in time on frame numbers with gaps: a local quadratic (a Savitzky-Golay filter
that respects frame gaps and missing points, shared by the scale estimate and the noise
estimate of the fit) and the three-point second difference (the smoothness terms of the
event splines and of the refinement)."""

from __future__ import annotations

import numpy as np


def local_quadratic(
    values: np.ndarray, t: np.ndarray, half: int, weights: np.ndarray | None = None
) -> np.ndarray:
    """Each series fitted by a weighted quadratic in the frame numbers around every frame.

    ``values``: (F, K, D), NaN where missing; ``t``: (F,) frame numbers (gaps allowed);
    ``half``: the fit uses the frames within ``half`` sampling steps (the frame numbers'
    common step: tracks numbered 0, 2, 4, ... are sampled every other frame, and ``half``
    frame numbers would leave too few points to smooth, the noise estimated as 0 and the
    scale 7 % too large); ``weights``: (F, K) or None. Returns (F, K, D), the quadratic's
    value at each frame, NaN where fewer than 5 points (or no weight) are available. A
    quadratic through a smooth peak keeps the peak's height to fourth order while averaging
    single-frame noise down.
    """
    F, K, D = values.shape
    wts = np.ones((F, K)) if weights is None else weights
    t = t.astype(float) / frame_step(t)
    S = np.zeros((F, K, 5))
    T = np.zeros((F, K, D, 3))
    N = np.zeros((F, K))
    for j in range(-half, half + 1):
        idx = np.arange(F) + j
        inside = (idx >= 0) & (idx < F)
        src = np.clip(idx, 0, F - 1)
        tau = np.where(inside, t[src] - t, np.inf)
        near = inside & (np.abs(tau) <= half)
        val = values[src]
        ok = near[:, None] & np.isfinite(val).all(axis=-1)
        tau = np.where(near, tau, 0.0)[:, None]
        w = ok * wts[src]
        N += ok
        for p in range(5):
            S[..., p] += w * tau**p
        y = np.where(ok[..., None], val, 0.0)
        for p in range(3):
            T[..., p] += y * (w * tau**p)[..., None]
    A = np.stack([np.stack([S[..., i + j] for j in range(3)], axis=-1) for i in range(3)], axis=-2)
    enough = (N >= 5) & (S[..., 0] > 0)
    A = np.where(enough[..., None, None], A, np.eye(3))
    with np.errstate(invalid="ignore"):
        coef = np.linalg.solve(A[:, :, None], T[..., None])[..., 0]  # (F, K, D, 3)
    out = coef[..., 0]
    out[~enough] = np.nan
    return out


def frame_step(frames: np.ndarray) -> float:
    """The sampling step of frame numbers ``frames`` (F,) increasing: their most common
    difference, the smallest of a tie (1 for fewer than two frames). Not their greatest
    common divisor: one odd frame in a clip numbered 0, 2, 4, ... would set it back to 1
    (a gap is a gap of some steps; an odd frame, a fraction of one)."""
    d = np.diff(np.asarray(frames, dtype=float))
    d = d[d > 0]
    if not d.size:
        return 1.0
    values, counts = np.unique(d, return_counts=True)
    return float(values[np.argmax(counts)])


def accel_coefficients(frames: np.ndarray) -> np.ndarray:
    """(..., F-2, 3) weights (a, b, c) with x'' ≈ a x[i-1] + b x[i] + c x[i+1], per frame², for
    frame numbers ``frames`` (..., F) with gaps (the three-point formula on an uneven grid)."""
    t = np.asarray(frames, dtype=float)
    if t.shape[-1] < 3:
        return np.zeros((*t.shape[:-1], 0, 3))
    h1 = t[..., 1:-1] - t[..., :-2]
    h2 = t[..., 2:] - t[..., 1:-1]
    s = 2.0 / (h1 + h2)
    return np.stack([s / h1, -s * (1 / h1 + 1 / h2), s / h2], axis=-1)
