"""Where a hint would help most: the frames to check in the video, one per segment and stretch.

A segment's depth sign cannot be read from the image near the image plane, and the fit
carries it through time from hints, joint limits and its plane-passing decisions. The one
thing a user can tell at a glance is which way a segment points where it is clearly out of
the image plane. So posefit names, for every segment and every ``every`` frames, the frame
where the fit has that segment most tilted (|ΔZ| / L, which the image gives without the
sign), together with the fit's reading there; and, from the fit's sign report, for every
run of frames whose sign was carried across a plane passing judged on weak evidence, the
frame where it is most tilted in that run. A user checks those frames, corrects the wrong
readings and gives them back as ``[[hints]]``; a hint where the segment is clearly tilted
pins its sign for the whole stretch around it.

Measured on ``bench/windows.py``'s CMU windows (side orthographic, σ 1 px, the truth
answering, a request skipped where the true segment is within 0.2 L of the plane): see
README.md, "Measured", and docs/measured.md, "Hint requests answered".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .camera import backproject_pinhole
from .model import Config, Hint, Poses, Result, Skeleton
from .skeleton import segment_name, segment_vectors
from .solvers.fit import GAP_FRAMES
from .solvers.hints import hint_rows, uninformative_hints

EVERY = 150  # frames: one request per segment per this many frames (5 s at 30 fps)
MIN_TILT = 0.25  # |ΔZ| / L below which a user cannot tell the way a segment points (~15°)
# a run whose sign rests on a plane passing decided by this or less (the events' chi²
# units, the default flip_cost: the prior alone, the data saying nothing) is asked about
# too; shorter runs are not
WEAK_EVIDENCE = 3.0
MIN_WEAK_RUN = 5  # frames
# a passing whose hypotheses the cosines themselves tell apart by less than this (the
# events' chi² units, without the prior and flip_cost) was judged by the prior: either side
# is asked about, crossing or not (an arm touching the image plane at rest, judged crossed
# on the prior's margin of 4.8 with data margins of 0.0-1.4; bench/probe.py's hint loop:
# the arm 91 -> 0.8 mm noise-free, the side-on pendulum at 15 fps 365 -> 8.8, through a
# pinhole at 3 m 211 -> 6.0, no row worse; 1.0 caught fewer, 2.5 asked more for the same)
DATA_WEAK = 1.5


@dataclass(frozen=True)
class HintRequest:
    """At ``frame``, the segment ``parent``-``child`` is ``tilt`` of its length out of the image
    plane in the fit (|ΔZ| / L, 0..1), which reads it as pointing ``depth``. ``weak``: asked
    because the run holding the frame got its sign across a plane passing the data did not
    decide (else: one request per segment and stretch of frames, the plainest there);
    :meth:`hint` is the :class:`posefit.Hint` that states the fit's reading."""

    frame: int
    parent: str
    child: str
    depth: Literal["toward", "away"]
    tilt: float
    weak: bool = False  # asked for a run whose sign rests on a weakly judged plane passing

    def hint(self) -> Hint:
        return Hint(self.frame, self.child, self.depth)


