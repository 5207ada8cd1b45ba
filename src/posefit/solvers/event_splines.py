"""The smoothing splines that judge a plane passing: for each event, the smoothest signed
depth that explains the observed cosines under each hypothesis (keep the sign, or flip it),
and their costs. Batched over events; used by :mod:`posefit.solvers.branches`.

Each spline solves ``min_z Σ w (cos_obs - sqrt(1 - z²))² + Σ (z'')² / acc_var`` by
Gauss-Newton. Its normal equations are pentadiagonal (the second difference couples three
frames), so a batch of events is one block-diagonal banded system for LAPACK's banded
solver (``scipy.linalg.solve_banded``): linear in the frames, where a dense solve per event
is cubic (1,000 body17 frames: the sign stage 280 -> 90 ms, the whole fit 0.95 -> 0.73 s).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .smoothing import accel_coefficients

ITER = 10  # Gauss-Newton steps of an event's spline
BUCKET = 16  # frames: events' splines are solved in groups padded to a multiple of this
CHUNK = 48  # events per batched spline solve
HINT_MARGIN = 0.03  # |z| at which a hinted frame's spline is held on the hint's side
Z_MAX = 0.99  # |z| the splines stay within (sqrt(1 - z²)'s slope is infinite at 1)
# ... so an observed cosine below that clip's counts as the clip's: a segment within 8 deg
# of the line of sight could not be fitted at all, both hypotheses took the same huge cost,
# and the misfit refit and flip_cost then decided every crossing next to it a touch (a
# segment spinning half a turn a second, seen from the side at 30 fps: 196 mm noise-free)
COS_FLOOR = float(np.sqrt(1 - Z_MAX**2))


def event_costs(
    t: np.ndarray,
    cos_obs: np.ndarray,
    w: np.ndarray,
    mag: np.ndarray,
    windows: list[tuple[np.ndarray, int]],
    acc_var: float | np.ndarray,
    iterations: int = ITER,
    excursions: list | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(E, 2) cost of (keep, flip) for each event, batched; with ``excursions`` (per event
    (first, end) indices into its frames, or None) (E, 3): also of a keep with a visit to
    the far side over those frames (two crossings; inf where None).

    For each event, ``windows[e] = (idx, split)``: the frames it spans and the index (into
    ``idx``) of its first frame after the sign would change. Each hypothesis is the smoothest
    signed depth ``z`` explaining the observed cosines (in-plane length / true length):
    ``min_z Σ w (cos_obs - sqrt(1 - z²))² + Σ (z'')² / acc_var`` by Gauss-Newton from the
    magnitudes signed as the hypothesis says. The model is even in ``z``, so near the plane
    the data rightly say nothing of the sign and the acceleration prior decides: a crossing
    is a smooth line through zero, a false one a V; a genuine touch a parabola, a false
    crossing a fold. ``t`` frame numbers, ``cos_obs``, ``w`` (1 / noise variance of the
    cosine, 0 where unobserved) and ``mag`` (the smoothed ``|z|`` the splines start from) are
    indexed by ``idx``. Also returns the solutions (E, 2 or 3, N) (relative to the left
    side's sign +1), whose signs tell on which side of the plane the frames of the
    near-plane stretch are, and (E, 2 or 3) the data part of each cost (the cosines' misfit
    without the prior: how much the data themselves tell the hypotheses apart).
    """
    E = len(windows)
    H = 2 if excursions is None else 3
    if E == 0:
        return np.zeros((0, H)), np.zeros((0, H, 0)), np.zeros((0, H))
    sizes = np.array([idx.size for idx, _ in windows])
    # events are solved in groups padded to a common length (a multiple of BUCKET frames):
    # one long near-plane stretch must not make every event's arrays as large as its own
    groups = np.maximum(3, -(-sizes // BUCKET) * BUCKET)
    out = np.zeros((E, H))
    fit = np.zeros((E, H))
    zs = np.zeros((E, H, int(groups.max())))
    acc = np.broadcast_to(np.asarray(acc_var, dtype=float), (E,))
    for size in np.unique(groups):
        same = np.flatnonzero(groups == size)
        # in chunks: all at once, 1,000 body17 frames' arrays outgrew the caches; one segment
        # at a time, 100 frames paid numpy's per-call overhead
        for sel in np.array_split(same, -(-same.size // CHUNK)):
            away = None if excursions is None else [excursions[e] for e in sel]
            o, z, d = _event_splines(t, cos_obs, w, mag, [windows[e] for e in sel], int(size),
                                     acc[sel], iterations, away)  # fmt: skip
            out[sel] = o
            fit[sel] = d
            zs[sel, :, :size] = z
    return out, zs, fit


def _event_splines(t, cos_obs, w, mag, windows, N, acc_var, iterations, excursions=None):
    """:func:`event_costs` for events of at most ``N`` frames, padded to ``N``; ``acc_var``
    (E,) per event."""
    E = len(windows)
    tt = np.zeros((E, N))
    cc = np.zeros((E, N))
    ww = np.zeros((E, N))
    mm = np.zeros((E, N))
    right = np.zeros((E, N), dtype=bool)
    n_free = np.zeros(E, dtype=int)
    for e, (idx, split) in enumerate(windows):
        n = n_free[e] = idx.size
        tt[e, :n] = t[idx]
        tt[e, n:] = t[idx[-1]] + np.arange(1, N - n + 1)  # padding: unobserved, free
        cc[e, :n], ww[e, :n], mm[e, :n] = np.maximum(cos_obs[idx], COS_FLOOR), w[idx], mag[idx]
        mm[e, n:] = mag[idx[-1]]
        right[e, split:] = True
    # padding frames are outside the event: its spline must not pay for them. (Paid for, a
    # straight continuation ran into the ±0.99 clip, so an event's cost depended on the
    # other events' lengths; real crossings a few frames before the sequence's end were
    # judged touches: body17 at 1 px, 26.7 -> 22.0 mm when this was done for those only;
    # for all events bench/windows.py's means moved 0.2-1.2 mm down, 131_01's side
    # orthographic window with hints 51 -> 57 mm.) Not the frames before an event cut by
    # the sequence's start: freeing those made the CMU arm worse (131_01 side, 1 px, scale
    # estimated: 105 -> 169 mm), probably via the frame-0 hints
    coef = _event_prior(tt, n_free, acc_var)
    # the hypotheses in one batch: rows 0..E-1 keep the sign, E..2E-1 flip it at the split,
    # then (with excursions) keep it with a visit to the far side
    sides = [np.ones((E, N)), np.where(right, -1.0, 1.0)]
    has = np.zeros(E, dtype=bool)
    if excursions is not None:
        away = np.ones((E, N))
        for e, x in enumerate(excursions):
            if x is not None:
                away[e, x[0] : x[1]], has[e] = -1.0, True
        sides.append(away)
    H = len(sides)
    coef = np.tile(coef, (H, 1, 1))
    cc, ww = np.tile(cc, (H, 1)), np.tile(ww, (H, 1))
    z = np.concatenate(sides) * np.tile(np.clip(mm, 0, Z_MAX), (H, 1))
    z = spline_steps(coef, cc, ww, z, iterations)
    cost = spline_cost(coef, cc, ww, z).reshape(H, E).T
    data = _data_cost(cc, ww, z).reshape(H, E).T
    if H == 3:
        cost[~has, 2] = np.inf
        data[~has, 2] = np.inf
    return cost, z.reshape(H, E, N).transpose(1, 0, 2), data


def _event_prior(tt: np.ndarray, n_free: np.ndarray, acc_var: np.ndarray) -> np.ndarray:
    """(B, N-2, 3) second-difference weights over 1 / sqrt(``acc_var``) (B,) for frame
    numbers ``tt`` (B, N) padded beyond each row's first ``n_free`` (B,) frames; the rows
    that reach into the padding weigh nothing."""
    coef = accel_coefficients(tt) / np.sqrt(acc_var)[:, None, None]
    return coef * (np.arange(tt.shape[1] - 2)[None, :] + 2 < n_free[:, None])[..., None]


def second_differences(coef: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(B, N-2) weighted second differences of ``z`` (B, N); ``coef`` (B, N-2, 3) or
    (N-2, 3), the three-point weights of :func:`accel_coefficients` (scaled as wanted)."""
    return coef[..., 0] * z[:, :-2] + coef[..., 1] * z[:, 1:-1] + coef[..., 2] * z[:, 2:]


def _data_cost(cc: np.ndarray, ww: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(B,) the data part of :func:`spline_cost`: ``Σ ww (cc - sqrt(1 - z²))²``."""
    return (ww * (cc - np.sqrt(np.clip(1 - z**2, 1e-6, None))) ** 2).sum(1)


def spline_cost(coef: np.ndarray, cc: np.ndarray, ww: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(B,) ``Σ ww (cc - sqrt(1 - z²))² + Σ (D z)²`` of splines ``z`` (B, N), with ``D`` the
    second differences weighted by ``coef`` (B, N-2, 3) or (N-2, 3)."""
    root = np.sqrt(np.clip(1 - z**2, 1e-6, None))
    return (ww * (cc - root) ** 2).sum(1) + (second_differences(coef, z) ** 2).sum(1)


def _prior_bands(coef: np.ndarray, B: int, N: int) -> np.ndarray:
    """(B, 5, N) ``DᵀD`` in LAPACK's general banded storage (``ab[2 + i - j, j] = A[i, j]``,
    two bands either side) for the second differences weighted by ``coef``."""
    coef = np.broadcast_to(coef, (B, max(N - 2, 0), 3))
    a, b, c = coef[..., 0], coef[..., 1], coef[..., 2]
    ab = np.zeros((B, 5, N))
    ab[:, 2, :-2] += a * a
    ab[:, 2, 1:-1] += b * b
    ab[:, 2, 2:] += c * c
    ab[:, 1, 1:-1] += a * b  # A[i, i+1] at column i+1
    ab[:, 1, 2:] += b * c
    ab[:, 0, 2:] += a * c  # A[i, i+2] at column i+2
    ab[:, 3, :-1] = ab[:, 1, 1:]  # symmetric: A[j+1, j] = A[j, j+1]
    ab[:, 4, :-2] = ab[:, 0, 2:]
    return ab


def spline_steps(
    coef: np.ndarray,
    cc: np.ndarray,
    ww: np.ndarray,
    z: np.ndarray,
    iterations: int,
    hold: np.ndarray | None = None,
) -> np.ndarray:
    """Gauss-Newton on :func:`spline_cost` for a batch: ``coef`` (B, N-2, 3) or (N-2, 3),
    ``cc``, ``ww`` (B, N) or (N,), starts ``z`` (B, N). With ``hold`` (B, N) in {-1, 0, +1}
    the frames where it is ±1 are held at least ``HINT_MARGIN`` on that side (projected: a
    frame at its bound that the step would push across stays where it is)."""
    B, N = z.shape
    prior = _prior_bands(coef, B, N)
    held = None if hold is None else hold != 0
    # the batch as one block-diagonal system: the bands of neighbouring blocks never meet,
    # since each block's bands are zero outside it
    for _ in range(iterations):
        root = np.sqrt(np.clip(1 - z**2, 1e-6, None))
        J = z / root
        ab = prior.copy()
        ab[:, 2] += 1e-9 + ww * J * J
        acc = second_differences(coef, z)
        g = -ww * J * (cc - root) - _transpose_differences(coef, acc, N)
        if held is not None:
            free = (~(held & (hold * z <= HINT_MARGIN + 1e-9) & (hold * g < 0))).astype(float)
            # a frame held at its bound: its row and column become the identity's
            for band, shift in ((0, 2), (1, 1), (3, -1), (4, -2)):
                ab[:, band] *= free * np.roll(free, shift, axis=1)
            ab[:, 2] = ab[:, 2] * free + (1 - free)
            g = g * free
        flat = ab.transpose(1, 0, 2).reshape(5, B * N)
        step = sla.solve_banded((2, 2), flat, g.ravel(), check_finite=False).reshape(B, N)
        z = np.clip(z + np.clip(step, -0.2, 0.2), -Z_MAX, Z_MAX)
        if held is not None:
            z = np.where(held, hold * np.maximum(hold * z, HINT_MARGIN), z)
    return z


def _transpose_differences(coef: np.ndarray, acc: np.ndarray, N: int) -> np.ndarray:
    """(B, N) ``Dᵀ acc`` for the second differences weighted by ``coef``."""
    out = np.zeros((acc.shape[0], N))
    out[:, :-2] += coef[..., 0] * acc
    out[:, 1:-1] += coef[..., 1] * acc
    out[:, 2:] += coef[..., 2] * acc
    return out


def hinted_splines(
    t: np.ndarray,
    cos_obs: np.ndarray,
    w: np.ndarray,
    mag: np.ndarray,
    jobs: list[tuple[np.ndarray, int, float, list[tuple[int, int]]]],
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Hinted events, batched: for each job ``(idx, split, acc_var, cons)`` (an event's
    frames ``idx`` (n,) into the data arrays, as for :func:`event_costs`; its prior; the
    constrained positions ``cons`` [(position in idx, sign)]), the (2, 2) costs and (2, 2, n)
    splines per (state of the run before it, 0: +1, 1: -1; hypothesis keep / flip), each
    held to the relative side ``sign * state`` at the constrained positions, at least
    ``HINT_MARGIN`` off the plane; and (2, 2) the sign changes each combination's starting
    pattern has."""
    if not jobs:
        return []
    N = max(3, max(idx.size for idx, *_ in jobs))
    combos = [(state, hyp) for state in (0, 1) for hyp in (0, 1)]
    rows = {k: [] for k in ("tt", "cc", "ww", "mm", "sides", "hold", "n", "acc")}
    changes_all = []
    for idx, split, acc_var, cons in jobs:
        n = idx.size
        pos = np.array([p for p, _ in cons])
        tt = np.concatenate([t[idx], t[idx[-1]] + np.arange(1, N - n + 1)])  # padding: free
        pad = np.zeros(N - n)
        mm = np.concatenate([np.clip(mag[idx], 0.0, Z_MAX), pad])
        cc = np.concatenate([np.maximum(cos_obs[idx], COS_FLOOR), pad])
        ww = np.concatenate([w[idx], pad])
        changes = np.zeros((2, 2), dtype=int)
        for state, hyp in combos:
            req = np.array([sign * (1 - 2 * state) for _, sign in cons], dtype=float)
            side = np.ones(N)
            if hyp == 1:
                lo = int(pos[req > 0].max()) + 1 if (req > 0).any() else 0
                hi = int(pos[req < 0].min()) if (req < 0).any() else n
                side[:n] = np.where(np.arange(n) < min(max(split, lo), hi), 1.0, -1.0)
            side[pos] = req
            hold = np.zeros(N)
            hold[pos] = req
            changes[state, hyp] = int(np.count_nonzero(np.diff(side[:n])))
            for k, v in (("tt", tt), ("cc", cc), ("ww", ww), ("mm", mm), ("sides", side),
                         ("hold", hold), ("n", n), ("acc", acc_var)):  # fmt: skip
                rows[k].append(v)
        changes_all.append(changes)
    tt, cc, ww, mm, sides, hold = (np.array(rows[k]) for k in ("tt", "cc", "ww", "mm", "sides",
                                                             "hold"))  # fmt: skip
    coef = _event_prior(tt, np.array(rows["n"]), np.array(rows["acc"]))
    z0 = sides * mm
    z0 = np.where(hold != 0, hold * np.maximum(mm, HINT_MARGIN), z0)
    zs = spline_steps(coef, cc, ww, z0, ITER, hold)
    cost = spline_cost(coef, cc, ww, zs)
    # Gauss-Newton on an even data term keeps to the basin it starts in: a spline that runs
    # through the plane from its start stays a crossing held off it at the hinted frame (a
    # kink) where a touch fits. So each combination starts again from the others' magnitudes.
    pairs = np.array([(4 * j + c, 4 * j + o) for j in range(len(jobs)) for c in range(4)
                      for o in range(4) if o != c])  # fmt: skip
    c_rows, o_rows = pairs[:, 0], pairs[:, 1]
    z_again = spline_steps(coef[c_rows], cc[c_rows], ww[c_rows],
                           sides[c_rows] * np.abs(zs[o_rows]), ITER, hold[c_rows])  # fmt: skip
    again = spline_cost(coef[c_rows], cc[c_rows], ww[c_rows], z_again)
    for r, ca, za in zip(c_rows, again, z_again, strict=True):
        if ca < cost[r]:
            cost[r], zs[r] = ca, za
    out = []
    for j, (idx, *_) in enumerate(jobs):
        sel = slice(4 * j, 4 * j + 4)
        out.append((cost[sel].reshape(2, 2), zs[sel, : idx.size].reshape(2, 2, -1),
                    changes_all[j]))  # fmt: skip
    return out
