"""The smallest feasible scale, made unbiased under pixel noise for many-segment bodies.

Under orthography a segment's smoothed image length m_k(t) (px) is at most s L_k, with
equality where it lies in the image plane. The plain rule, s = max over segments and frames
of m / L, is biased up by noise: the max picks the noisiest (short) segment, 6 % too large
on body17 at 1 px even after smoothing. Here each segment k gives its own peak ratio
``r_k = max_t m_k(t) / L_k`` with a noise ``e_k`` (px noise of the smoothed length over L_k,
widened by the expected excess of a max over the segment's independent near-peak samples),
and the segments are combined by maximum likelihood under a three-part mixture per segment:

- it reached the image plane (prior ``P_PLANE``): ``r_k ~ N(s, e_k)``;
- it never did: ``r_k`` anywhere below ``s`` (uniform on [0, s], blurred by the noise);
- it is an outlier (``P_OUTLIER``: a non-rigid or mislabelled segment): uniform on [0, 2 s].

Segments of a moving body mostly pass through the image plane, so their peaks cluster at
the true s and pin it; one noisy peak above the cluster costs only the outlier's likelihood
instead of setting the scale; segments that never reach the plane are explained by the
second part. Noise-free, the estimate is the largest peak ratio (exact when that segment
lies in the plane at some frame), since every peak above s is impossible there.

Shapes: F frames, K segments; px, metres, px/m.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.special import log_ndtr

from .smoothing import local_quadratic

P_PLANE = 0.5  # prior that a segment's track reaches the image plane
P_OUTLIER = 0.05  # prior that a segment's peak is wrong (non-rigid, mislabelled)
REL_FLOOR = 1e-6  # relative noise floor: noise-free peaks still have a finite width


SPIKE_MADS = 8.0  # a length this many robust deviations above its neighbours' median ...
SPIKE_REL = 0.2  # ... and this fraction longer than it is a detection error, not a pose
SPIKE_EDGE_REL = 1.0  # ... (twice the median) within SPIKE_HALF rows of either end
SPIKE_HALF = 2  # rows either side: outliers up to two frames long are caught


def length_spikes(
    length: np.ndarray,
    half: int = SPIKE_HALF,
    rel: float = SPIKE_REL,
    edge_rel: float = SPIKE_EDGE_REL,
) -> np.ndarray:
    """(F, K) bool: frames where a segment's image length ``length`` (F, K) px (NaN where
    unseen) jumps far above the median of the frames within ``half`` rows either side.

    A rigid segment's image length changes smoothly; one marker detected 1,000 px off in a
    single frame made that segment look three times its length, and with two segments the
    mixture below cannot call it an outlier (it took a synthetic arm's min_feasible scale
    from 465 to 1,402 px/m, 291 mm MPJPE). Only lengths *above* their neighbours are
    flagged: a too-short one bounds nothing. All three thresholds must be passed (SPIKE_MADS
    robust deviations of the segment's own scatter about its running median, SPIKE_REL of
    the median, and SPIKE_REL above the segment's longest unflagged length), so noise and
    the curvature of a smooth peak never are. The window is
    short (±2 rows): at ±4, the CMU walk seen from above had its legs' true peaks flagged
    (a leg's image length rises and falls within a few frames there). ``rel`` and
    ``edge_rel`` replace SPIKE_REL and SPIKE_EDGE_REL (:func:`posefit.solvers.outliers.
    gross_outliers` asks for a doubling).
    """
    F, K = length.shape
    if F < 3:
        return np.zeros((F, K), dtype=bool)
    pad = np.pad(length, ((half, half), (0, 0)), constant_values=np.nan)
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1, axis=0)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows: no median
        med = np.nanmedian(windows, axis=-1)
        dev = length - med
        mad = 1.4826 * np.nanmedian(np.abs(dev), axis=0)
    # within ``half`` of either end the window is one-sided, and a segment turning fast
    # toward the line of sight there looks like a spike (the CMU walk from above, frame 0,
    # noise-free): only a doubling is judged there
    share = np.full((F, 1), rel)
    share[:half], share[F - half :] = edge_rel, edge_rel
    with np.errstate(invalid="ignore"):
        local = (dev > SPIKE_MADS * np.nan_to_num(mad)) & (dev > share * med)
        # and above everything else the segment shows: only a length that would set the
        # segment's peak is judged (the CMU walk seen from above, at 1 px, has legs whose
        # image length rises and falls within a few frames: such frames are real motion)
        rest = np.where(local | ~np.isfinite(length), -np.inf, length).max(axis=0)
        return local & (length > (1.0 + rel) * rest)


def smoothed_lengths(length: np.ndarray, t: np.ndarray, half: int) -> np.ndarray:
    """(F, K) px: each segment's image length ``length`` (F, K) px (NaN where unseen) fitted
    by a local quadratic in the frame numbers ``t`` (F,) within ``half`` of each frame; NaN
    where fewer than 5 points are available.

    The length, not the image vector, is smoothed: a segment swinging fast in the image
    (a shank at 30 fps) turns its vector's components into curves a quadratic overshoots (5 %
    too long noise-free), while its length near a pass through the image plane is a smooth
    maximum a quadratic keeps (to fourth order).
    """
    return local_quadratic(length[..., None], t, half)[..., 0]


def max_of_normals(n: float) -> tuple[float, float]:
    """(mean, standard deviation) of the largest of ``n`` >= 1 independent standard normal
    draws (n may be fractional), by quadrature of its density n phi(x) Phi(x)^(n-1)."""
    x = np.linspace(-6.0, 8.0, 2801)
    dens = n * np.exp(-0.5 * x**2 - 0.5 * np.log(2 * np.pi) + (n - 1) * log_ndtr(x))
    dens /= np.trapezoid(dens, x)
    mean = float(np.trapezoid(x * dens, x))
    return mean, float(np.sqrt(np.trapezoid((x - mean) ** 2 * dens, x)))


def peak_ratios(
    smoothed_length: np.ndarray, lengths: np.ndarray, sigma_len: float, half: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment: the peak ratio ``r`` (K,) px/m, its noise ``e`` (K,) px/m and the frame
    index of the peak (K,) (-1 where the segment is never measured).

    ``smoothed_length``: (F, K) px, NaN where unknown, smoothed over ``half`` frames either
    side; ``sigma_len``: px noise of one smoothed length. The max over the n samples near the
    peak (within 2 sigma of it; about n / (half + 1) of them independent) overshoots by the
    expected max of that many normals: that excess is taken off the peak, and the max's own
    spread is its noise.
    """
    K = smoothed_length.shape[1]
    r = np.full(K, np.nan)
    e = np.full(K, np.nan)
    at = np.full(K, -1)
    for k in range(K):
        m = smoothed_length[:, k]
        ok = np.isfinite(m)
        if not ok.any():
            continue
        i = int(np.nanargmax(m))
        peak = m[i]
        if sigma_len > 0:
            n = np.count_nonzero(m[ok] >= peak - 2.0 * sigma_len)
            bias, spread = max_of_normals(max(1.0, n / (half + 1.0)))
        else:
            bias, spread = 0.0, 1.0
        lowered = peak - bias * sigma_len
        if lowered <= 0:
            # never longer in the image than the noise (pointing at the camera, or its two
            # markers on one pixel): no bound on the scale (it took the estimate to zero or
            # below, with log(0) on the way)
            continue
        r[k] = lowered / lengths[k]
        e[k] = max(spread * sigma_len, REL_FLOOR * peak) / lengths[k]
        at[k] = i
    return r, e, at


def _parts(s: float, r: np.ndarray, e: np.ndarray) -> np.ndarray:
    """(3, K) log densities of each segment's peak under the three parts, given ``s``."""
    z = (r - s) / e
    log_plane = np.log(P_PLANE) - 0.5 * z**2 - np.log(e * np.sqrt(2 * np.pi))
    # uniform on [0, s] blurred by the noise: P(true < s) density ~ Phi((s - r) / e) / s
    log_below = np.log(1.0 - P_PLANE - P_OUTLIER) + log_ndtr(-z) - np.log(s)
    log_out = np.full_like(r, np.log(P_OUTLIER) - np.log(2.0 * s))
    return np.stack([log_plane, log_below, log_out])


def _log_likelihood(s: float, r: np.ndarray, e: np.ndarray) -> float:
    """Sum over segments of the mixture's log density of ``r`` given the scale ``s``."""
    return float(np.logaddexp.reduce(_parts(s, r, e), axis=0).sum())


def standard_error(s: float, r: np.ndarray, e: np.ndarray) -> float:
    """px/m: the standard error of ``s`` from the segments the mixture places in the image
    plane (their responsibilities over their noise variances, NaN entries ignored)."""
    ok = np.isfinite(r) & np.isfinite(e)
    parts = _parts(s, r[ok], e[ok])
    resp = np.exp(parts[0] - np.logaddexp.reduce(parts, axis=0))
    info = float(np.sum(resp / e[ok] ** 2))
    return 1.0 / np.sqrt(info) if info > 0 else float(np.max(e[ok]))


def mixture_scale(r: np.ndarray, e: np.ndarray) -> tuple[float, int]:
    """(s px/m, index of the segment whose peak is nearest s): the maximum-likelihood scale
    given per-segment peak ratios ``r`` (K,) and their noise ``e`` (K,), NaN entries ignored.

    The likelihood is evaluated at every peak and on a fine grid between the smallest and the
    largest peak, then polished by a golden-section search around the best point.
    """
    ok = np.isfinite(r) & np.isfinite(e)
    r, e = r[ok], e[ok]
    idx = np.flatnonzero(ok)
    if r.size == 1:
        return float(r[0]), int(idx[0])
    lo, hi = float(r.min()), float(r.max())
    grid = np.unique(np.concatenate([r, np.linspace(lo, hi, 400)]))
    ll = np.array([_log_likelihood(s, r, e) for s in grid])
    j = int(np.argmax(ll))
    a = grid[max(j - 1, 0)]
    b = grid[min(j + 1, grid.size - 1)]
    best, best_ll = grid[j], ll[j]
    g = (np.sqrt(5) - 1) / 2
    for _ in range(40):
        if b - a <= 1e-12 * max(abs(best), 1.0):
            break
        c, d = b - g * (b - a), a + g * (b - a)
        if _log_likelihood(c, r, e) > _log_likelihood(d, r, e):
            b = d
        else:
            a = c
        mid = 0.5 * (a + b)
        mid_ll = _log_likelihood(mid, r, e)
        if mid_ll > best_ll:
            best, best_ll = mid, mid_ll
    nearest = int(idx[int(np.argmin(np.abs(r - best) / e))])
    return float(best), nearest


__all__ = [
    "P_OUTLIER",
    "P_PLANE",
    "length_spikes",
    "max_of_normals",
    "mixture_scale",
    "peak_ratios",
    "smoothed_lengths",
    "standard_error",
]
