"""Pinhole: depth signs the images contradict, flipped after the refinement.

An orthographic mirror image reprojects exactly, so there the pixels never tell a segment's
depth sign; through a pinhole they can. A segment mirrored over a stretch where the sign
stage misjudged two plane passings (a crossing taken for a touch) puts its child nearer or
farther than it is, its image then shrinks or grows with that depth, and the refinement,
unable to pass the segment through the image plane, settles with the child and the markers
beyond it several pixels off (131_01 seen side-on through a 5 m pinhole from BVH frame 300:
the right thigh mirrored in frames 2-46, the knee and ankle 7 px off, 4,500 px² of the
window's 11,000; from the truth's signs the same fit ends at 7,000).

So after the refinement, each stretch of at least ``MIN_RUN`` frames where a marker misses
by more than ``MISS`` noise variances starts a search, the largest misses first (those
summing to less than ``SEARCHED`` of the gain needed are not searched): the sign of the
marker's segment, and of the two above it, flipped between local minima of its depth
(where it can pass the plane: the nearest one on either side, the sequence's end where
there is none), the frames around refined again from the flipped branch solution, and the
flip kept where the refined objective falls by at least ``MIN_GAIN`` px² (times σ̂² above
1 px of noise; of several within ``NEAR`` of the best gain, the one of fewest frames).
Then again, while flips gain, within ``MAX_TRIALS`` refinements per 150 frames and until
the ``FRUITLESS`` largest stretches left are explained by no flip.
The threshold is high because smaller gains are not evidence: the acceleration prior alone
moves the objective by tens to hundreds of px² between a segment's two signs, either way,
and so do the non-rigid thorax-shoulder segments of a real body (on the CMU walks through
the pinhole, flips gaining 50-255 px² were wrong in 9 of 14, those gaining 400 or more right
in every case seen; docs/findings.md, session 13). A hinted frame is never flipped.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..camera import project_pinhole
from ..model import Camera, Skeleton, Tracks
from ..skeleton import forward_kinematics
from .init import branch_directions, perspective_chain
from .limits import Distance
from .refine import refine_windows

log = logging.getLogger("posefit")
progress = logging.getLogger("posefit.progress")

MISS = 16.0  # a marker-frame misses where its squared residual exceeds this many σ̂²
MIN_RUN = 3  # frames a miss must last (gaps of up to 2 frames joined)
MIN_GAIN = 500.0  # px² (times σ̂² above 1 px) of refined objective a flip must gain
SEARCHED = 0.1  # a stretch's summed misses (px²) below this share of MIN_GAIN: not searched
NEAR = 0.9  # flips within this share of the best gain count as as good
MAX_DEPTH = 0.5  # |z| / L at a local minimum where a segment may pass the plane
BOUNDS = 1  # candidate passings on either side of a stretch
UP = 3  # the segment and this many - 1 above it are tried
PAD = 10  # frames refined either side of a flip
MAX_TRIALS = 24  # refinements tried per 150 frames (the search's cost bound)
FRUITLESS = 4  # stretches searched in vain, largest first, after which the search stops


@dataclass(frozen=True)
class Flip:
    """A sign flipped: segment index ``k``, frame indices ``first``..``last`` (into the
    solved frames), and the refined objective's fall ``gain_px2``."""

    k: int
    first: int
    last: int
    gain_px2: float


@dataclass
class Solution:
    """The refined fit: root (n, 3) m, directions (n, K, 3), per-frame status, window facts,
    and the signs (n, K) it was refined from."""

    root: np.ndarray
    d: np.ndarray
    status: np.ndarray
    windows: list[dict]
    signs: np.ndarray


def objective(windows: list[dict]) -> float:
    """Sum of the windows' refined objectives (px²); inf if a window has none (fallback)."""
    values = [w.get("objective_px2") for w in windows]
    return float(sum(values)) if all(v is not None for v in values) else float("inf")


