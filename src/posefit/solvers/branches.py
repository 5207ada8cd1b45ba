"""Depth-sign branches over time: runs, plane-passing events, hints, joint limits.

Under orthography (and weak perspective) each segment's direction in a frame is one of two
mirror images ``(x, y, ±z)``. A real segment moves smoothly, so its sign can change only
where it passes near the image plane (``|z|`` small). The programme here therefore works on
*runs*: stretches of frames where the segment is clearly out of the plane (``|z| >= tau``,
sign constant), separated by *events* (near-plane stretches) where it either crosses
(sign changes) or touches and turns back (sign kept).

Why not a per-frame dynamic programme on accelerations: near the plane the depth from one
frame is dominated by noise (``d|z|/dl'`` is infinite at ``|z| = 0``), and a three-frame
second difference cannot tell a crossing from a bounce under 1 px of noise. An event is
judged instead on ``n_context`` frames either side, where the depth is well measured: a
quadratic in time is fitted to the signed ``|z|`` under both hypotheses, and each
hypothesis costs its residual over the noise variance. A crossing is a line through zero, a
genuine touch a parabola, a false hypothesis a V or a step that a quadratic cannot follow.

The choice of run signs per segment is then an exact chain programme (2 states per run).
Per segment it is blind to a global reflection, which is decided by, in order: ``hint``
(``[[hints]]`` fix the sign of the run holding the hinted frame), ``joint_limit`` (hinges,
perpendiculars, parallels and distances in ``[[limits]]``: all global flips of the limited
segments are tried (up to ``EXHAUSTIVE_MAX`` free ones; greedy flips beyond), then a few
sweeps of the chain programme with the limits' costs as unary terms, so a limit can also
overturn a weak event; reported ``perpendicular_limit`` where no hinge but a perpendicular
would be broken by flipping the segment, ``parallel_limit`` where a parallel and neither of
those, ``distance_limit`` where only a distance), or ``unresolved`` (a convention: the most
tilted frame keeps the child farther away).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..model import Skeleton
from ..skeleton import descendants
from .event_splines import event_costs, hinted_splines
from .init import TAU_MIN
from .limits import (
    DEFAULT_WEIGHT,
    Hinge,
    Limit,
    Parallel,
    Perpendicular,
    involved_segments,
    limit_cost,
)

MIN_RUN = 3
FLIP_COST = 3.0  # prior cost of a sign change, in the events' χ² units
BIG = 1e12  # cost of a run sign a hint forbids
EXHAUSTIVE_MAX = 12  # free limited segments up to which all global flips are tried
# the limits decide a segment's side (or a block's) only where the other side costs them at
# least this much more, at the default weight of 10 (their cost's units: a limit's weight
# times its squared violation, summed over frames; scaled with the limits' median weight).
# Measured: a leg mirrored as a block seen side-on 0.001-0.02, a whole body with nearly
# straight knees and elbows (a tester's arm circles) below 0.01; the walk at 60 deg's lower
# back, which its perpendicular does decide (wrong in 105 of 130 tilted frames without it),
# between 0.1 and 0.3
LIMIT_MARGIN = 0.1
# an event whose better hypothesis costs more than this per frame is solved again with its
# acceleration prior widened by that misfit (see all_runs)
REFIT_MISFIT = 2.0
EMPTY_TAU = 0.05  # the band of a segment that never leaves the floor's
# a near-plane stretch may hold a brief visit to the plane's far side (two crossings, the
# sign kept): a third hypothesis where a second dip of |z| at most EXCURSION_DEPTH of the
# band stands apart from the deepest by a hump of at least EXCURSION_HUMP. (0.5 missed the
# second dip of a pendulum filmed at 15 fps, 0.08 against a band of 0.15: sampled half a
# frame off its crossing and smoothed, a dip stays shallow; 125 -> 8.7 mm noise-free, and
# bench/windows.py's 30 rows the same to the digit.)
EXCURSION_DEPTH = 0.6
EXCURSION_HUMP = 0.02


@dataclass
class Runs:
    """One segment's runs: ``owner`` (F,) run index of every frame; ``events`` (R-1, 2)
    cost of (keep, flip) between run r and r+1; ``spans`` (R, 2) first/last index."""

    owner: np.ndarray
    events: np.ndarray
    spans: np.ndarray
    side: np.ndarray  # (F, 2) sign of a near-plane frame relative to the run before it
    in_band: np.ndarray  # (F,) event index of a near-plane frame, -1 in a run
    windows: list = field(default_factory=list)  # per event (frame indices, split)
    acc_var: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per event, its prior
    norm: np.ndarray = field(default_factory=lambda: np.ones(0))  # per event, cost divisor
    raw: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (E, 2) costs as solved
    data: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (E,) the data's margin
    # events holding a hinted frame (see :func:`hinted_events`): event -> (2, 2) extra cost
    # of (left run's state, hypothesis), and (2, 2, F) frame sides relative to the left run
    hinted: dict = field(default_factory=dict)

    def transition(self, r: int) -> np.ndarray:
        """(2, 2) cost of going from run ``r``'s state (0: +1, 1: -1) to run ``r+1``'s."""
        keep, flip = self.events[r]
        trans = np.array([[keep, flip], [flip, keep]])
        if r in self.hinted:
            extra = self.hinted[r][0]  # (state of run r, hypothesis)
            trans = trans + np.array([[extra[0, 0], extra[0, 1]], [extra[1, 1], extra[1, 0]]])
        return trans

    def frame_signs(self, g: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """(F,) sign of every frame given the run signs ``g`` (R,); with ``rows`` (n,) frame
        indices, of those frames only (n,)."""
        rows = np.arange(self.owner.size) if rows is None else np.asarray(rows, dtype=int)
        out = g[self.owner[rows]].astype(float)
        e = self.in_band[rows]
        band = e >= 0
        if band.any():
            left = g[e[band]]
            hyp = (g[e[band] + 1] != left).astype(int)
            out[band] = left * self.side[rows[band], hyp]
        for r, (_, side) in self.hinted.items():
            at = np.flatnonzero(e == r)
            state, hyp = int(g[r] < 0), int(g[r + 1] != g[r])
            out[at] = g[r] * side[state, hyp, rows[at]]
        return out.astype(int)


@dataclass
class Branches:
    """``signs`` (F, K) int ±1 (+1: child nearer the camera); ``decided_by`` (K,) str;
    ``runs``: per segment, ``(first_index, last_index, sign, by, evidence)`` with
    ``evidence`` the cost margin of the event that starts the run; ``cost`` for reports;
    ``passings``: per segment, every plane passing judged, ``(first index after it, crossed,
    margin, indices of its near-plane frames, the data's margin)``, a kept sign's too."""

    signs: np.ndarray
    decided_by: list[str]
    runs: list[list[tuple[int, int, int, str, float]]]
    cost: dict = field(default_factory=dict)
    passings: list[list[tuple[int, bool, float, np.ndarray, float]]] = field(default_factory=list)


def find_runs(
    mag: np.ndarray,
    t: np.ndarray,
    tau: float,
    cos_obs: np.ndarray,
    w: np.ndarray,
    n_context: int,
    flip_cost: float = FLIP_COST,
) -> Runs:
    """Runs and events of one segment from its depth magnitude ``mag`` (F,) (``|z|`` of the
    unit direction, 0..1, smoothed), frame numbers ``t`` (F,), the plane band ``tau``, the
    observed cosines ``cos_obs`` (F,) (in-plane length over true length, unsmoothed) and their
    weights ``w`` (F,) (1 / variance, 0 where unobserved); see :func:`event_costs`.

    The acceleration prior of the events is measured on the segment itself: the robust RMS
    second difference of ``mag`` at a lag of ``ACC_LAG`` frames (which divides the noise's
    share by ACC_LAG²) where the frames are out of the band (there ``|z''| = |mag''|``),
    floored at 1e-3 per frame².
    """
    return all_runs(mag[:, None], t, np.array([tau]), cos_obs[:, None], w[:, None],
                    n_context, flip_cost)[0]  # fmt: skip


def all_runs(
    mag: np.ndarray,
    t: np.ndarray,
    tau: np.ndarray,
    cos_obs: np.ndarray,
    w: np.ndarray,
    n_context: int,
    flip_cost: float = FLIP_COST,
) -> list[Runs]:
    """:func:`find_runs` for every segment, columns of ``mag``, ``cos_obs``, ``w`` (F, K)
    with ``tau`` (K,); the events of all segments are judged in one batch (one call per
    segment cost more in numpy's per-call overhead than in arithmetic on 100 frames)."""
    F = mag.shape[0]
    plans = [
        _plan_runs(mag[:, k], t, float(tau[k]), n_context, w[:, k] > 0) for k in range(mag.shape[1])
    ]
    for k, plan in enumerate(plans):
        # a segment that never leaves the band's floor (at little noise) has no run at all,
        # so one sign for the whole sequence: given runs under a lower band, its passings
        # are judged like any other
        if plan["empty"] and tau[k] <= TAU_MIN + 1e-12 and EMPTY_TAU:
            plans[k] = _plan_runs(mag[:, k], t, EMPTY_TAU, n_context, w[:, k] > 0)
    # each segment's windows index its own column: shift them into one flat frame axis
    flat = [(idx + F * k, split) for k, plan in enumerate(plans) for idx, split in plan["windows"]]
    away = [x for plan in plans for x in plan["excursions"]]
    acc_var = np.array([plan["acc_var"] for plan in plans for _ in plan["windows"]])
    data = (np.tile(t, mag.shape[1]), cos_obs.T.ravel(), w.T.ravel(), mag.T.ravel())
    events, zs, fits = event_costs(*data, flat, acc_var, excursions=away)
    # The prior comes from the segment's median acceleration, too stiff for a passing faster
    # than the segment moves elsewhere (a shank's swing): neither spline can follow the turn,
    # and the straighter "touch" won. Where the better one misfits, both are solved again with
    # the prior widened by that misfit (bench/windows.py's means with frame-0 hints
    # 44.0 -> 41.2 mm orthographic, 67.6 -> 65.9 pinhole; the synthetic scenes of
    # tests/scenes.py, whose motion is smooth, barely misfit and did not move. Thresholds
    # 1.0 / 1.5 / 3.0: 42.2 / 39.7 / 41.7 and 64.8 / 65.0 / 66.9 mm, but 1.0 and 1.5 made
    # synthetic body17 at 2 px worse, 93.9 -> 98.1 mm.)
    if events.size and REFIT_MISFIT:
        n = np.array([idx.size for idx, _ in flat], dtype=float)
        misfit = events.min(axis=1) / n
        again = np.flatnonzero(misfit > REFIT_MISFIT)
        if again.size:
            acc_var[again] *= misfit[again]
            ev2, zs2, fit2 = event_costs(*data, [flat[e] for e in again], acc_var[again],
                                         excursions=[away[e] for e in again])  # fmt: skip
            events[again] = ev2
            fits[again] = fit2
            zs[again, :, : zs2.shape[2]] = zs2
            zs[again, :, zs2.shape[2] :] = 0.0
    out, at = [], 0
    for plan in plans:
        n = len(plan["windows"])
        runs = _finish_runs(
            plan, events[at : at + n], zs[at : at + n], F, flip_cost, fits[at : at + n]
        )
        runs.acc_var = acc_var[at : at + n]
        out.append(runs)
        at += n
    return out


def _plan_runs(mag: np.ndarray, t: np.ndarray, tau: float, n_context: int, seen) -> dict:
    """One segment's runs, and the windows of its events (before their costs); ``seen`` (F,)
    bool: the segment's two markers observed."""
    F = mag.size
    # an unobserved frame is no evidence of being off the plane: its |z| comes from filled-in
    # positions (a chord across a gap is shorter than the arc, so a crossing inside a gap
    # looked like a segment far out of the plane and was never judged: the arm's upper arm
    # mirrored for the rest of the sequence). Such frames join the near-plane stretches.
    far = (mag >= tau) & seen
    # a stretch out of the band shorter than MIN_RUN frames is noise, not a run
    edges = np.flatnonzero(np.diff(np.concatenate([[0], far.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if b - a < MIN_RUN:
            far[a:b] = False
    idx = np.flatnonzero(far)
    if idx.size == 0:
        return {"windows": [], "excursions": [], "acc_var": 0.0, "empty": True}
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    # a sequence that starts (ends) near the plane may cross it there: an empty run before
    # (after) lets the event decide, so a hint in that stretch holds its own side
    if starts[0] > 0:
        starts, ends = np.concatenate([[0], starts]), np.concatenate([[-1], ends])
    if ends[-1] < F - 1:
        starts, ends = np.concatenate([starts, [F]]), np.concatenate([ends, [F - 1]])
    R = starts.size
    owner = np.zeros(F, dtype=int)
    spans = np.stack([starts, ends], axis=1)
    spans[0, 0], spans[-1, 1] = 0, F - 1
    for r in range(R):
        owner[starts[r] : ends[r] + 1] = r
    owner[: starts[0]] = 0
    owner[ends[-1] + 1 :] = R - 1
    windows, excursions = [], []
    for r in range(R - 1):
        i0, i1 = ends[r] + 1, starts[r + 1] - 1  # the near-plane stretch
        split = i0 + int(np.argmin(mag[i0 : i1 + 1])) if i1 >= i0 else ends[r]
        owner[ends[r] + 1 : split + 1] = r
        owner[split + 1 : starts[r + 1]] = r + 1
        spans[r, 1], spans[r + 1, 0] = split, split + 1
        a = max(starts[r], ends[r] - n_context + 1)
        b = min(ends[r + 1], starts[r + 1] + n_context - 1)
        windows.append((np.arange(a, b + 1), split + 1 - a))
        visit = _excursion(mag, i0, i1, split, tau) if i1 >= i0 else None
        excursions.append(None if visit is None else (visit[0] - a, visit[1] - a))
    return {
        "windows": windows,
        "excursions": excursions,
        "acc_var": _acc_scale(mag, t, far) ** 2,
        "empty": False,
        "owner": owner,
        "spans": spans,
        "starts": starts,
        "ends": ends,
    }


def _excursion(mag: np.ndarray, i0: int, i1: int, split: int, tau: float):
    """Frames [first, end) of a brief visit to the plane's far side inside the near-plane
    stretch ``i0..i1`` whose deepest dip of ``mag`` is ``split``: from just after that dip to
    the other dip (at most ``EXCURSION_DEPTH`` of the band ``tau``, 2 frames or more away)
    with the highest hump between them, if that hump stands ``EXCURSION_HUMP`` above both
    dips; else None. A segment that skims the plane and goes back crosses it twice there,
    which neither one crossing nor none explains (an arm swinging side-on at 30 fps: its
    forearm mirrored for 70 frames, 130 mm off at the wrist)."""
    seg = mag[i0 : i1 + 1]
    d1 = split - i0
    best, at = EXCURSION_HUMP, None
    for j in range(seg.size):
        if abs(j - d1) < 2 or seg[j] > EXCURSION_DEPTH * tau:
            continue
        lo, hi = min(d1, j), max(d1, j)
        hump = float(seg[lo : hi + 1].max() - max(seg[d1], seg[j]))
        if hump > best:
            best, at = hump, (i0 + lo + 1, i0 + hi + 1)
    return at


def _finish_runs(
    plan: dict, events: np.ndarray, zs: np.ndarray, F: int, flip_cost: float, fits: np.ndarray
):
    if plan["empty"]:
        return Runs(
            np.zeros(F, dtype=int),
            np.zeros((0, 2)),
            np.array([[0, F - 1]]),
            np.ones((F, 2)),
            np.full(F, -1),
        )
    windows, starts, ends = plan["windows"], plan["starts"], plan["ends"]
    norm, raw = np.ones(len(windows)), events[:, :2]
    visit = np.zeros(len(windows), dtype=bool)
    if events.size:
        # the costs are χ²-like only if the noise and acceleration scales are right; where the
        # better hypothesis itself misfits (cost per frame > 1: a smooth real motion seen
        # without noise, the noise then estimated from the motion), the margin is worth less
        n = np.array([idx.size for idx, _ in windows], dtype=float)
        norm = np.maximum(1.0, events.min(axis=1) / n)
        events = events / norm[:, None]
        # a crossing must be shown, not just allowed: on the CMU walks (side views, arms
        # swinging near the plane) this took the median MPJPE with hints from 101 to 40 mm;
        # a visit to the far side is two
        events = events + np.array([0.0, flip_cost, 2 * flip_cost])
        visit = events[:, 2] < events[:, 0]
        # "keep" is the better of no crossing and the visit; its raw cost is what the
        # hinted events' extra costs are measured from
        raw = raw.copy()
        raw[visit, 0] = events[visit, 2] * norm[visit]
        events = np.stack([np.minimum(events[:, 0], events[:, 2]), events[:, 1]], axis=1)
    # the data's own say: the cosines' misfit of the kept (or visiting) spline against the
    # crossing one's, without the prior or flip_cost
    data = np.abs(np.where(visit, fits[:, 2], fits[:, 0]) - fits[:, 1]) / norm
    # inside a near-plane stretch, which side each frame is on, per hypothesis, relative to
    # the run before: from the event's spline (the split rule where it says exactly 0)
    side = np.ones((F, 2))
    for r, (idx, split) in enumerate(windows):
        i0, i1 = ends[r] + 1, starts[r + 1] - 1
        band = (idx >= i0) & (idx <= i1)
        away = plan["excursions"][r] if visit[r] else None
        for col in (0, 1):
            z = zs[r, 2 if col == 0 and visit[r] else col, : idx.size]
            side[idx[band], col] = _spline_sides(z, split, col, away)[band]
    in_band = np.zeros(F, dtype=int) - 1  # event index of a near-plane frame, else -1
    for r in range(starts.size - 1):
        in_band[ends[r] + 1 : starts[r + 1]] = r
    return Runs(
        plan["owner"], events, plan["spans"], side, in_band, windows, norm=norm, raw=raw, data=data
    )


def _spline_sides(z: np.ndarray, split: int, hyp: int, away=None) -> np.ndarray:
    """Which side of the plane each frame of an event's spline ``z`` (n,) is on, relative to
    the run before it; where the spline says exactly 0, the hypothesis ``hyp`` (0 keep,
    1 flip) decides, the sign changing at ``split`` (or, for a keep with a visit to the far
    side ``away`` = (first, end), there)."""
    rule = np.where((np.arange(z.size) < split) | (hyp == 0), 1.0, -1.0)
    if away is not None:
        rule[away[0] : away[1]] = -1.0
    return np.where(np.abs(z) > 1e-9, np.sign(z), rule)


def hinted_events(
    runs: Runs,
    hints: list[tuple[int, int]],
    t: np.ndarray,
    cos_obs: np.ndarray,
    w: np.ndarray,
    mag: np.ndarray,
    flip_cost: float = FLIP_COST,
) -> dict:
    """:attr:`Runs.hinted` for one segment's hints ``(frame index, sign)`` that fall inside
    near-plane stretches; ``t``, ``cos_obs``, ``w``, ``mag`` (F,) as for :func:`find_runs`.
    See :func:`all_hinted_events`."""
    data = (cos_obs[:, None], w[:, None], mag[:, None])
    return all_hinted_events([runs], [hints], t, *data, flip_cost)[0]


def all_hinted_events(
    runs: list[Runs],
    hints: list[list[tuple[int, int]]],
    t: np.ndarray,
    cos_obs: np.ndarray,
    w: np.ndarray,
    mag: np.ndarray,
    flip_cost: float = FLIP_COST,
) -> list[dict]:
    """:attr:`Runs.hinted` of every segment, from its hints ``(frame index, sign)`` that fall
    inside near-plane stretches (``hints[k]`` for ``runs[k]``); ``cos_obs``, ``w``, ``mag``
    (F, K) as for :func:`all_runs`. The splines of all segments' hinted events are solved in
    one batch.

    A hint there states the sign of one frame of an event, which the event's two hypotheses
    alone do not: where a crossing lies inside its stretch is the spline's guess, and a hint
    read against that guess can mirror the segment for the rest of the sequence (131_01's
    right thigh crosses 4 frames after a frame-0 hint of -0.14 L; read on the spline's side
    of frame 0 it came out mirrored over 110 frames). So each hypothesis is solved twice, with
    the run before the event on either side, its spline held to the hinted side at the
    hinted frames; the costs join the chain programme's transitions. A combination that needs
    more sign changes than its hypothesis (a keep with a hinted frame on the far side: a brief
    visit across) pays ``flip_cost`` for each, unless the event runs into the sequence's
    start or end."""
    F = t.size
    jobs, where = [], []
    for k, (r, hs) in enumerate(zip(runs, hints, strict=True)):
        by_event: dict[int, list[tuple[int, int]]] = {}
        for i, sign in hs:
            e = int(r.in_band[i])
            if e >= 0:
                by_event.setdefault(e, []).append((i, sign))
        for e, he in by_event.items():
            idx, split = r.windows[e]
            cons = [(int(np.searchsorted(idx, i)), sign) for i, sign in he]
            # each segment's frames index its own column: shift them into one flat axis
            jobs.append((idx + F * k, split, float(r.acc_var[e]), cons))
            where.append((k, e))
    K = len(runs)
    data = (np.tile(t, K), cos_obs.T.ravel(), w.T.ravel(), mag.T.ravel())
    out: list[dict] = [{} for _ in runs]
    for (k, e), (cost, z, changes) in zip(where, hinted_splines(*data, jobs), strict=True):
        r = runs[k]
        idx, split = r.windows[e]
        extra = (cost - r.raw[e][None, :]) / r.norm[e]
        # an event running into the sequence's start or end has an empty run on that side,
        # whose sign is bookkeeping: its spline may cross there unpaid, as unhinted ones do
        if r.in_band[0] != e and r.in_band[-1] != e:
            extra = extra + flip_cost * np.maximum(changes - np.array([0, 1]), 0)
        side = np.ones((2, 2, F))
        for state in (0, 1):
            for hyp in (0, 1):
                side[state, hyp, idx] = _spline_sides(z[state, hyp], split, hyp)
        out[k][e] = (extra, side)
    return out


ACC_LAG = 4


def _acc_scale(mag: np.ndarray, t: np.ndarray, far: np.ndarray) -> float:
    h = ACC_LAG
    if mag.size < 2 * h + 1:
        return 1e-2
    t = t.astype(float)
    h1 = t[h:-h] - t[: -2 * h]
    h2 = t[2 * h :] - t[h:-h]
    acc = 2 / (h1 + h2) * ((mag[2 * h :] - mag[h:-h]) / h2 - (mag[h:-h] - mag[: -2 * h]) / h1)
    ok = far[: -2 * h] & far[h:-h] & far[2 * h :]
    if ok.sum() < 5:
        return 1e-2
    return max(1.4826 * float(np.median(np.abs(acc[ok]))), 1e-3)


def chain(runs: Runs, unary: np.ndarray) -> np.ndarray:
    """Best run signs (R,) in {+1, -1} by the exact chain programme; ``unary`` (R, 2) cost
    of sign +1 / -1 per run."""
    R = unary.shape[0]
    V = unary[0].copy()
    back = np.zeros((R, 2), dtype=int)
    for r in range(1, R):
        tot = V[:, None] + runs.transition(r - 1)
        back[r] = tot.argmin(axis=0)
        V = tot.min(axis=0) + unary[r]
    out = np.empty(R, dtype=int)
    out[-1] = int(V.argmin())
    for r in range(R - 1, 0, -1):
        out[r - 1] = back[r, out[r]]
    return np.where(out == 0, 1, -1)


def _chain_cost(runs: Runs, g: np.ndarray) -> float:
    """The chain programme's cost of the run signs ``g`` (R,): :meth:`Runs.transition`'s
    entries summed, without building them (the limits' sweeps call this often)."""
    if g.size < 2:
        return 0.0
    same = g[1:] == g[:-1]
    cost = float(np.where(same, runs.events[:, 0], runs.events[:, 1]).sum())
    for r, (extra, _) in runs.hinted.items():
        cost += float(extra[int(g[r] < 0), int(not same[r])])
    return cost


def cached_runs(
    mag: np.ndarray,
    t: np.ndarray,
    tau: np.ndarray,
    cos_obs: np.ndarray,
    w: np.ndarray,
    n_context: int,
    flip_cost: float,
    cache: dict | None,
) -> list[Runs]:
    """:func:`all_runs`, solving only the segments whose columns differ from those ``cache``
    (segment -> (its columns, its runs), updated in place) last saw; None: all of them. The
    pinhole fit's passes read each segment at its parent's depth from the signs of the pass
    before, so a segment all of whose ancestors kept their signs has the same evidence."""
    if cache is None:
        return all_runs(mag, t, tau, cos_obs, w, n_context, flip_cost)
    K = mag.shape[1]

    def columns(k: int) -> tuple:
        return mag[:, k], tau[k : k + 1], cos_obs[:, k], w[:, k]

    def same(k: int) -> bool:
        return k in cache and all(
            np.array_equal(a, b) for a, b in zip(cache[k][0], columns(k), strict=True)
        )

    todo = [k for k in range(K) if not same(k)]
    if todo:
        fresh = all_runs(mag[:, todo], t, tau[todo], cos_obs[:, todo], w[:, todo], n_context,
                         flip_cost)  # fmt: skip
        for k, runs in zip(todo, fresh, strict=True):
            cache[k] = (tuple(np.array(c, copy=True) for c in columns(k)), runs)
    # a copy each: the caller sets each one's ``hinted``
    return [replace(cache[k][1]) for k in range(K)]


def choose_branches(
    D: np.ndarray,
    mag: np.ndarray,
    frames: np.ndarray,
    skeleton: Skeleton,
    hints: list[tuple[int, int, int]],
    limits: list[Limit],
    tau: np.ndarray,
    cos_obs: np.ndarray,
    cos_w: np.ndarray,
    n_context: int = 15,
    flip_cost: float = FLIP_COST,
    cache: dict | None = None,
) -> Branches:
    """Pick every segment's sign in every frame.

    ``D``: (F, K, 2, 3) candidate unit directions, branch 0 = sign +1; ``mag``: (F, K)
    smoothed depth magnitude of the unit directions; ``frames``: (F,); ``hints``: (frame
    index, segment, sign ±1); ``limits``: parsed ``[[limits]]`` (hinges, distances);
    ``tau``: (K,) plane band; ``cos_obs``, ``cos_w``: (F, K) observed cosines and their
    weights (:func:`find_runs`); ``cache``: see :func:`cached_runs`.
    """
    F, K = D.shape[:2]
    runs = cached_runs(mag, frames, tau, cos_obs, cos_w, n_context, flip_cost, cache)
    base_unary = []
    mine = [[(i, sign) for i, kk, sign in hints if kk == k] for k in range(K)]
    hinted = np.array([bool(m) for m in mine])
    for k in range(K):
        u = np.zeros((runs[k].spans.shape[0], 2))
        for i, sign in mine[k]:
            if runs[k].in_band[i] < 0:  # in a run: that run's sign
                u[runs[k].owner[i], 1 if sign > 0 else 0] += BIG
        base_unary.append(u)
    for k, h in enumerate(all_hinted_events(runs, mine, frames, cos_obs, cos_w, mag, flip_cost)):
        runs[k].hinted = h
    g = [chain(runs[k], base_unary[k]) for k in range(K)]
    for k in np.flatnonzero(~hinted):  # the convention for a free reflection
        i = int(np.argmax(mag[:, k]))
        if g[k][runs[k].owner[i]] > 0:
            g[k] = -g[k]

    def signs_of(gs) -> np.ndarray:
        return np.stack([runs[k].frame_signs(gs[k]) for k in range(K)], axis=1)

    def directions(s: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """(n, K, 3) the candidate directions signs ``s`` (n, K) choose, in all frames or
        in ``rows`` (n,)."""
        at = D if rows is None else D[rows]
        return np.where((s > 0)[:, :, None], at[:, :, 0], at[:, :, 1])

    def limits_cost(
        s: np.ndarray, per_frame: bool = False, kind: type | None = None, of: int | None = None
    ):
        """The limits' cost at signs ``s`` (n, K): summed, or per frame; only those of
        ``kind``, or only those whose cost segment ``of`` changes (the others add the same
        to either of its signs)."""
        d = directions(s)
        chosen = [
            h
            for h, segs in zip(limits, involved, strict=True)
            if (kind is None or isinstance(h, kind)) and (of is None or of in segs)
        ]
        c = sum((limit_cost(h, skeleton, d) for h in chosen), np.zeros(F))
        return c if per_frame else float(c.sum())

    def rows_cost(s: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(n,) the limits' cost in frames ``rows`` (n,) at their signs ``s`` (n, K)."""
        d = directions(s, rows)
        return sum((limit_cost(h, skeleton, d) for h in limits), np.zeros(rows.size))

    involved = [set(involved_segments(h, skeleton)) for h in limits]

    decided = ["hint" if hinted[k] else "unresolved" for k in range(K)]
    swept: list[dict[int, str]] = [{} for _ in range(K)]  # run -> the limit that set it
    cost: dict = {}
    if limits:
        touched = sorted({k for h in limits for k in involved_segments(h, skeleton)})
        free = [k for k in touched if not hinted[k]]
        if len(free) <= EXHAUSTIVE_MAX:
            g = _all_global_flips(g, free, runs, limits, skeleton, D)
        else:
            g = _greedy_flips(g, free, lambda gs: limits_cost(signs_of(gs)))
        before_sweeps = list(g)
        g = _sweeps(g, runs, base_unary, touched, signs_of, limits_cost)
        # A walker's turn seen side-on can leave the body mirrored from there on: each
        # segment's own chain and sweep holds its side because flipping it alone breaks the
        # hinges it shares with the others. Mirroring all of them from one time on, each at
        # its own next plane passing, is the move that undoes it (the whole 131_01 clip
        # side-on, orthographic, σ 1 px, frame-0 hints: the chain and sweeps stopped at a
        # cost of 6,977 where the truth's signs cost 3,645; 126.7 -> 48.2 mm).
        for _ in range(MIRROR_ROUNDS):
            mirrored = _tail_mirrors(g, runs, base_unary, signs_of, rows_cost)
            if mirrored is None:
                break
            g = _sweeps(mirrored[0], runs, base_unary, touched, signs_of, limits_cost)
        named = ((Parallel, "parallel_limit"), (Perpendicular, "perpendicular_limit"),
                 (Hinge, "joint_limit"))  # fmt: skip

        def by_kind(s: np.ndarray, rows: np.ndarray | None = None) -> dict[type, float]:
            # each limit evaluated once per pose (in frames ``rows`` only, if given: the
            # costs are per frame); its cost filed under its kind
            d = directions(s) if rows is None else directions(s[rows], rows)
            out: dict[type, float] = {}
            for h in limits:
                out[type(h)] = out.get(type(h), 0.0) + float(limit_cost(h, skeleton, d).sum())
            return out

        now = by_kind(signs_of(g))
        base = sum(now.values())
        # in the limits' own weights: a user's weight of 1 (or 1,000) scales their costs
        margin = LIMIT_MARGIN * float(np.median([h.weight for h in limits])) / DEFAULT_WEIGHT
        for k in free:
            trial = list(g)
            trial[k] = -trial[k]
            flipped = by_kind(signs_of(trial))
            if sum(flipped.values()) > base + margin:
                # where several hold a segment, the hinge is named first: it alone says
                # which way; then a perpendicular, a parallel, a distance
                decided[k] = "distance_limit"
                for kind, label in named:
                    if flipped.get(kind, 0.0) > now.get(kind, 0.0) + 1e-9:
                        decided[k] = label
        # A segment a hinge ties to its neighbour can still be mirrored with them: a leg
        # seen side-on, whose hinge axis (the hips' line) runs along the line of sight,
        # keeps its knee's hinge whichever side thigh and shank are on together (a tester's
        # lunge through a pinhole: each leg "joint_limit", 0.001-0.02 between its sides, and
        # 87 mm once correct hints elsewhere moved the convention). So each free subtree,
        # and all free segments together, are mirrored as a block: where that costs the
        # limits less than LIMIT_MARGIN, the block's side is reported unresolved.
        par = np.asarray(skeleton.parents)
        below = {k: descendants(par, k + 1) for k in free}  # markers; segment j's is j + 1
        blocks = [[j for j in free if j == k or below[k][j + 1]] for k in free]
        for block in [*blocks, list(free)]:
            if all(decided[j] == "unresolved" for j in block):
                continue
            trial = list(g)
            for j in block:
                trial[j] = -trial[j]
            if sum(by_kind(signs_of(trial)).values()) <= base + margin:
                for j in block:
                    decided[j] = "unresolved"
        # a run the sweeps (or a whole-body mirror) turned against the chain's own choice was
        # decided by the limits, not carried by continuity from the run before: named, as
        # above, by the kinds whose cost turning it back would raise (compared over the
        # frames turning it back changes: a run's, not the sequence's); not on a segment
        # whose side the limits leave unresolved
        signs_now = signs_of(g)
        for k in touched:
            if decided[k] == "unresolved":
                continue
            for r in np.flatnonzero(g[k] != before_sweeps[k]):
                trial = list(g)
                trial[k] = g[k].copy()
                trial[k][r] = -trial[k][r]
                s_back = signs_of(trial)
                rows = np.flatnonzero((s_back != signs_now).any(axis=1))
                here, back = by_kind(signs_now, rows), by_kind(s_back, rows)
                if sum(back.values()) <= sum(here.values()) + 1e-9:
                    continue  # no limit holds it alone: the events did, with the others'
                swept[k][int(r)] = "distance_limit"
                for kind, label in named:
                    if back.get(kind, 0.0) > here.get(kind, 0.0) + 1e-9:
                        swept[k][int(r)] = label
        cost["limits"] = base
    cost["events"] = float(sum(_chain_cost(runs[k], g[k]) for k in range(K)))
    signs = signs_of(g)
    out_runs = []
    for k in range(K):
        hinted_at = np.zeros(F + 1, dtype=int)  # hinted frames before each frame index
        hinted_at[1:] = np.cumsum(np.isin(np.arange(F), [i for i, kk, _ in hints if kk == k]))
        items = []
        for a, b in sign_stretches(signs[:, k]):
            by = decided[k]
            if by == "hint":
                by = "hint" if hinted_at[b + 1] > hinted_at[a] else "continuity"
            set_by = [swept[k][r] for r in np.unique(runs[k].owner[a : b + 1]) if r in swept[k]]
            if set_by and by != "hint":
                by = set_by[0]
            e = runs[k].in_band[a] if a > 0 else -1
            if e < 0 and a > 0:
                e = runs[k].owner[a] - 1
            margin = float(abs(np.diff(runs[k].events[e])[0])) if e >= 0 else 0.0
            items.append((int(a), int(b), int(signs[a, k]), by, margin))
        out_runs.append(items)
    passings = [
        [_passing(rk, r, signs[:, k]) for r in range(len(rk.events))] for k, rk in enumerate(runs)
    ]
    return Branches(signs, decided, out_runs, cost, passings)


def _passing(runs: Runs, r: int, signs: np.ndarray) -> tuple[int, bool, float, np.ndarray, float]:
    """(frame, crossed, margin, near-plane frames, the data's margin) of plane passing ``r``
    (:attr:`Runs.data`: the margin without the prior), ``crossed`` and ``frame`` from the frame
    signs ``signs`` (F,) either side of its near-plane stretch: where the stretch opens or
    ends the sequence, its run there is bookkeeping, and a hinted frame inside it may hold
    the other side (a hint at frame 0 where the segment lies in the plane, the next run on
    the other side: reported "not crossed" from the runs' signs while the frames' changed);
    the frame is the first sign change inside, if any, else the start of the next run."""
    near = np.flatnonzero(runs.in_band == r)
    F = signs.size
    lo = max(int(near[0]) - 1, 0) if near.size else int(runs.spans[r, 1])
    hi = min(int(near[-1]) + 1, F - 1) if near.size else int(runs.spans[r + 1, 0])
    crossed = bool(signs[lo] != signs[hi])
    frame = int(runs.spans[r + 1, 0])
    change = np.flatnonzero(np.diff(signs[lo : hi + 1]))
    if crossed and change.size and (frame <= 0 or frame >= F or signs[frame - 1] == signs[frame]):
        frame = lo + int(change[0]) + 1
    data = float(runs.data[r]) if runs.data.size else float("nan")
    return frame, crossed, float(abs(np.diff(runs.events[r])[0])), near, data


def sign_stretches(signs: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of each stretch of one sign in ``signs`` (F,), in order."""
    change = np.flatnonzero(np.diff(signs) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change - 1, [len(signs) - 1]])
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def _all_global_flips(
    g: list[np.ndarray],
    free: list[int],
    runs: list[Runs],
    limits: list[Limit],
    skeleton: Skeleton,
    D: np.ndarray,
) -> list[np.ndarray]:
    """The best of all global flips of the ``free`` segments' run signs ``g`` for the limits'
    cost: the first of the cheapest in the order of ``itertools.product`` over the segments'
    flipped-or-not, the unflipped kept unless beaten by more than 1e-12.

    Each limit's cost depends on the flips of its own few segments only, so it is computed
    once for each combination of those (at most 2^4 per limit) and the 2^n totals are sums
    of table entries: body17 without hints went from 4,096 evaluations of every limit on
    every frame per sign pass (11 s for 150 frames) to a few dozen."""
    if not free:
        return g
    K = D.shape[1]
    n = len(free)
    base = np.stack([runs[k].frame_signs(g[k]) for k in range(K)], axis=1)  # (F, K)
    flipped = {k: runs[k].frame_signs(-g[k]) for k in free}
    codes = np.arange(2**n)
    bits = (codes[:, None] >> (n - 1 - np.arange(n))[None, :]) & 1  # (2^n, n), product order
    totals = np.zeros(2**n)
    for limit in limits:
        mine = [j for j, k in enumerate(free) if k in involved_segments(limit, skeleton)]
        table = np.zeros(2 ** len(mine))
        for c in range(table.size):
            signs = base.copy()
            for i, j in enumerate(mine):
                if (c >> (len(mine) - 1 - i)) & 1:
                    signs[:, free[j]] = flipped[free[j]]
            d = np.where((signs > 0)[..., None], D[:, :, 0], D[:, :, 1])
            table[c] = float(limit_cost(limit, skeleton, d).sum())
        index = (bits[:, mine] << (len(mine) - 1 - np.arange(len(mine)))[None, :]).sum(axis=1)
        totals += table[index]
    best = 0
    for c in range(1, 2**n):
        if totals[c] < totals[best] - 1e-12:
            best = c
    return [-g[k] if k in free and bits[best, free.index(k)] else g[k] for k in range(K)]


def _greedy_flips(g: list[np.ndarray], free: list[int], total) -> list[np.ndarray]:
    """Flip whole sign sequences of ``free`` segments, one at a time while the limits' cost
    ``total`` goes down: for more than ``EXHAUSTIVE_MAX`` of them, where trying all is too
    many."""
    if not free:
        return g
    best, best_cost = g, total(g)
    improved = True
    while improved:
        improved = False
        for k in free:
            trial = list(best)
            trial[k] = -trial[k]
            c = total(trial)
            if c < best_cost - 1e-12:
                best, best_cost, improved = trial, c, True
    return best


MIRROR_ROUNDS = 4  # whole-body mirrors tried in turn, each followed by the sweeps


def _tail_mirrors(
    g, runs, base_unary, signs_of, rows_cost
) -> tuple[list[np.ndarray], float] | None:
    """The run signs ``g`` with every segment mirrored from one frame on (each from its first
    plane passing at or after that frame; at least two segments) where that lowers events +
    hints + limits the most, and by how much; None if no such mirror lowers them.

    One candidate per plane passing. A mirror changes the limits' cost from its first
    changed frame on, but past the last segment's passing every flipped column is simply
    negated: that tail's cost is a prefix sum, cached per set of flipped segments, and only
    the frames between are evaluated (a whole 10,000-frame clip must not cost each candidate
    a pass over every frame)."""
    K = len(g)
    F = runs[0].owner.size
    cur = signs_of(g)
    every = np.arange(F)
    c0 = np.concatenate([[0.0], np.cumsum(rows_cost(cur, every))])
    tails: dict[tuple[int, ...], np.ndarray] = {}

    def tail_sums(flip: tuple[int, ...]) -> np.ndarray:
        if flip not in tails:
            s = cur.copy()
            s[:, list(flip)] *= -1
            tails[flip] = np.concatenate([[0.0], np.cumsum(rows_cost(s, every))])
        return tails[flip]

    def own(k: int, gk: np.ndarray) -> float:
        unary = base_unary[k][np.arange(gk.size), (gk < 0).astype(int)]
        return _chain_cost(runs[k], gk) + float(unary.sum())

    firsts = [runs[k].spans[1:, 0] for k in range(K)]  # each run's first frame after the 1st
    base_own = [own(k, g[k]) for k in range(K)]
    mirrors: dict[tuple[int, int], tuple] = {}

    def mirror(k: int, j: int) -> tuple:
        """Segment k mirrored from its passing j on: its run signs, the gain in its own
        costs, and its frame signs over [lo, hi), where they are neither the current ones
        (before lo) nor their negation (from hi on)."""
        if (k, j) not in mirrors:
            rk = runs[k]
            gk = g[k].copy()
            gk[j + 1 :] *= -1
            # before passing j's near-plane frames nothing changes, and past them every
            # frame is negated, but in a later hinted event's (its sides depend on the run
            # before it): only the frames between are read (not all F: 17 segments' passings
            # on 100,000 frames were a minute)
            first = int(rk.spans[j + 1, 0])
            band = np.flatnonzero(rk.in_band == j)
            lo = min(first, int(band[0])) if band.size else first
            later = [r for r in rk.hinted if r > j]
            tail = np.flatnonzero(np.isin(rk.in_band, later))
            hi = max(first, int(band[-1]) + 1 if band.size else first)
            hi = max(hi, int(tail[-1]) + 1) if tail.size else hi
            rows = np.arange(lo, hi)
            part = rk.frame_signs(gk, rows)
            mirrors[k, j] = (gk, base_own[k] - own(k, gk), lo, hi, part)
        return mirrors[k, j]

    best, best_gain = None, 1e-9
    starts = np.unique(np.concatenate([f for f in firsts if f.size] or [np.zeros(0, int)]))
    for a in starts:
        trial, flip, parts, gain = list(g), [], [], 0.0
        lo, hi = F, 0
        for k in range(K):
            j = int(np.searchsorted(firsts[k], a))
            if j < firsts[k].size:
                trial[k], own_gain, lo_k, hi_k, part = mirror(k, j)
                flip.append(k)
                parts.append((k, lo_k, hi_k, part))
                gain += own_gain
                lo, hi = min(lo, lo_k), max(hi, hi_k)
        if len(flip) < 2:
            continue
        hi = max(hi, lo)
        tail = tail_sums(tuple(flip))
        # the frames between cannot cost less than nothing: the gain bounded without them
        # spares most candidates their evaluation
        gain += (c0[F] - c0[lo]) - (tail[F] - tail[hi])
        if gain <= best_gain:
            continue
        rows = np.arange(lo, hi)
        s = cur[rows].copy()  # before each segment's lo_k: its current signs
        for k, lo_k, hi_k, part in parts:
            s[lo_k - lo : hi_k - lo, k] = part
            s[hi_k - lo :, k] = -cur[hi_k:hi, k]
        gain -= float(rows_cost(s, rows).sum())
        if gain > best_gain:
            best, best_gain = trial, gain
    return None if best is None else (best, best_gain)


def _sweeps(g, runs, base_unary, touched, signs_of, limits_cost, n_sweeps: int = 2):
    """Re-solve each limited segment's chain with the limits as unary terms (others held);
    keep a change only if events + limits go down."""

    def total(gs):
        ev = sum(_chain_cost(runs[k], gs[k]) for k in range(len(gs)))
        return ev + limits_cost(signs_of(gs))

    current = total(g)
    for _ in range(n_sweeps):
        changed = False
        for k in touched:
            R = runs[k].spans.shape[0]
            u = base_unary[k].copy()
            for col, sign in ((0, 1), (1, -1)):
                trial = list(g)
                trial[k] = np.full(R, sign)
                # only the limits k's sign changes: the others add the same to both columns
                per = limits_cost(signs_of(trial), per_frame=True, of=k)
                u[:, col] += np.bincount(runs[k].owner, weights=per, minlength=R)
            new = chain(runs[k], u)
            if np.array_equal(new, g[k]):
                continue
            trial = list(g)
            trial[k] = new
            c = total(trial)
            if c < current - 1e-12:
                g, current, changed = trial, c, True
        if not changed:
            break
    return g
