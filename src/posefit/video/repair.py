"""Identity repair after tracking: swaps that break the skeleton's segment lengths.

Two markers alike can swap identities where they meet in the image (side-on, the left and
right shoulders pass within a few pixels again and again). Frame to frame, the tracker cannot
always tell which blob is which when they part. Over the whole stretch until they meet
again, the skeleton can: a segment's image length is at most its length times the image
scale (px per metre), so an elbow joined to the wrong shoulder often makes its upper arm
twice too long in the image.

For every pair of markers, the frames between two of their meetings (where they come within
``meet`` px of each other or vanish together) are a stretch where the two may be the wrong
way round. A stretch is swapped back when the segments at the two markers break the length
bound there far more than they would with the names exchanged. The image scale per frame comes
from the other segments: the largest image length over metre length among them, over a
window of frames (somewhere in a second of motion some segment lies near the image plane).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d

from ..model import Skeleton
from ..skeleton import segment_vectors
from .colors import distinct

MEET_PX = 16.0  # two markers this close (or vanished together) may have swapped
SCALE_WINDOW = 31  # frames over which the largest length ratio gives the image scale
TOLERANCE = 0.10  # a segment may look this much longer than the scale allows (noise, depth)
MIN_EXCESS = 2.0  # summed relative excess a stretch must show before it is judged
GAIN = 4.0  # the names are exchanged only if that lowers the excess this many times
NO_WORSE = 0.1  # ... and neither marker's own excess grows by more than this
MEETING_FRAMES = 5  # a meeting this long is one the summary names (long_meetings)


def repair_identities(
    uv: np.ndarray,
    skeleton: Skeleton,
    meet: float = MEET_PX,
    pinned: np.ndarray | None = None,
    classes: np.ndarray | None = None,
) -> tuple[np.ndarray, list[tuple[int, int, int, int]]]:
    """Swap back the stretches where two markers' names break the segment lengths.

    ``uv``: (F, M, 2) px tracks in skeleton order (NaN where missing); ``pinned``: (F, M)
    bool, the cells a user labelled, whose names are kept (a stretch is cut there);
    ``classes``: (M,) colour classes (-1: none), two markers of different colours are
    never exchanged (:mod:`posefit.video.colors`). Returns
    the repaired copy and the swaps made: (marker a, marker b, first frame, last frame)
    indices. The stretch whose exchange helps most is taken first, then the others are
    judged again.
    """
    out = uv.copy()
    F, M = uv.shape[:2]
    swaps: list[tuple[int, int, int, int]] = []
    if M < 3 or F < 3:
        return out, swaps
    parents = np.concatenate([[-1], skeleton.parents]).astype(int)
    apart = distinct(np.full(M, -1) if classes is None else classes)
    at = [_segments_at(parents, (m,)) for m in range(M)]
    for _ in range(4 * M):  # each round lowers the total excess; this only bounds the loop
        ratios = _ratios(out, skeleton)
        # Per frame, the segments from the largest length ratio down: the scale without
        # some segments is the first ratio among the others.
        order = np.argsort(-np.nan_to_num(ratios, nan=-1.0), axis=1)
        ranked = np.take_along_axis(ratios, order, axis=1)
        found = []
        for a in range(1, M):
            for b in range(a + 1, M):
                if apart[a, b]:
                    continue
                stretches = _stretches(out[:, a], out[:, b], meet)
                if pinned is not None:
                    stretches = _cut(stretches, np.flatnonzero(pinned[:, a] | pinned[:, b]))
                if not stretches:
                    continue
                scale = _scale(order, ranked, np.union1d(at[a], at[b]))
                for lo, hi in stretches:
                    gain = _gain(out, ratios, skeleton, at, scale, a, b, lo, hi)
                    if gain > 0:
                        found.append((gain, a, b, lo, hi))
        if not found:
            break
        # The best first; one that overlaps it (frames within the scale's window) is judged
        # again on the next round, with the first one's names in place.
        done: list[tuple[int, int]] = []
        for _, a, b, lo, hi in sorted(found, reverse=True):
            if any(lo < end + SCALE_WINDOW and s < hi + SCALE_WINDOW for s, end in done):
                continue
            out[lo:hi, [a, b]] = out[lo:hi, [b, a]]
            swaps.append((a, b, lo, hi - 1))
            done.append((lo, hi))
    return out, swaps


def _gain(out, ratios, skeleton, at, scale, a: int, b: int, lo: int, hi: int) -> float:
    """How much exchanging ``a`` and ``b`` over frames [lo, hi) lowers the excess of the
    segments at them (0 if it does not clearly, or if either marker is worse off).
    ``ratios``: :func:`_ratios` of ``out``."""
    both = np.isfinite(out[lo:hi, a, 0]) & np.isfinite(out[lo:hi, b, 0])
    if both.sum() < 3:
        return 0.0  # a name moved onto a gap would show no excess: no evidence
    frames = np.flatnonzero(both) + lo
    trial = out[frames]
    trial[:, [a, b]] = trial[:, [b, a]]
    swapped = _ratios(trial, skeleton)
    per = [
        (_excess(ratios[frames], at[m], scale[frames]), _excess(swapped, at[m], scale[frames]))
        for m in (a, b)
    ]
    before, after = per[0][0] + per[1][0], per[0][1] + per[1][1]
    if before < MIN_EXCESS or after * GAIN >= before:
        return 0.0
    # A third marker's error (a wrist on the wrong blob) can make one of the two look long;
    # exchanging names with a marker that was right would only move the excess onto it.
    if any(new > old + NO_WORSE for old, new in per):
        return 0.0
    return before - after


def _stretches(pa: np.ndarray, pb: np.ndarray, meet: float) -> list[tuple[int, int]]:
    """[lo, hi) frame ranges after a meeting of two tracks (F, 2) px and up to the next: a
    meeting is a frame where both are missing or where they (or, for one missing, where it
    was last seen) are within ``meet`` px."""
    meeting = _meeting(pa, pb, meet)
    edges = np.diff(meeting.astype(int))
    starts = np.flatnonzero(edges == -1) + 1  # first frame after a meeting
    ends = np.flatnonzero(edges == 1) + 1  # first frame of the next meeting
    return [(int(s), int(ends[ends > s][0]) if (ends > s).any() else len(pa)) for s in starts]


def _cut(stretches: list[tuple[int, int]], at: np.ndarray) -> list[tuple[int, int]]:
    """The [lo, hi) ranges with the frames ``at`` taken out (each range split there)."""
    out = []
    for lo, hi in stretches:
        for f in at[(at >= lo) & (at < hi)]:
            if f > lo:
                out.append((lo, int(f)))
            lo = int(f) + 1
        if hi > lo:
            out.append((lo, hi))
    return out


def long_meetings(
    uv: np.ndarray, min_frames: int = MEETING_FRAMES, meet: float = MEET_PX
) -> list[tuple[int, int, int, int]]:
    """Where two markers ran together for ``min_frames`` frames or more and parted again:
    (marker a, marker b, first frame, last frame), longest first. ``uv`` (F, M, 2) px. After
    such a meeting, which is which rests on the tracker's guess (and on the repair)."""
    M = uv.shape[1]
    out = []
    for a in range(M):
        for b in range(a + 1, M):
            close = _meeting(uv[:, a], uv[:, b], meet, apart_unseen=False)
            both = np.isfinite(uv[:, a, 0]) & np.isfinite(uv[:, b, 0])
            edges = np.diff(np.concatenate([[0], close.astype(int), [0]]))
            for lo, hi in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
                # a real meeting: seen apart before it and after it
                if hi - lo >= min_frames and both[:lo].any() and both[hi:].any():
                    out.append((a, b, int(lo), int(hi - 1)))
    return sorted(out, key=lambda m: m[2] - m[3])


