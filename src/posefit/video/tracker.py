"""The frame-to-frame state machine behind :mod:`posefit.video.track`.

Per frame: predict every marker at constant velocity, assign detections by the Hungarian
method in two rounds (markers seen in the previous frame, then lost ones with a widening
gate, never farther from their parent than their segment can reach in the image, and a
coloured one lost long looked for beside its parent), let a lost marker take the one free
blob within its segment's reach of its parent that no other missing marker could be, and
coloured markers no label placed a blob of their colour within reach of their parent, then
update. A coloured marker found again far from its prediction, or placed for the first
time, leaves the blob unnamed where another marker of its colour not found this frame could
be there too: a far hip hidden behind the body does not take the wrist of its side swinging
past. The cost of giving
detection k to marker m is its distance to m's prediction plus ``length_weight`` times the
change it would make to m's distance from its parent in the image (segments turn about
their parent far more than they change length).
Where two markers could swap detections for little extra cost (they cross at similar
speeds), both ways are followed ``lookahead`` frames on and the cheaper one is kept. Where two
markers that shared a blob part again, the pairing with the smoother paths through the whole
episode is kept (:mod:`posefit.video.separation`), and the episode's frames that were the
wrong way round are swapped in the output.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from .colors import compatible, distinct
from .detect import Detections
from .separation import smoothest

NEVER = 10**6  # "missed" count of a marker not yet placed
BIG = 1e9
GATE_SIGMAS = 4.0  # a seen marker's gate: this many RMS prediction errors (within limits)
# Frames followed on, and looked back on before the window, when two markers part: on the
# walk bench 3 did best (2 to 6 tried); further on, other markers' crossings blur the score.
PART_AHEAD = 3
# A lost marker's reach from its parent, as a multiple of its length times the px per metre
# seen so far (:meth:`Tracker._beyond_reach`).
REACH_MARGIN = 1.3
# The image's px per metre is read off the segments' longest images: the third longest, as
# a wrong match now and then makes one segment look far too long (:class:`State`); of a
# skeleton with fewer than 6 segments, the one half of them down (an arm: the longer of
# its two; the shorter, its forearm foreshortened at the start, kept a wrist swinging fast
# at 15 fps beyond reach of its elbow for 41 frames).
REACH_RANK = 3
# A blob less round than this share of the marker's usual roundness is not an observation
# (``Tracker.squashed``; among 3,400 tracked marker-frames of the walk side-on, those off by
# more than 3 px had roundness 0.41-0.55 against a usual 0.96, those within 0.5 px 0.86+).
ROUND_DROP = 0.85
# A coloured marker found again (or for the first time) where another marker of its colour,
# not found this frame, could be leaves the blob unnamed (:meth:`Tracker._rivalled`). Not a
# rival: a marker more than this many segments from an ancestor found this frame (its reach
# then covers half the body: the far arm never seen side-on kept the far knee unnamed; the
# walk with the body hiding markers, side-on: 1 segment 19 swapped marker-frames, 2 none, 3
# none but 2,790 marker-frames tracked against 2,872), nor, for a marker taken up for the
# first time, one of its own chain below it (a shoulder is taken before its elbow: else,
# labelled only where frame 0 shows them, 279 swapped marker-frames side-on instead of 0).
MAX_CHAIN = 2
# A blob at a spot where blobs stay put (:mod:`posefit.video.fixtures`) is not taken by a
# marker seen elsewhere, in this many frames, while the spot had a blob no marker took: a
# ball swinging past a disc on the wall stopped on it for the rest of the video.
CO_SEEN = 3


@dataclass
class State:
    """``pos``/``vel`` (M, 2) px and px/frame; ``missed`` (M,) frames since last seen;
    ``area_ref`` (M,) px² usual blob area; ``small_run`` (M,) frames in a row seen small;
    ``seg`` (M,) px image distance to the parent when last seen; ``innov`` (M,) px², the
    running mean square distance between prediction and detection; ``rel`` (M, 2) px, the
    offset from the parent at the marker's last sighting (NaN: the parent was not seen
    then); ``round_ref`` (M,) the usual roundness of its blob; ``longest`` (M,) px per
    metre, the largest image length per metre of length each marker's segment has had;
    ``moving`` (M,) bool: whether ``vel`` was measured (from two sightings a few frames
    apart), not assumed 0; ``reach`` px per metre, the ``REACH_RANK``-th largest of those
    (NaN: none seen), so that a wrong match or two (a hip's track on its knee for two frames,
    102 px from the pelvis) cannot make every segment reach across the body."""

    pos: np.ndarray
    vel: np.ndarray
    missed: np.ndarray
    area_ref: np.ndarray
    small_run: np.ndarray
    seg: np.ndarray
    innov: np.ndarray
    rel: np.ndarray
    longest: np.ndarray
    round_ref: np.ndarray
    reach: float = np.nan
    moving: np.ndarray | None = None  # (M,) bool: ``vel`` measured (two sightings close)
    sighted: np.ndarray | None = None  # (M,) bool: observed in this pass (not only placed)

    @staticmethod
    def start(xy: np.ndarray, gate: float) -> State:
        M = xy.shape[0]
        missed = np.where(np.isfinite(xy[:, 0]), 0, NEVER)
        nan = np.full(M, np.nan)
        innov = np.full(M, (gate / GATE_SIGMAS) ** 2)
        return State(
            xy.copy(), np.zeros((M, 2)), missed, nan.copy(), np.zeros(M, int), nan, innov,
            np.full((M, 2), np.nan), np.full(M, np.nan), np.full(M, np.nan),
            moving=np.zeros(M, bool), sighted=np.zeros(M, bool),
        )  # fmt: skip

    def copy(self) -> State:
        return replace(
            self, **{k: v.copy() for k, v in vars(self).items() if isinstance(v, np.ndarray)}
        )


class Tracker:
    """Runs passes over the detections ``dets`` for a skeleton with ``parent`` (M,) (each
    marker's parent index, -1 for the root) under ``opts`` (a ``TrackOptions``).
    ``marker_cls`` (M,) and ``blob_cls`` (one (N,) array per frame): colour classes
    (:mod:`posefit.video.colors`; -1: none), by which a marker with a colour takes only
    blobs of it and two markers of different colours never change places. ``length`` (M,)
    metres, each marker's segment to its parent (NaN for the root; None: unknown).
    ``spots`` (one (N,) int array per frame): the spot of each blob where blobs stay put
    (:func:`posefit.video.fixtures.fixed_spots`; -1: none), ``spot_xy`` (S, 2) px their
    centres."""

    def __init__(
        self,
        dets: Sequence[Detections],
        parent: np.ndarray,
        opts,
        marker_cls: np.ndarray | None = None,
        blob_cls: Sequence[np.ndarray] | None = None,
        length: np.ndarray | None = None,
        spots: Sequence[np.ndarray] | None = None,
        spot_xy: np.ndarray | None = None,
    ) -> None:
        self.dets, self.parent, self.opts = dets, parent, opts
        # each frame's blobs' places where blobs stay put (-1: none; fixtures.fixed_spots)
        self.spots = [np.full(len(d), -1) for d in dets] if spots is None else list(spots)
        self.n_spots = max((int(s.max()) + 1 for s in self.spots if len(s)), default=0)
        self.spot_xy = np.zeros((0, 2)) if spot_xy is None else np.asarray(spot_xy, float)
        M = len(parent)
        self.length = np.full(M, np.nan) if length is None else np.asarray(length, float)
        self.marker_cls = np.full(M, -1) if marker_cls is None else np.asarray(marker_cls)
        self.blob_cls = [np.full(len(d), -1) for d in dets] if blob_cls is None else list(blob_cls)
        self.distinct = distinct(self.marker_cls)
        # Most blobs are a marker's disc on its own: their median roundness is where every
        # marker's usual roundness starts (one first seen run into another is not the norm).
        every = [d.roundness for d in dets if len(d)]
        self.round_typical = float(np.median(np.concatenate(every))) if every else np.nan
        # (F, M) bool: output cells whose blob was much less round than the marker's usual
        self.squashed = np.zeros((len(dets), M), bool)
        # Each marker's skeleton neighbours, parent and children, as lists of indices.
        self.nbrs = [
            [int(q) for q in np.flatnonzero((parent == m) | (np.arange(len(parent)) == parent[m]))]
            for m in range(len(parent))
        ]

    def run(
        self,
        frames: list[int],
        start: np.ndarray,
        uv: np.ndarray,
        weight: np.ndarray,
        placed: dict[int, np.ndarray] | None = None,
    ):
        """Track over ``frames`` in order from ``start`` (M, 2) px (NaN: a marker not placed
        yet), writing ``uv`` (F, M, 2) and ``weight`` (F, M) at those frames. ``placed``:
        frame -> (M, 2) px, markers a user placed there (NaN for the others), which take
        those spots whatever the pass had them do; the others carry on."""
        st = State.start(start, self.opts.gate)
        st.round_ref[:] = self.round_typical
        M = st.pos.shape[0]
        # What the pass has seen, by pass index: positions (detections and halves of merged
        # blobs), which other marker a position's blob was shared with, and when each pair
        # last shared one (and when that was last settled).
        self.hist = np.full((len(frames), M, 2), np.nan)
        self.partner = np.full((len(frames), M), -1)
        self.shared = np.full((M, M), -NEVER)
        self.settled = np.full((M, M), -NEVER)
        self.placed_at = np.full(M, -NEVER)  # pass index where a user last placed a marker
        # frames of this pass in which each marker was seen elsewhere while each spot had a
        # blob no marker took: such a spot's blob is the wall's, never this marker's
        self.co_seen = np.zeros((M, self.n_spots), int)
        for i, f in enumerate(frames):
            self._i = i
            placing = placed is not None and f in placed
            self._fixed = self._place(st, placed[f]) if placing else np.zeros(M, bool)
            pred, cost_fn, matched = self._assign(st, f, self._fixed)
            matched = self._resolve(st, frames, i, pred, cost_fn, matched)
            matched = self._separate(st, frames, i, pred, matched, uv, weight)
            self._update(st, f, matched, pred, uv, weight)

    def _place(self, st: State, xy: np.ndarray) -> np.ndarray:
        """Markers a user placed at this frame (``xy`` (M, 2) px, NaN for the others) start
        afresh there: their velocity, gate, usual blob size and distances to their skeleton
        neighbours were learnt on what may have been another marker's path (or on two
        markers run together), and a pair they shared a blob with is settled by the placing.
        Returns (M,) bool, the placed markers."""
        fixed = np.isfinite(xy[:, 0])
        st.pos[fixed] = xy[fixed]
        st.vel[fixed] = 0.0
        st.moving[fixed] = False
        st.sighted[fixed] = False
        st.missed[fixed] = 0
        st.small_run[fixed] = 0
        st.area_ref[fixed] = np.nan
        st.innov[fixed] = (self.opts.gate / GATE_SIGMAS) ** 2
        self._forget_segments(st, np.flatnonzero(fixed))
        self.placed_at[fixed] = self._i
        self.settled[fixed, :] = self.shared[fixed, :]
        self.settled[:, fixed] = self.shared[:, fixed]
        return fixed

    def _forget_segments(self, st: State, ms: np.ndarray) -> None:
        """The image distances and offsets of markers ``ms`` to their parents and children,
        learnt on what may have been another marker's path."""
        near = np.isin(np.arange(len(self.parent)), ms) | np.isin(self.parent, ms)
        st.seg[near] = np.nan
        st.rel[near] = np.nan

    # -- one frame --------------------------------------------------------------------

    def _assign(self, st: State, f: int, fixed: np.ndarray | None = None):
        opts, d = self.opts, self.dets[f]
        M = st.pos.shape[0]
        steps = np.minimum(st.missed + 1, opts.max_coast)
        pred = st.pos + st.vel * steps[:, None]
        # A marker that moves predictably (a pelvis) gets a tight gate, a swinging wrist a
        # wide one: a tight gate stops a cascade of markers each taking its neighbour's blob.
        own = np.clip(GATE_SIGMAS * np.sqrt(st.innov), opts.min_gate, opts.gate)
        gates = np.where(
            st.missed == 0,
            own,
            np.minimum(opts.gate * (1 + 0.5 * st.missed), opts.reacquire),
        )

        # A lost marker is found again only where its image distance to its parent has
        # changed by less than a gate plus that distance: a segment turns and foreshortens
        # while hidden, but a hip 20 px from the pelvis does not reappear 130 px from it on
        # a shoulder's blob.
        stretch = np.where(st.missed > 0, opts.gate + np.nan_to_num(st.seg, nan=np.inf), np.inf)

        blob_cls = self.blob_cls[f]
        spot = self.spots[f]
        self._spot = spot

        def cost_fn(ms: np.ndarray, ks: np.ndarray) -> np.ndarray:
            dist = np.linalg.norm(pred[ms, None, :] - d.xy[None, ks, :], axis=-1)
            change = self._length_change(st, ms, d.xy[ks], pred)
            cost = dist + opts.length_weight * change
            ok = (dist <= gates[ms, None]) & (change <= stretch[ms, None])
            ok &= compatible(self.marker_cls[ms], blob_cls[ks])
            ok &= self._may_take(ms, spot[ks])
            return np.where(ok, cost, BIG)

        matched = np.full(M, -1)
        taken = np.zeros(len(d), bool)
        self._guessed = np.zeros(M, bool)  # taken as the one blob it can be: no velocity
        fixed = np.zeros(M, bool) if fixed is None else fixed
        for m in np.flatnonzero(fixed):
            # a placed marker takes the detection it was snapped to (none: it is missing)
            at = np.flatnonzero(~taken & (np.abs(d.xy - st.pos[m]).max(axis=1) < 1e-6))
            if at.size:
                matched[m], taken[at[0]] = at[0], True
        active = np.flatnonzero((st.missed == 0) & ~fixed)
        lost = np.flatnonzero((st.missed > 0) & np.isfinite(st.pos[:, 0]) & ~fixed)
        for group in (active, lost):
            free = np.flatnonzero(~taken)
            if len(group) == 0 or len(free) == 0:
                continue
            if group is lost:
                self._follow_parent(st, group, pred, gates, matched, d.xy)
            cost = cost_fn(group, free)
            if group is lost:
                far = self._beyond_reach(st, group, d.xy[free], d.xy, matched)
                cost = np.where(far, BIG, cost)
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] < BIG:
                    matched[group[r]] = free[c]
                    taken[free[c]] = True
            if group is lost:
                near = np.linalg.norm(d.xy[np.maximum(matched, 0)] - pred, axis=-1) <= own
                self._doubtful(st, group, d.xy, matched, taken, fixed, near, pred, gates)
        self._root_only_blob(st, d, blob_cls, matched, taken, fixed)
        self._acquire(st, d.xy, blob_cls, matched, taken, fixed, pred, gates)
        return pred, cost_fn, matched

    def _doubtful(self, st, group, found, matched, taken, fixed, near, pred, gates) -> None:
        """A coloured marker found again farther from its prediction than a seen marker
        may be (``near`` (M,) bool: within that), or lost past its coasting, gives back the
        blob if another marker of its colour not found this frame could be there as well (in
        place: ``matched``, ``taken``): its prediction says little then."""
        for m in group:
            k = matched[m]
            if k < 0 or self.marker_cls[m] < 0:
                continue
            if st.missed[m] <= self.opts.max_coast and near[m]:
                continue
            if self._rivalled(st, m, found[k], found, matched, fixed, pred, gates):
                matched[m], taken[k] = -1, False

    def _root_only_blob(self, st, d, blob_cls, matched, taken, fixed) -> None:
        """The root, unmatched while its velocity is unknown (its pass's first frames, or
        found again after a long gap), takes the one free blob of its usual size (and its
        colour) when every other marker placed is matched: then nothing else can be it, and
        its gate, before it has a velocity, is no bound on how far it moves (a ball at 15
        fps moving 38 px a frame was lost for 33 frames). In place: ``matched``, ``taken``."""
        if fixed[0] or matched[0] >= 0 or not np.isfinite(st.pos[0, 0]) or st.moving[0]:
            return
        placed = np.isfinite(st.pos[:, 0])
        if (matched[1:][placed[1:]] < 0).any() or not np.isfinite(st.area_ref[0]):
            return
        ratio = self.opts.merge_ratio
        ok = ~taken & compatible(self.marker_cls[[0]], blob_cls)[0]
        ok &= (d.area * ratio >= st.area_ref[0]) & (d.area <= ratio * st.area_ref[0])
        # no farther than a lost marker's widest gate: a root leaving the frame does not jump
        # to a distractor of its size across the image
        ok &= np.linalg.norm(d.xy - st.pos[0], axis=-1) <= self.opts.reacquire
        ok[ok] = self._may_take([0], self._spot[ok])[0]
        if ok.sum() == 1:
            k = int(np.flatnonzero(ok)[0])
            matched[0], taken[k] = k, True
            self._guessed[0] = True

    def _acquire(self, st, found, blob_cls, matched, taken, fixed, pred, gates) -> None:
        """Markers the assignment left unmatched, whose parent it matched: a lost one takes
        the one blob it can be (:meth:`_only_candidate`); a coloured one not placed yet (no
        labelled frame places it: the far hip of a walk filmed side-on) takes a free blob of
        its colour within its segment's reach of its parent, nearest the parent first;
        markers alike never placed cannot be told from the blobs around them, so they wait
        for a label (in place: ``matched``, ``taken``). ``found``: (N, 2) px, this frame's
        detections."""
        reach = st.reach if np.isfinite(st.reach) else self._reach_now(found, matched)
        if not np.isfinite(reach):
            return
        M = len(self.parent)
        for m in range(M):  # parents come before their children
            p = self.parent[m]
            if fixed[m] or matched[m] >= 0:
                continue
            if p < 0 or matched[p] < 0 or not np.isfinite(self.length[m]):
                continue
            if np.isfinite(st.pos[m, 0]):
                self._only_candidate(st, m, found, blob_cls, matched, taken, fixed, pred, gates)
                continue
            if self.marker_cls[m] < 0:
                continue
            free = np.flatnonzero(~taken & (blob_cls == self.marker_cls[m]))
            free = free[self._may_take([m], self._spot[free])[0]]
            if not len(free):
                continue
            dist = np.linalg.norm(found[free] - found[matched[p]], axis=-1)
            far = self._reach_px(reach, self.length[m])
            k = int(np.argmin(dist))
            if dist[k] > far:
                continue
            # A blob another marker of the colour, not found this frame, could be is not
            # taken: a far hip would take its own side's wrist swinging past.
            if self._rivalled(
                st, m, found[free[k]], found, matched, fixed, pred, gates, below=False
            ):
                continue
            matched[m], taken[free[k]] = free[k], True

    def _only_candidate(self, st, m, found, blob_cls, matched, taken, fixed, pred, gates):
        """A lost marker takes the one free blob it may take (of its colour, if it has one)
        within its segment's reach of its parent, found this frame, when no other marker not
        found this frame could be there (in place: ``matched``, ``taken``): then nothing else
        can be. Its gate widens by half a gate a frame from where it was lost, which a limb
        swinging faster never catches up with (a wrist moving 35 px a frame at the start of
        a video, its velocity unknown: lost at frame 1 and never found again though its blob
        was the only one free). ``found``: (N, 2) px."""
        if st.missed[m] == 0 or not np.isfinite(st.reach):
            return
        free = np.flatnonzero(~taken & compatible(self.marker_cls[[m]], blob_cls)[0])
        free = free[self._may_take([m], self._spot[free])[0]]
        if not len(free):
            return
        at = found[matched[self.parent[m]]]
        ok = np.linalg.norm(found[free] - at, axis=-1) <= self._reach_px(st.reach, self.length[m])
        if ok.sum() != 1:
            return  # none, or more than one it could be
        k = int(free[ok][0])
        # a rival is any marker not found this frame that may take the blob and is within
        # its gate of it or its chain's reach of a found ancestor (lost lately or not)
        for n in np.flatnonzero((matched < 0) & ~fixed):
            if n == m or not compatible(self.marker_cls[[n]], blob_cls[[k]])[0, 0]:
                continue
            lately = np.isfinite(st.pos[n, 0]) and st.missed[n] <= self.opts.max_coast
            if lately and np.linalg.norm(pred[n] - found[k]) <= gates[n]:
                return
            if self._within_reach(st, int(n), found[k], found, matched):
                return
        matched[m], taken[k] = k, True
        self._guessed[m] = True

    def _may_take(self, ms, sp: np.ndarray) -> np.ndarray:
        """(len(ms), len(sp)) bool: whether each marker of ``ms`` may take a blob at each
        spot of ``sp`` (-1: at none): not if it was seen elsewhere in ``CO_SEEN`` frames
        while the spot had a blob no marker took (:meth:`_count_spots`)."""
        ms, sp = np.asarray(ms, int), np.asarray(sp, int)
        if not self.n_spots or not len(sp):
            return np.ones((len(ms), len(sp)), bool)
        co = self.co_seen[ms][:, np.maximum(sp, 0)]
        return (sp[None, :] < 0) | (co < CO_SEEN)

    def _count_spots(self, f: int, matched: np.ndarray, merged: np.ndarray) -> None:
        """After frame ``f``: each marker seen on a blob counts the spots whose blobs no
        marker took (a spot a marker rests on, an elbow for two seconds, is not the wall's:
        the wrist coming to rest there later was refused it for the rest of the video)."""
        if not self.n_spots:
            return
        spot = self.spots[f].copy()
        spot[matched[matched >= 0]] = -1
        here = np.unique(spot[spot >= 0])
        if not len(here):
            return
        for m in np.flatnonzero(matched >= 0):
            k = matched[m]
            if merged[k]:
                continue  # two markers' blobs run together: either may be at the spot
            self.co_seen[m, here] += 1

    def _reach_now(self, found: np.ndarray, matched: np.ndarray) -> float:
        """px per metre as :class:`State` reads it, from this frame's matches alone (the
        first frame of a pass; NaN where no segment has both ends matched)."""
        p = np.maximum(self.parent, 0)
        ok = (self.parent >= 0) & (matched >= 0) & (matched[p] >= 0) & np.isfinite(self.length)
        if not ok.any():
            return np.nan
        seg = np.linalg.norm(found[matched[ok]] - found[matched[p[ok]]], axis=-1)
        return _ranked(seg / self.length[ok], len(self.parent) - 1)

    def _rivalled(self, st, m, xy, found, matched, fixed, pred, gates, below=True) -> bool:
        """Whether another marker of m's colour not found this frame could be at ``xy`` px:
        one lost lately within its gate of its prediction (``pred``, ``gates`` (M,)), one
        lost longer or never placed within its chain's reach of a found ancestor; markers
        below m in the skeleton count only with ``below``."""
        for n in np.flatnonzero((matched < 0) & (self.marker_cls == self.marker_cls[m]) & ~fixed):
            if n == m or (not below and self._descends(int(n), m)):
                continue
            if np.isfinite(st.pos[n, 0]) and st.missed[n] <= self.opts.max_coast:
                if np.linalg.norm(pred[n] - xy) <= gates[n]:
                    return True
            elif self._within_reach(st, int(n), xy, found, matched):
                return True
        return False

    def _reach_px(self, per_m: float, metres: float) -> float:
        """px: how far from its parent (or ancestor) a chain of ``metres`` can end in the
        image at ``per_m`` px per metre, with the margin (``REACH_MARGIN``, ``min_gate``)."""
        return REACH_MARGIN * per_m * metres + self.opts.min_gate

    def _descends(self, n: int, m: int) -> bool:
        """Whether marker n lies below marker m in the skeleton."""
        while n >= 0:
            n = int(self.parent[n])
            if n == m:
                return True
        return False

    def _within_reach(self, st, m: int, xy: np.ndarray, found, matched) -> bool:
        """Whether marker m could be at ``xy`` px: within the chain's reach of its nearest
        ancestor found this frame (``found`` (N, 2) px indexed by ``matched``); False where
        that is more than ``MAX_CHAIN`` segments up, True where none is found within that or
        a length or the px per metre is unknown."""
        total, a, links = 0.0, m, 0
        while a >= 0 and matched[a] < 0:
            total += self.length[a] if a > 0 else np.nan
            a = int(self.parent[a])
            links += 1
        if links > MAX_CHAIN:
            return False
        if a < 0 or not np.isfinite(total * st.reach):
            return True
        far = self._reach_px(st.reach, total)
        return bool(np.linalg.norm(xy - found[matched[a]]) <= far)

    def _follow_parent(self, st, group, pred, gates, matched, found) -> None:
        """A coloured marker lost past its coasting is looked for at its offset from its
        parent when last seen, where the parent was found this frame, within the widest gate
        (in place: ``pred``, ``gates``). Waiting where it was lost, a marker on a walking
        body is soon left behind by it and never found again (a shoulder hidden for a few
        frames side-on, lost for the rest of the clip). Markers alike are not: near the
        parent there is often another marker's blob (the other knee), while a coloured
        marker takes only blobs of its colour. ``found``: (N, 2) px, this frame's detections
        (``matched`` indexes them)."""
        for m in group:
            p = self.parent[m]
            if self.marker_cls[m] < 0 or st.missed[m] <= self.opts.max_coast:
                continue
            if p < 0 or matched[p] < 0 or not np.isfinite(st.rel[m, 0]):
                continue
            pred[m] = found[matched[p]] + st.rel[m]
            gates[m] = self.opts.reacquire

    def _beyond_reach(
        self, st: State, ms: np.ndarray, xy: np.ndarray, found: np.ndarray, matched: np.ndarray
    ) -> np.ndarray:
        """(len(ms), len(xy)) bool: detections ``xy`` farther from marker m's parent, where it
        was found this frame (``found`` (N, 2) px, indexed by ``matched``), than its segment
        can be long in the image. No segment's image is
        longer than its length times the px per metre at its depth, and the segments seen so
        far bound that from below (``reach``); a margin covers a subject nearer the camera
        than it was and segments not yet seen in the image plane. A hip lost behind the body
        then does not come back on a shoulder of its colour."""
        out = np.zeros((len(ms), len(xy)), bool)
        if not np.isfinite(st.reach):
            return out
        for r, m in enumerate(ms):
            p = self.parent[m]
            if p < 0 or not np.isfinite(self.length[m]) or matched[p] < 0:
                continue
            at = found[matched[p]]
            far = self._reach_px(st.reach, self.length[m])
            out[r] = np.linalg.norm(xy - at, axis=-1) > far
        return out

    def _length_change(self, st: State, ms: np.ndarray, xy: np.ndarray, pred: np.ndarray):
        p = self.parent[ms]
        at = pred[np.maximum(p, 0)]
        ok = (p >= 0) & np.isfinite(st.seg[ms]) & np.isfinite(at[:, 0])
        if not ok.any():
            return np.zeros((len(ms), len(xy)))
        dist = np.sqrt(np.sum((xy[None, :, :] - at[:, None, :]) ** 2, axis=-1))
        return np.where(ok[:, None], np.abs(dist - np.nan_to_num(st.seg[ms])[:, None]), 0.0)

    def _frame_cost(self, st: State, matched: np.ndarray, cost_fn) -> float:
        alive = np.flatnonzero(st.missed < NEVER)
        total = 0.0
        for m in alive:
            k = matched[m]
            c = cost_fn(np.array([m]), np.array([k]))[0, 0] if k >= 0 else BIG
            total += c if c < BIG else self.opts.gate  # a miss costs one gate
        return total

    def _resolve(self, st, frames, i, pred, cost_fn, matched):
        """Where swapping two markers' detections costs less than ``ambiguity`` px more,
        keep the way that also explains the next ``lookahead`` frames better."""
        opts = self.opts
        if opts.lookahead <= 0 or i + 1 >= len(frames):
            return matched
        ms = np.flatnonzero((matched >= 0) & ~self._fixed)
        if len(ms) < 2:
            return matched
        ks = matched[ms]
        c = cost_fn(ms, ks)  # c[a, b]: marker ms[a] given marker ms[b]'s detection
        own = np.diag(c)
        extra = c + c.T - own[:, None] - own[None, :]
        np.fill_diagonal(extra, np.inf)
        extra[(c >= BIG) | (c.T >= BIG)] = np.inf
        a, b = np.unravel_index(np.argmin(extra), extra.shape)
        if not extra[a, b] < opts.ambiguity:
            return matched
        swapped = matched.copy()
        swapped[ms[a]], swapped[ms[b]] = matched[ms[b]], matched[ms[a]]
        best, best_cost = matched, np.inf
        for hyp in (matched, swapped):
            trial = st.copy()
            total = self._frame_cost(trial, hyp, cost_fn)
            self._update(trial, frames[i], hyp, pred, None, None)
            for g in frames[i + 1 : i + 1 + opts.lookahead]:
                p2, cf2, m2 = self._assign(trial, g)
                total += self._frame_cost(trial, m2, cf2)
                self._update(trial, g, m2, p2, None, None)
            if total < best_cost:
                best, best_cost = hyp, total
        return best

    def _separate(self, st, frames, i, pred, matched, uv, weight):
        """Two markers that shared a blob within ``window`` frames and are now matched to
        blobs of their own: keep the pairing whose paths run smoother through the episode
        (see :mod:`posefit.video.separation`)."""
        opts = self.opts
        if opts.window <= 0:
            return matched
        recent = (i - self.shared <= opts.window) & (self.settled < self.shared)
        if not recent.any():
            return matched
        d = self.dets[frames[i]]
        merged = self._merged(st, d, matched, pred)
        own = (matched >= 0) & ~merged[np.maximum(matched, 0)] & ~self._fixed
        for m, n in zip(*np.nonzero(np.triu(recent, 1)), strict=True):
            if not (own[m] and own[n]) or self.distinct[m, n]:
                continue
            self.settled[m, n] = self.settled[n, m] = self.shared[m, n]
            swapped = matched.copy()
            swapped[m], swapped[n] = matched[n], matched[m]
            # The swap either undoes this frame's assignment (the tracker had them right so
            # far) or the tracker had had each on the other's path for a while: then their
            # states change places too.
            relabelled = st.copy()
            for v in vars(relabelled).values():
                if isinstance(v, np.ndarray):
                    v[[m, n]] = v[[n, m]]
            # Their image distances to parent and children were measured on the other path.
            self._forget_segments(relabelled, np.array([m, n]))
            keep = self._episode_cost(st, frames, i, pred, matched, m, n)
            swap = self._episode_cost(st, frames, i, pred, swapped, m, n)
            both = self._episode_cost(relabelled, frames, i, pred, swapped, m, n)
            if min(swap[0], both[0]) < keep[0]:
                matched = swapped
                if both[0] < swap[0]:
                    for k, v in vars(relabelled).items():
                        setattr(st, k, v)
                    self._relabel(frames, both[1], m, n, uv, weight)
                else:
                    self._relabel(frames, swap[1], m, n, uv, weight)
        return matched

    def _relabel(self, frames, flipped, m, n, uv, weight) -> None:
        """m and n's past positions at the pass indices ``flipped`` change places, in the
        pass's history and in the output."""
        rename = {m: n, n: m}
        for h in flipped:
            self.hist[h, [m, n]] = self.hist[h, [n, m]]
            self.partner[h, [m, n]] = [rename.get(int(v), int(v)) for v in self.partner[h, [n, m]]]
            f = frames[h]
            uv[f, [m, n]] = uv[f, [n, m]]
            weight[f, [m, n]] = weight[f, [n, m]]
            self.squashed[f, [m, n]] = self.squashed[f, [n, m]]

    def _episode_cost(self, st, frames, i, pred, hyp, m, n) -> tuple[float, np.ndarray]:
        """Mean squared acceleration of m's and n's paths (and of their distances to their
        neighbours) over the last ``window`` + ``PART_AHEAD`` frames and the next
        ``PART_AHEAD`` frames with the pairing ``hyp``; and the pass indices of the past
        frames that the smoothest paths take the other way round from the history."""
        opts = self.opts
        lo = max(i - opts.window - PART_AHEAD, 0)
        # From their first shared frame on, which of the two was which is in question, but
        # not where a user placed either of them, nor before.
        together = np.flatnonzero(self.partner[lo:i, m] == n)
        first = lo + together[0] if len(together) else self.shared[m, n]
        first = max(first, int(self.placed_at[[m, n]].max()) + 1)
        nb = [[q for q in self.nbrs[m] if q != n], [q for q in self.nbrs[n] if q != m]]
        A = max(len(nb[0]), len(nb[1]))
        times, pos, free, anchors = [], [], [], []
        index = []  # pass indices of the past samples

        def anchor(at: np.ndarray) -> np.ndarray:
            out = np.full((2, A, 2), np.nan)
            for j in (0, 1):
                out[j, : len(nb[j])] = at[nb[j]]
            return out

        for h in range(lo, i):
            p = self.hist[h, [m, n]]
            if np.isfinite(p[:, 0]).all():
                times.append(h)
                pos.append(p)
                free.append(h >= first)
                anchors.append(anchor(self.hist[h]))
                index.append(h)
        trial = st.copy()
        self._update(trial, frames[i], hyp, pred, None, None)
        for j, g in enumerate([None, *frames[i + 1 : i + 1 + PART_AHEAD]]):
            if g is not None:
                p2, _, m2 = self._assign(trial, g)
                self._update(trial, g, m2, p2, None, None)
            if (trial.missed[[m, n]] == 0).all():
                times.append(i + j)
                pos.append(trial.pos[[m, n]].copy())
                free.append(False)
                at = np.where((trial.missed == 0)[:, None], trial.pos, np.nan)
                anchors.append(anchor(at))
        cost, order = smoothest(
            np.array(times, float), np.array(pos), np.array(free, bool), np.array(anchors)
        )
        return cost, np.array(index, int)[order[: len(index)] == 1]

    def _update(self, st, f, matched, pred, uv, weight) -> None:
        opts, d, parent = self.opts, self.dets[f], self.parent
        M = st.pos.shape[0]
        merged = self._merged(st, d, matched, pred)
        seen = np.full((M, 2), np.nan)
        split = self._split(st, d, matched, merged, pred)
        for m in range(M):
            k = matched[m]
            if m in split:
                # Merged with another marker: not an observation (NaN in the output), but
                # the halves of the blob keep both markers' motion going through the crossing.
                self._observe(st, m, split[m])
                continue
            if k < 0 or merged[k]:
                st.missed[m] += 1
                continue
            a = float(d.area[k])
            # The usual area is kept through gaps (a merged blob right after one must not
            # become the reference); a size that stays off for half a second is the new one.
            partial = a * opts.merge_ratio < st.area_ref[m]
            off = partial or a > opts.merge_ratio * st.area_ref[m]
            st.small_run[m] = st.small_run[m] + 1 if off else 0
            if st.small_run[m] > 15:
                partial, st.small_run[m], st.area_ref[m] = False, 0, a
            if not off:
                fresh = np.isnan(st.area_ref[m])
                st.area_ref[m] = a if fresh else 0.8 * st.area_ref[m] + 0.2 * a
            if st.missed[m] == 0:
                err2 = float(np.sum((d.xy[k] - pred[m]) ** 2))
                st.innov[m] = 0.8 * st.innov[m] + 0.2 * err2
            else:  # found again: its velocity is a guess, so its gate opens wide again
                st.innov[m] = (opts.gate / GATE_SIGMAS) ** 2
            if st.missed[m] < NEVER and np.isfinite(st.pos[m, 0]):
                gap = st.missed[m] + 1
                st.vel[m] = (d.xy[k] - st.pos[m]) / gap if gap <= opts.max_coast + 1 else 0.0
                st.moving[m] = st.sighted[m] and gap <= opts.max_coast + 1
                if self._guessed[m] and matched[parent[m]] >= 0:
                    # found far from its prediction, it moves fast: the mean over its gap
                    # overshoots a limb at the end of its swing (a knee seen from the front,
                    # lost again 35 px off), its parent's misses a limb swinging on (a
                    # wrist circling its elbow); halfway between misses by less
                    st.vel[m] = 0.5 * (st.vel[m] + st.vel[parent[m]])
            st.pos[m] = d.xy[k]
            st.missed[m] = 0
            st.sighted[m] = True
            # A blob much less round than the marker's own is its disc run into another's or
            # cut by an edge: its centre is off by pixels (side-on, the far hip behind the
            # near one). It keeps the marker and the identity repair going, but is marked
            # ``squashed``: not an observation in the tracks.
            r = float(d.roundness[k])
            squashed = r < ROUND_DROP * st.round_ref[m]
            if not (squashed or off):
                st.round_ref[m] = 0.8 * st.round_ref[m] + 0.2 * r
            if partial:
                continue
            seen[m] = d.xy[k]
            if uv is not None:
                uv[f, m] = d.xy[k]
                weight[f, m] = max(float(d.quality[k]), 1e-3)
                self.squashed[f, m] = squashed
        if uv is not None:  # the real pass, not a trial: keep the history
            self._count_spots(f, matched, merged)
            i = self._i
            now = st.missed == 0
            self.hist[i, now] = st.pos[now]
            for m, n in self._sharing:
                self.shared[m, n] = self.shared[n, m] = i
            ks = list(split)
            for m, n in zip(ks[::2], ks[1::2], strict=True):
                self.partner[i, m], self.partner[i, n] = n, m
        ok = (parent >= 0) & np.isfinite(seen[:, 0])
        ok &= np.isfinite(seen[np.maximum(parent, 0), 0])
        st.seg[ok] = np.linalg.norm(seen[ok] - seen[parent[ok]], axis=-1)
        st.rel[np.isfinite(seen[:, 0])] = np.nan
        st.rel[ok] = seen[ok] - seen[parent[ok]]
        per_m = st.seg[ok] / self.length[ok]
        st.longest[ok] = np.fmax(st.longest[ok], per_m)
        st.reach = _ranked(st.longest, len(self.parent) - 1)

    def _observe(self, st: State, m: int, xy: np.ndarray) -> None:
        gap = st.missed[m] + 1
        if gap <= self.opts.max_coast + 1:
            st.vel[m] = (xy - st.pos[m]) / gap
            st.moving[m] = st.sighted[m]
        st.sighted[m] = True
        st.pos[m] = xy
        st.missed[m] = 0

    def _split(self, st, d, matched, merged, pred) -> dict[int, np.ndarray]:
        """Positions for pairs of markers sharing a merged blob: the blob seen as two discs
        of the markers' usual size along its major axis, given to the two by prediction."""
        out: dict[int, np.ndarray] = {}
        if d.spread is None:
            return out
        unmatched = [n for n in np.flatnonzero(matched < 0) if np.isfinite(pred[n, 0])]
        for m in np.flatnonzero(matched >= 0):
            k = matched[m]
            if not merged[k] or not unmatched or not np.isfinite(st.area_ref[m]):
                continue
            dist = [float(np.linalg.norm(pred[n] - d.xy[k])) for n in unmatched]
            n = unmatched[int(np.argmin(dist))]
            xx, xy, yy = d.spread[k]
            common = np.sqrt(((xx - yy) / 2) ** 2 + xy**2)
            lmax = (xx + yy) / 2 + common
            axis = np.array([xy, lmax - xx]) if abs(xy) > 1e-12 else np.array([1.0, 0.0])
            if xx < yy and abs(xy) <= 1e-12:
                axis = np.array([0.0, 1.0])
            axis /= np.linalg.norm(axis)
            # Two discs of area A: variance along the axis r²/4 + (s/2)², r² = A/π.
            r2 = st.area_ref[m] / np.pi
            half = np.sqrt(max(lmax - r2 / 4, 0.0))
            p1, p2 = d.xy[k] + half * axis, d.xy[k] - half * axis
            keep = np.linalg.norm(pred[m] - p1) + np.linalg.norm(pred[n] - p2)
            flip = np.linalg.norm(pred[m] - p2) + np.linalg.norm(pred[n] - p1)
            out[m], out[n] = (p1, p2) if keep <= flip else (p2, p1)
            unmatched.remove(n)
        return out

    def _merged(self, st: State, d: Detections, matched: np.ndarray, pred: np.ndarray):
        """(N,) bool: detections that are two markers' blobs run together: ``merge_ratio``
        times the usual area with the prediction of a marker not found elsewhere nearby."""
        out = np.zeros(len(d), bool)
        self._sharing: list[tuple[int, int]] = []  # (m, n): n may be inside m's blob
        unmatched = np.flatnonzero((matched < 0) & np.isfinite(pred[:, 0]))
        for m in np.flatnonzero(matched >= 0):
            k = matched[m]
            if not (d.area[k] > self.opts.merge_ratio * st.area_ref[m]):
                continue
            # Some marker not found elsewhere could be inside: the prediction of a marker
            # coasting through a crossing is rough, hence the full gate.
            reach = np.sqrt(d.area[k] / np.pi) + self.opts.gate
            dist = np.linalg.norm(pred[unmatched] - d.xy[k], axis=-1)
            out[k] = bool(np.any(dist < reach))
            if out[k]:
                self._sharing.append((int(m), int(unmatched[np.argmin(dist)])))
            else:
                out[k] = self._on_spot(m, d, k)
        return out

    def _on_spot(self, m: int, d: Detections, k: int) -> bool:
        """Whether detection k, larger than marker m's usual blob, is m run into the blob of
        a spot that is not m's (:meth:`_may_take`) and has no blob of its own this frame:
        its centre is then off by pixels toward the spot (a ball passing a disc on the wall:
        8-10 px)."""
        if not self.n_spots:
            return False
        spot = self._spot
        empty = np.setdiff1d(np.arange(self.n_spots), spot[spot >= 0])
        if not len(empty):
            return False
        near = np.linalg.norm(self.spot_xy[empty] - d.xy[k], axis=-1) < np.sqrt(d.area[k] / np.pi)
        return bool((near & ~self._may_take([m], empty)[0]).any())


def _ranked(per_m: np.ndarray, segments: int) -> float:
    """The ``REACH_RANK``-th largest finite value of ``per_m`` (px per metre), for a
    skeleton of fewer ``segments`` than ``2 * REACH_RANK`` the one half of them down; the
    smallest where there are fewer values, NaN where there is none."""
    rank = max(min(REACH_RANK, (segments + 1) // 2), 1)
    ranked = np.sort(per_m[np.isfinite(per_m)])[::-1]
    return float(ranked[min(rank, len(ranked)) - 1]) if len(ranked) else np.nan
