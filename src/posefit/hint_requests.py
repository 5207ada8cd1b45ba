"""Where a hint would help most: the frames to check in the video, one per segment and stretch.

A segment's depth sign cannot be read from the image near the image plane, and the fit
carries it through time from hints, joint limits and its plane-passing decisions. The one
thing a user can tell at a glance is which way a segment points where it is clearly out of
the image plane. So posefit names, for every segment and every ``every`` frames, the frame
where the fit has that segment most tilted (|ΔZ| / L, which the image gives without the
sign), together with the fit's reading there. A user checks those frames, corrects the
wrong readings and gives them back as ``[[hints]]``; a hint where the segment is clearly
tilted pins its sign for the whole stretch around it.

Measured on ``bench/windows.py``'s CMU windows (side orthographic, σ 1 px, the truth
answering, a request skipped where the true segment is within 0.2 L of the plane): see
README, "Hints where the fit asks".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .model import Hint, Poses, Skeleton
from .skeleton import segment_vectors

EVERY = 150  # frames: one request per segment per this many frames (5 s at 30 fps)
MIN_TILT = 0.25  # |ΔZ| / L below which a user cannot tell the way a segment points (~15°)


@dataclass(frozen=True)
class HintRequest:
    """At ``frame``, the segment ``parent``-``child`` is ``tilt`` of its length out of the image
    plane in the fit (|ΔZ| / L, 0..1), which reads it as pointing ``depth``."""

    frame: int
    parent: str
    child: str
    depth: Literal["toward", "away"]
    tilt: float

    def hint(self) -> Hint:
        return Hint(self.frame, self.child, self.depth)


def hint_requests(
    poses: Poses,
    skeleton: Skeleton,
    hints: tuple[Hint, ...] = (),
    *,
    every: int = EVERY,
    min_tilt: float = MIN_TILT,
) -> list[HintRequest]:
    """Frames to check, per segment and per ``every`` consecutive result frames: the frame
    where the segment is most tilted out of the image plane in ``poses`` (the fit's result,
    (F, M, 3) m, camera axes), if that tilt is at least ``min_tilt``. A stretch already
    holding a hint for the segment at a frame where it is tilted at least half as much is
    skipped: that hint already pins it. Sorted by frame, then by skeleton order."""
    if every < 1:
        raise ValueError("every must be >= 1 frame")
    v = segment_vectors(skeleton, poses.xyz)  # (F, K, 3)
    with np.errstate(invalid="ignore"):
        tilt = np.abs(v[..., 2]) / np.linalg.norm(v, axis=-1)
    tilt = np.nan_to_num(tilt, nan=-1.0)
    row = {int(f): i for i, f in enumerate(poses.frames)}
    hinted = {(row[h.frame], h.child) for h in hints if h.frame in row}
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
    return sorted(out, key=lambda r: (r.frame, skeleton.markers.index(r.child)))
