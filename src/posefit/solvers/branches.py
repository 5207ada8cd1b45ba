"""Depth-sign branches over time: a dynamic programme per segment, hints, joint limits.

Under orthography (and weak perspective) each segment's direction in a frame is one of two
mirror images, ``(x, y, ±z)``. A real segment moves smoothly, so its sign can change only
where it passes the image plane (z near 0): there the two branches meet and a change costs
nothing; elsewhere a change is a jump. A first-difference cost cannot tell a crossing
(z: +a, 0, -a) from a bounce (+a, 0, +a): both move as far. The acceleration can: a crossing
is straight, a bounce has a kink. So the state of the programme is the pair of signs of two
consecutive frames, and the transition cost is the squared second difference of the unit
direction (per frame², with unequal frame gaps handled by the three-point formula). The
optimum is exact (Viterbi over 4 states per segment) and costs O(F) per segment.

Per segment the programme is blind to a global reflection (all signs flipped cost the same),
so each segment's sign sequence is decided up to one global sign, which comes from:
``hint`` (a ``[[hints]]`` entry forces the state at a frame), ``joint_limit`` (hinges in
``[[limits]]``: the flips that violate them least, then a few sweeps of the programme with
the hinge costs as unary terms so a limit can also move a crossing), or ``unresolved`` (the
branch with the child farther from the camera in the frame where the segment is most tilted
is kept, and the report says so).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from ..model import Skeleton
from .limits import Hinge, hinge_cost, involved_segments

BIG = 1e12  # unary cost of a branch a hint forbids
EXHAUSTIVE_MAX = 12  # free segments up to which all global flips are tried


@dataclass
class Branches:
    """``signs`` (F, K) int ±1 (+1: child nearer the camera); ``decided_by`` (K,) str;
    ``runs``: per segment, the sign runs ``(first_index, last_index, sign, by)``;
    ``cost``: smoothness and limit costs for the report."""

    signs: np.ndarray
    decided_by: list[str]
    runs: list[list[tuple[int, int, int, str]]]
    cost: dict = field(default_factory=dict)


def accel_coefficients(frames: np.ndarray) -> np.ndarray:
    """(F-2, 3) weights (a, b, c) with x'' ≈ a x[i-1] + b x[i] + c x[i+1], per frame², for
    frame numbers ``frames`` (F,) with gaps (the three-point formula on an uneven grid)."""
    t = frames.astype(float)
    if t.size < 3:
        return np.zeros((0, 3))
    h1 = t[1:-1] - t[:-2]
    h2 = t[2:] - t[1:-1]
    s = 2.0 / (h1 + h2)
    return np.stack([s / h1, -s * (1 / h1 + 1 / h2), s / h2], axis=1)


def _transition_costs(D: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """(F-2, K, 2, 2, 2) cost of branches (a, b, c) at frames (i-1, i, i+1)."""
    a = coef[:, None, None, None, None, 0, None] * D[:-2, :, :, None, None, :]
    b = coef[:, None, None, None, None, 1, None] * D[1:-1, :, None, :, None, :]
    c = coef[:, None, None, None, None, 2, None] * D[2:, :, None, None, :, :]
    return ((a + b + c) ** 2).sum(-1)


def viterbi(D: np.ndarray, coef: np.ndarray, unary: np.ndarray) -> np.ndarray:
    """Best branch index (F, K) in {0, 1} per segment, independently for each segment.

    ``D``: (F, K, 2, 3) candidate unit directions; ``coef``: (F-2, 3) from
    :func:`accel_coefficients`; ``unary``: (F, K, 2) extra cost per branch.
    """
    F, K = D.shape[:2]
    if F == 1:
        return np.argmin(unary, axis=-1)
    C = _transition_costs(D, coef) if F > 2 else np.zeros((0, K, 2, 2, 2))
    V = unary[0][:, :, None] + unary[1][:, None, :]  # (K, a, b)
    back = np.empty((max(F - 2, 0), K, 2, 2), dtype=np.int8)
    for i in range(F - 2):
        total = V[:, :, :, None] + C[i]  # (K, a, b, c)
        arg = np.argmin(total, axis=1)  # (K, b, c)
        back[i] = arg
        V = np.take_along_axis(total, arg[:, None], axis=1)[:, 0] + unary[i + 2][:, None, :]
    out = np.empty((F, K), dtype=int)
    flat = V.reshape(K, 4).argmin(axis=1)
    out[F - 2], out[F - 1] = flat // 2, flat % 2
    ks = np.arange(K)
    for i in range(F - 3, -1, -1):
        out[i] = back[i, ks, out[i + 1], out[i + 2]]
    return out


def smooth_cost(D: np.ndarray, coef: np.ndarray, branch: np.ndarray) -> np.ndarray:
    """(K,) the programme's smoothness cost of branch indices ``branch`` (F, K)."""
    d = np.take_along_axis(D, branch[:, :, None, None], axis=2)[:, :, 0]
    if d.shape[0] < 3:
        return np.zeros(d.shape[1])
    acc = coef[:, 0, None, None] * d[:-2] + coef[:, 1, None, None] * d[1:-1]
    acc = acc + coef[:, 2, None, None] * d[2:]
    return (acc**2).sum(axis=(0, 2))