def _meeting(pa: np.ndarray, pb: np.ndarray, meet: float, apart_unseen: bool = True):
    """(F,) bool: the two tracks within ``meet`` px (a missing one where it was last seen),
    or, with ``apart_unseen``, both missing wherever they were last seen."""
    seen_a, seen_b = np.isfinite(pa[:, 0]), np.isfinite(pb[:, 0])
    qa = np.where(seen_a[:, None], pa, _carry(pa))
    qb = np.where(seen_b[:, None], pb, _carry(pb))
    with np.errstate(invalid="ignore"):
        close = np.linalg.norm(qa - qb, axis=1) < meet
    return close | (~seen_a & ~seen_b) if apart_unseen else close


def _carry(p: np.ndarray) -> np.ndarray:
    """(F, 2): each frame's last seen position (NaN before the first)."""
    idx = np.maximum.accumulate(np.where(np.isfinite(p[:, 0]), np.arange(len(p)), -1))
    out = np.full_like(p, np.nan)
    out[idx >= 0] = p[idx[idx >= 0]]
    return out


def _segments_at(parents: np.ndarray, markers: tuple[int, ...]) -> np.ndarray:
    """Segment indices (child marker - 1) touching any of ``markers``."""
    return np.array(
        [c - 1 for c in range(1, len(parents)) if c in markers or parents[c] in markers], int
    )


def _ratios(uv: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """(F, K) image length (px) over metre length of every segment, NaN where unseen."""
    return np.linalg.norm(segment_vectors(skeleton, uv), axis=-1) / skeleton.lengths


def _scale(order: np.ndarray, ranked: np.ndarray, exclude: np.ndarray) -> np.ndarray:
    """(F,) px/m: the largest length ratio among the segments not in ``exclude`` (``order``
    and ``ranked``: (F, K) segments and ratios per frame from the largest), its maximum over
    a window of frames (NaN where none is seen)."""
    others = ~np.isin(order, exclude)
    first = np.argmax(others, axis=1)
    per_frame = np.nan_to_num(ranked[np.arange(len(order)), first], nan=-np.inf)
    per_frame[~others.any(axis=1)] = -np.inf  # no other segment: no scale to judge by
    w = maximum_filter1d(per_frame, SCALE_WINDOW, mode="nearest")
    return np.where(np.isfinite(w), w, np.nan)


def _excess(ratios: np.ndarray, segs: np.ndarray, scale: np.ndarray) -> float:
    """Summed relative excess of the segments ``segs`` over the scale's bound; ``ratios``
    (n, K) and ``scale`` (n,) of the same frames."""
    r = ratios[:, segs] / scale[:, None]
    return float(np.maximum(np.nan_to_num(r - 1.0 - TOLERANCE, nan=0.0), 0.0).sum())