def misses(
    sub: Tracks, seen: np.ndarray, root: np.ndarray, d: np.ndarray, skeleton: Skeleton,
    camera: Camera,
) -> np.ndarray:  # fmt: skip
    """(n, M) px², weighted squared reprojection residuals (0 where unseen)."""
    uv = project_pinhole(forward_kinematics(skeleton, d) + root[:, None, :], camera)
    r2 = np.sum((uv - np.where(seen[..., None], sub.uv, 0.0)) ** 2, axis=-1)
    return np.where(seen, r2 * sub.weight, 0.0)


def stretches(bad: np.ndarray, min_run: int = MIN_RUN) -> list[tuple[int, int]]:
    """(first, last) of the runs of True in ``bad`` (n,), gaps of up to 2 frames joined, at
    least ``min_run`` frames long."""
    idx = np.flatnonzero(bad)
    if idx.size == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > 3)
    firsts = np.concatenate([[idx[0]], idx[cut + 1]])
    lasts = np.concatenate([idx[cut], [idx[-1]]])
    return [(int(a), int(b)) for a, b in zip(firsts, lasts, strict=True) if b - a + 1 >= min_run]


def passing_frames(mag: np.ndarray) -> np.ndarray:
    """Frame indices where a segment may pass the image plane: local minima of its depth
    magnitude ``mag`` (n,) (|z| / L) below ``MAX_DEPTH``."""
    m = np.asarray(mag)
    inner = (m[1:-1] <= m[:-2]) & (m[1:-1] <= m[2:]) & (m[1:-1] < MAX_DEPTH)
    return np.flatnonzero(inner) + 1