def choose_branches(
    D: np.ndarray,
    frames: np.ndarray,
    skeleton: Skeleton,
    hints: list[tuple[int, int, int]],
    hinges: list[Hinge],
) -> Branches:
    """Pick every segment's sign in every frame.

    ``D``: (F, K, 2, 3) candidate unit directions, branch 0 = sign +1; ``frames``: (F,);
    ``hints``: (frame index, segment, sign ±1); ``hinges``: parsed ``[[limits]]``.
    """
    F, K = D.shape[:2]
    coef = accel_coefficients(frames)
    unary = np.zeros((F, K, 2))
    hinted = np.zeros(K, dtype=bool)
    for i, k, sign in hints:
        unary[i, k, 1 if sign > 0 else 0] = BIG
        hinted[k] = True
    branch = viterbi(D, coef, unary)
    # Fix the free global reflection of unhinted segments by a convention (reported as such).
    for k in np.flatnonzero(~hinted):
        i = int(np.argmax(np.abs(D[:, k, 0, 2])))
        if branch[i, k] == 0:
            branch[:, k] = 1 - branch[:, k]

    def limits_total(br: np.ndarray) -> float:
        d = np.take_along_axis(D, br[:, :, None, None], axis=2)[:, :, 0]
        return float(sum(hinge_cost(h, skeleton, d).sum() for h in hinges))

    decided = ["hint" if hinted[k] else "unresolved" for k in range(K)]
    by_limit = np.zeros(K, dtype=bool)
    cost: dict = {}
    if hinges:
        touched = sorted({k for h in hinges for k in involved_segments(h, skeleton)})
        free = [k for k in touched if not hinted[k]]
        branch = _global_flips(branch, free, limits_total)
        branch = _limit_sweeps(D, coef, unary, branch, touched, hinges, skeleton)
        base = limits_total(branch)
        for k in free:
            flipped = branch.copy()
            flipped[:, k] = 1 - flipped[:, k]
            if limits_total(flipped) > base + 1e-9:
                by_limit[k] = True
                decided[k] = "joint_limit"
        cost["limits"] = base
    cost["smoothness"] = float(smooth_cost(D, coef, branch).sum())
    signs = np.where(branch == 0, 1, -1)
    runs = [_runs(signs[:, k], k, decided[k], hints) for k in range(K)]
    return Branches(signs, decided, runs, cost)


def _global_flips(branch: np.ndarray, free: list[int], total) -> np.ndarray:
    """Flip whole sign sequences of ``free`` segments to minimise the limits' cost."""
    if not free:
        return branch
    if len(free) <= EXHAUSTIVE_MAX:
        best, best_cost = branch, total(branch)
        for bits in itertools.product((0, 1), repeat=len(free)):
            if not any(bits):
                continue
            trial = branch.copy()
            for k, b in zip(free, bits, strict=True):
                if b:
                    trial[:, k] = 1 - trial[:, k]
            c = total(trial)
            if c < best_cost - 1e-12:
                best, best_cost = trial, c
        return best
    current = total(branch)
    improved = True
    while improved:
        improved = False
        for k in free:
            trial = branch.copy()
            trial[:, k] = 1 - trial[:, k]
            c = total(trial)
            if c < current - 1e-12:
                branch, current, improved = trial, c, True
    return branch


def _limit_sweeps(D, coef, unary, branch, touched, hinges, skeleton, sweeps: int = 2):
    """Re-solve each limited segment's programme with the hinges as unary costs, the other
    segments held; keep a change only if smoothness + limits go down."""
    F = D.shape[0]

    def total(br):
        d = np.take_along_axis(D, br[:, :, None, None], axis=2)[:, :, 0]
        lim = sum(hinge_cost(h, skeleton, d).sum() for h in hinges)
        return float(smooth_cost(D, coef, br).sum() + lim)

    current = total(branch)
    for _ in range(sweeps):
        changed = False
        for k in touched:
            u = unary[:, k : k + 1].copy()
            for b in (0, 1):
                trial = branch.copy()
                trial[:, k] = b
                d = np.take_along_axis(D, trial[:, :, None, None], axis=2)[:, :, 0]
                u[:, 0, b] += sum(
                    hinge_cost(h, skeleton, d) for h in hinges if k in involved_segments(h, skeleton)
                ) if hinges else np.zeros(F)
            new_k = viterbi(D[:, k : k + 1], coef, u)[:, 0]
            if np.array_equal(new_k, branch[:, k]):
                continue
            trial = branch.copy()
            trial[:, k] = new_k
            c = total(trial)
            if c < current - 1e-12:
                branch, current, changed = trial, c, True
        if not changed:
            break
    return branch


def _runs(signs: np.ndarray, k: int, decided: str, hints) -> list[tuple[int, int, int, str]]:
    """Constant-sign runs of one segment with what decided each."""
    change = np.flatnonzero(np.diff(signs) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change - 1, [signs.size - 1]])
    hint_frames = {i for i, kk, _ in hints if kk == k}
    out = []
    for a, b in zip(starts, ends, strict=True):
        if decided == "hint":
            by = "hint" if any(a <= i <= b for i in hint_frames) else "continuity"
        else:
            by = decided
        out.append((int(a), int(b), int(signs[a]), by))
    return out