def hint_requests(
    poses: Poses,
    skeleton: Skeleton,
    hints: tuple[Hint, ...] = (),
    *,
    every: int = EVERY,
    min_tilt: float = MIN_TILT,
    runs: dict | None = None,
    usable: np.ndarray | None = None,
) -> list[HintRequest]:
    """Frames to check, per segment and per ``every`` consecutive result frames: the frame
    where the segment is most tilted out of the image plane in ``poses`` (the fit's result,
    (F, M, 3) m, camera axes), if that tilt is at least ``min_tilt``. A stretch already
    holding a hint for the segment at a frame where it is tilted at least half as much is
    skipped: that hint already pins it. With ``runs`` (the fit's sign report,
    ``Result.info["signs"]``), also the most tilted frame of every run of ``MIN_WEAK_RUN``
    frames or more that holds no hint and starts at a plane passing judged on
    ``WEAK_EVIDENCE`` or less (exactly that: the prior alone), and of the runs either side
    of a passing judged across ``GAP_FRAMES`` unseen frames or more or on a data margin
    below ``DATA_WEAK`` (``weak``), unless a hint or request already stands in it at a
    frame tilted half as much. ``usable`` (F, K) bool: the frames where a hint could choose the
    segment's reading (a pinhole's two readings on either side of the parent; all where
    None); no request names another. Sorted by frame, then by skeleton order."""
    if every < 1:
        raise ValueError("every must be >= 1 frame")
    v = segment_vectors(skeleton, poses.xyz)  # (F, K, 3)
    with np.errstate(invalid="ignore"):
        tilt = np.abs(v[..., 2]) / np.linalg.norm(v, axis=-1)
    tilt = np.nan_to_num(tilt, nan=-1.0)
    if usable is not None:
        tilt = np.where(usable, tilt, -1.0)
    row = {int(f): i for i, f in enumerate(poses.frames)}
    hinted = {(i, h.child) for h in hints for i in hint_rows(h, poses.frames)}
    out = []
    for k, seg in enumerate(skeleton.segments):
        mine = [i for i, child in hinted if child == seg.child]
        for a in range(0, len(poses.frames), every):
            b = min(a + every, len(poses.frames))
            i = a + int(np.argmax(tilt[a:b, k]))
            if tilt[i, k] < min_tilt:
                continue
            if any(a <= j < b and tilt[j, k] >= 0.5 * tilt[i, k] for j in mine):
                continue
            depth = "toward" if v[i, k, 2] < 0 else "away"
            out.append(
                HintRequest(int(poses.frames[i]), seg.parent, seg.child, depth, float(tilt[i, k]))
            )
        report = (runs or {}).get(segment_name(seg), {})
        weak = [
            (row[run["first"]], row[run["last"]] + 1)
            for run in report.get("runs", [])
            if run["by"] != "hint" and run["evidence"] <= WEAK_EVIDENCE + 1e-9
            and run["first"] in row and run["last"] in row
        ]  # fmt: skip
        # either side of a passing judged where the segment was unseen, or that the data
        # hardly told apart: the prior alone judged it, crossing or not, whatever its margin
        # (a hint on one side pins that one)
        cuts = [row[p["frame"]] for p in report.get("passings", []) if p["frame"] in row]
        bounds = [0, *cuts, len(poses.frames)]
        for p in report.get("passings", []):
            blind = p["unseen"] >= GAP_FRAMES or p.get("data_margin", np.inf) < DATA_WEAK
            if blind and p["frame"] in row:
                j = bounds.index(row[p["frame"]])
                weak += [(bounds[j - 1], bounds[j]), (bounds[j], bounds[j + 1])]
        for a, b in weak:
            if b - a < MIN_WEAK_RUN:
                continue
            i = a + int(np.argmax(tilt[a:b, k]))
            if tilt[i, k] < min_tilt:
                continue
            asked = mine + [row[r.frame] for r in out if r.child == seg.child]
            if any(a <= j < b and tilt[j, k] >= 0.5 * tilt[i, k] for j in asked):
                continue
            depth = "toward" if v[i, k, 2] < 0 else "away"
            out.append(
                HintRequest(
                    int(poses.frames[i]), seg.parent, seg.child, depth, float(tilt[i, k]), True
                )
            )
    return sorted(out, key=lambda r: (r.frame, skeleton.markers.index(r.child)))


def result_hint_requests(result: Result, config: Config) -> list[HintRequest]:
    """:func:`hint_requests` of a solve's ``result`` under ``config`` (its hints, and the
    fit's sign report where there is one); through a pinhole only at frames where a hint
    can choose (:func:`usable_frames`)."""
    return hint_requests(
        result.poses, config.skeleton, config.hints, runs=result.info.get("signs"),
        usable=usable_frames(result, config),
    )  # fmt: skip


def usable_frames(result: Result, config: Config) -> np.ndarray | None:
    """(F, K) bool: where a hint on the segment could choose between its two readings in the
    fit (:func:`posefit.solvers.hints.uninformative_hints`, at the fit's own pixels and
    poses); None for an orthographic camera, where any hint can. Through a pinhole near the
    subject a segment in the image plane off the axis reads either in the plane or tilted
    toward the camera: "toward" holds for both, and the fit drops such a hint, so asking
    for it wasted the user's look (a side-on pendulum at 3 m: 4 requests, all dropped)."""
    if config.camera.model != "pinhole" or result.root_depth is None:
        return None
    sk = config.skeleton
    uv = result.uv_fit
    root = backproject_pinhole(uv[:, 0], np.asarray(result.root_depth, float), config.camera)
    points = result.poses.xyz + root[:, None, :]
    seen = np.isfinite(uv[..., 0])
    F, K = uv.shape[0], len(sk.segments)
    usable = np.zeros((F, K), dtype=bool)
    for k in range(K):
        dz = points[:, k + 1, 2] - points[:, sk.parents[k], 2]
        rows = np.flatnonzero(np.isfinite(dz) & seen[:, k + 1])
        asked = [(int(i), k, 1 if dz[i] < 0 else -1) for i in rows]
        why = uninformative_hints(asked, uv, seen, points, sk, config.camera)
        usable[rows, k] = [not w for w in why]
    return usable