def repair_signs(
    sub: Tracks,
    seen: np.ndarray,
    uv_f: np.ndarray,
    root0: np.ndarray,
    D: np.ndarray,
    mag: np.ndarray,
    fixed: np.ndarray,
    current: Solution,
    skeleton: Skeleton,
    camera: Camera,
    lengths: np.ndarray,
    scale: float,
    sigma_px: float,
    opts,
    zp: np.ndarray,
    wp: np.ndarray,
    distances: Sequence[Distance] = (),
) -> tuple[Solution, list[Flip]]:
    """Flip the depth signs the refined fit's misses contradict (module doc).

    ``uv_f`` (n, M, 2) px gaps filled; ``root0`` (n, 3) m the branch solution's root; ``D``
    (n, K, 2, 3) the two candidate directions per segment (branch 0: sign +1); ``mag`` (n, K)
    their depth magnitudes; ``fixed`` (n, K) bool, frames whose sign a hint holds;
    ``current``: the refinement of ``current.signs``; ``distances``: the refinement's
    distance limits. Returns the (possibly) improved
    solution and the flips made."""
    n = mag.shape[0]
    parents = skeleton.parents
    budget = max(MAX_TRIALS, MAX_TRIALS * n // 150)
    flips: list[Flip] = []
    tried: set[tuple[int, int, int]] = set()

    def start(signs: np.ndarray, a: int, b: int) -> np.ndarray:
        d0 = branch_directions(D[a:b], signs[a:b])
        return perspective_chain(
            uv_f[a:b], seen[a:b], root0[a:b], parents, lengths, camera, signs[a:b], d0
        )

    def refined(signs: np.ndarray, a: int, b: int, trial: bool = False) -> tuple:
        part = dataclasses.replace(
            sub,
            frames=sub.frames[a:b],
            uv=sub.uv[a:b],
            weight=sub.weight[a:b],
            time=None if sub.time is None else sub.time[a:b],
        )
        return refine_windows(
            part, seen[a:b], root0[a:b], start(signs, a, b), scale, lengths, parents, camera,
            opts, zp[a:b], wp[a:b], quiet=True, distances=distances, noise_px=sigma_px,
            trial=trial,
        )  # fmt: skip

    def again(signs: np.ndarray, before: Solution) -> tuple:
        # every frame from ``signs``, solving only the windows where they differ from
        # ``before``'s (a flip's cost then grows with the flip, not with the sequence)
        return refine_windows(
            sub, seen, root0, start(signs, 0, n), scale, lengths, parents, camera, opts, zp, wp,
            quiet=True, previous=(before.root, before.d, before.status, before.windows),
            changed=(signs != before.signs).any(axis=1), distances=distances, noise_px=sigma_px,
        )  # fmt: skip

    def span(lo: int, hi: int) -> tuple[int, int]:
        a, b = max(0, lo - PAD), min(n, hi + 1 + PAD)
        if b - a < opts.window <= n:  # windows of the usual length: one problem, built once
            a = max(0, min(a, b - opts.window))
            b = a + opts.window
        return a, b

    need = MIN_GAIN * max(sigma_px, 1.0) ** 2  # px²
    while budget > 0:
        r2 = misses(sub, seen, current.root, current.d, skeleton, camera)
        found = []
        for m in range(1, r2.shape[1]):
            for a, b in stretches(r2[:, m] > MISS * max(sigma_px, 0.3) ** 2):
                found.append((float(r2[a : b + 1, m].sum()), m, a, b))
        found.sort(reverse=True)
        worth = sum(1 for f in found[:FRUITLESS] if f[0] >= SEARCHED * need)
        if worth:
            progress.info("fit: sign repair: %d stretch(es) where markers are missed", worth)
        chosen = None
        for rank, (excess, m, a, b) in enumerate(found):
            if excess < SEARCHED * need or rank >= FRUITLESS:
                # the misses alone fall far short of a gain worth a flip; or the largest
                # ones explained by no flip, and misses everywhere are the model's (the
                # lengths, the camera), not a sign's
                break
            good, bases = [], {}
            for lo, hi, k in _candidates(m, a, b, mag, parents, n):
                if (k, lo, hi) in tried or fixed[lo : hi + 1, k].any() or budget <= 0:
                    continue
                sp = span(lo, hi)
                if sp not in bases:
                    bases[sp] = objective(refined(current.signs, *sp)[3])
                    budget -= 1
                if not np.isfinite(bases[sp]):
                    continue  # a window the refinement failed on: nothing to compare with
                flipped = current.signs.copy()
                flipped[lo : hi + 1, k] *= -1
                # the flip's objective bounded from above (its refinement may stop short):
                # the gain then falls short of what a full refinement would show, never beyond
                gain = bases[sp] - objective(refined(flipped, *sp, trial=True)[3])
                budget -= 1
                if gain >= need:
                    good.append((gain, hi - lo + 1, k, lo, hi, flipped))
            if good:
                top = max(g[0] for g in good)
                chosen = min((g for g in good if g[0] >= NEAR * top), key=lambda g: (g[1], -g[0]))
                break
        if chosen is None:
            break
        gain, _, k, lo, hi, trial = chosen
        tried.add((k, lo, hi))
        root, d, status, windows = again(trial, current)
        current = Solution(root, d, status, windows, trial)
        flips.append(Flip(k, lo, hi, float(gain)))
        log.info(
            "fit: %s flipped in frames %d..%d (the refined objective %.0f px² lower)",
            skeleton.segments[k].child, int(sub.frames[lo]), int(sub.frames[hi]), gain,
        )  # fmt: skip
    return current, flips


def _candidates(m: int, a: int, b: int, mag: np.ndarray, parents: np.ndarray, n: int):
    """(lo, hi, k) flips to try for a miss of marker ``m`` in frames ``a``..``b``: its
    segment and up to ``UP`` - 1 above it, each between passing frames around the stretch."""
    k = m - 1
    for _ in range(UP):
        at = passing_frames(mag[:, k])
        lefts = at[at <= a][-BOUNDS:].tolist() or [0]
        rights = at[at >= b][:BOUNDS].tolist() or [n - 1]
        for lo in lefts:
            for hi in rights:
                yield lo, hi, k
        if parents[k] == 0:
            break
        k = int(parents[k]) - 1
