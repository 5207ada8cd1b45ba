"""The fit's hints: their frame indices, which ones a pinhole reading can use, and the
warnings about them.

A hint gives the depth order in camera Z: the child nearer the camera plane than its
parent, or farther. Through a pinhole the two readings of a segment are the nearer and the
farther point at which its child's pixel ray meets the sphere of the segment's length
around the parent. Along the ray the nearer point also has the smaller camera Z, so a hint
usually picks one of them. Off the optical axis, for a segment nearly perpendicular to its
ray, both points can lie on the hint's side of the parent. Then the hint cannot choose
between them, and reading it as "the nearer point" is a coin toss that a hint enforces
over the whole run (measured in docs/method.md, stage 2). Where the ray misses the
sphere (the segment looks at least its length long: it lies across its ray) the two
readings are one point, whose camera Z beside the parent's comes from where the segment is
in the image, not from the side it leaves that plane to; such a hint cannot choose either.
And the parent's own place comes from its segment's sign in a first pass: a hint that
chooses only with the parent there, not at the other point of the parent's ray, is not
used.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..config import hints_without_data
from ..model import Camera, Config, Hint, Skeleton
from .init import ray_sphere

RULE_FLAT = 0.05  # |z| / L below which a segment lies in the image plane as a scale rule has it


def uninformative_hints(
    hints: list[tuple[int, int, int]],
    uv: np.ndarray,
    seen: np.ndarray,
    points: np.ndarray,
    skeleton: Skeleton,
    camera: Camera,
) -> list[str]:
    """Per hint ``(frame index, segment, sign)`` (sign +1: toward), why it cannot choose
    between the two readings of its segment at its frame: ``"both"`` where both satisfy it,
    ``"one"`` where the child's ray misses the segment's sphere (one reading) and that
    reading satisfies it, ``"parent"`` where it could not choose with the parent at the
    other point of its own ray, ``""`` where it can choose. ``uv`` (F, M, 2) px undistorted
    tracks, ``seen`` (F, M), ``points`` (F, M, 3) m the markers in camera axes from a first
    reconstruction (the parent's position is taken from there). A hint whose child is unseen
    there counts as able to choose.

    The ray missing the sphere counts (the CMU walk seen side-on at 5 m, frame-0 hints: a
    shoulder across its ray at frame 0, its hint "toward" from the pixel's place alone, set
    the following 35 frames nearer where they were farther; `bench/windows.py`'s pinhole
    windows 67.4 -> 63.2 mm mean, 131_02's row of `bench/accuracy.py` 54.5 -> 34.7). A
    one-point reading against the hint keeps it (the windows 63.2 -> 60.1 mm; all of them
    left out, σ 2: 70.4 against 67.4). Judged at both places of the parent, the windows
    60.1 -> 57.4 mm (noise-free 51.3 -> 46.6, σ 2 67.4 -> 62.0): a knee the first pass had
    mirrored made a frame-0 "toward" choose an ankle 0.55 L nearer where the truth is 0.1 L
    farther."""
    out = []
    for i, k, sign in hints:
        child, parent = k + 1, int(skeleton.parents[k])
        P = points[i, parent]
        if not seen[i, child] or not np.isfinite(P).all():
            out.append("")
            continue
        why = _cannot_choose(uv[i, child], P, skeleton.lengths[k], camera, sign)
        if not why and parent > 0 and seen[i, parent]:
            # the parent's place comes from its own segment's first-pass sign: at the other
            # point of its ray the hint must choose too
            other = _other_reading(uv[i, parent], P, points[i], parent, skeleton, camera)
            if other is not None and _cannot_choose(
                uv[i, child], other, skeleton.lengths[k], camera, sign
            ):
                why = "parent"
        out.append(why)
    return out


def _cannot_choose(
    uv_child: np.ndarray, P: np.ndarray, length: float, camera: Camera, sign: int
) -> str:
    """Why a hint (``sign`` +1: toward) cannot choose between the two points of the child's
    ray at ``length`` from the parent at ``P`` (m): "both", "one" or "" (it can)."""
    _, near, far = ray_sphere(uv_child, P, length, camera)
    if near == far:
        # one point: if it satisfies the hint the hint cannot choose; if not, only the
        # reading on the hint's side can (the ray missed by noise or a short length)
        agrees = bool(near < P[2]) if sign > 0 else bool(near > P[2])
        return "one" if agrees else ""
    # the readings' camera Z are near and far (the ray at depth 1 is q)
    both = bool(far < P[2]) if sign > 0 else bool(near > P[2])
    return "both" if both else ""


def _other_reading(uv_parent, P, points, parent: int, skeleton: Skeleton, camera: Camera):
    """(3,) m: the other point of the parent's pixel ray at its segment's length from the
    grandparent (``points`` (M, 3) m, the first pass), or None where there is one point."""
    kp = parent - 1
    G = points[skeleton.parents[kp]]
    if not np.isfinite(G).all():
        return None
    q, near, far = ray_sphere(uv_parent, G, skeleton.lengths[kp], camera)
    if near == far:
        return None
    return q * (far if abs(near - P[2]) < abs(far - P[2]) else near)


def hint_indices(
    config: Config, frames: np.ndarray, skeleton: Skeleton, read: np.ndarray | None = None
) -> tuple[list[tuple[int, int, int]], list[int], list[str]]:
    """The config's hints as (frame index, segment, sign +1 toward) on ``frames`` (the frame
    numbers with data, increasing): one entry per frame with data that a hint covers (a hint
    over ``frames = [first, last]`` gives one per such frame, a frame two hints name gives
    one); with ``origin``, per entry the index of its hint in ``config.hints``, and warnings
    for hints at frames without data (``read``: the tracks' frame numbers, of which
    ``frames`` are those solved)."""
    frames = np.asarray(frames)
    out, origin, taken = [], [], set()
    for j, h in enumerate(config.hints):
        k = skeleton.segment_of(h.child)
        sign = 1 if h.depth == "toward" else -1
        for i in hint_rows(h, frames):
            if (i, k) not in taken:
                taken.add((i, k))
                out.append((int(i), k, sign))
                origin.append(j)
    return out, origin, hints_without_data(config, frames, read)


def hint_rows(hint: Hint, frames: np.ndarray) -> range:
    """The indices into ``frames`` (frame numbers, increasing) of the frames ``hint``
    covers: its one frame, or every frame of its stretch that has data."""
    lo = int(np.searchsorted(frames, hint.frame))
    hi = int(np.searchsorted(frames, hint.end, side="right"))
    return range(lo, hi)


def frame_list(frames: Sequence[int], most: int = 6) -> str:
    """Frame numbers as a short text: runs of consecutive ones as ``a..b``, at most
    ``most`` pieces (then how many more frames)."""
    pieces: list[list[int]] = []
    for f in sorted(set(int(v) for v in frames)):
        if pieces and f == pieces[-1][1] + 1:
            pieces[-1][1] = f
        else:
            pieces.append([f, f])
    text = [str(a) if a == b else f"{a}..{b}" for a, b in pieces[:most]]
    rest = sum(b - a + 1 for a, b in pieces[most:])
    return ", ".join(text) + (f" and {rest} more" if rest else "")


def weak_hint_warnings(
    hints: list[tuple[int, int, int]],
    origin: list[int],
    config: Config,
    mag: np.ndarray,
    tau: np.ndarray,
    frames: np.ndarray,
    observed: np.ndarray | None = None,
) -> list[str]:
    """Warnings for hints at frames where their segment lies within the plane band: there
    the image hardly tells toward from away (and, with a pinhole camera off the axis, both
    mirror points can be nearer than the parent), so a hint may mislead the whole run. One
    line for all one-frame hints, each segment's frames named; a hint over a stretch only where
    the segment lies in the band in every frame of it (a stretch stating the kind of motion
    has its near-plane frames, where the sign hardly matters, and its tilted ones).
    ``observed`` (n, K): both of the segment's markers seen; hints where not are skipped."""
    skeleton = config.skeleton
    near_single: dict[int, list[int]] = {}
    span_rows: dict[int, list[tuple[int, bool]]] = {}  # hint -> (row, in the band) per frame
    for (i, k, _), j in zip(hints, origin, strict=True):
        if observed is not None and not observed[i, k]:
            continue  # its |z| is a filled-in guess's, not a reading (a marker never seen)
        inside = bool(mag[i, k] < tau[k])
        if config.hints[j].last is None:
            if inside:
                near_single.setdefault(k, []).append(i)
        else:
            span_rows.setdefault(j, []).append((i, inside))
    out = []
    items, flat = [], []
    for k, rows in near_single.items():
        seg = skeleton.segments[k]
        if len(rows) == 1:
            where = f"frame {int(frames[rows[0]])} {seg.parent}-{seg.child}"
            tilt = f"tilt {mag[rows[0], k]:.2f}"
        else:
            where = f"{len(rows)} frames ({frame_list(frames[rows])}) {seg.parent}-{seg.child}"
            tilt = f"tilt at most {mag[rows, k].max():.2f}"
        items.append(f"{where} ({tilt} of its length, within its band of {tau[k]:.2f})")
        if config.scale.source != "given" and mag[rows, k].min() < RULE_FLAT:
            flat.append(seg.child)
    if items:
        # one line for them all: frame-0 hints on body17 gave a dozen lines, one a segment
        text = (
            f"hint(s) where the segment is nearly in the image plane for the tracks' noise, "
            f"where the image hardly tells toward from away: {'; '.join(items)}. A hint "
            "where the segment is tilted beyond its band is safer (or, if it keeps to that "
            "side of the plane, frames = [first, last] for the stretch)"
        )
        if flat:
            # a scale the rule set lays its segment in the plane: a pendulum seen from above,
            # 62 deg out of it, read "tilt 0.00" at its widest frame, the hint blamed
            source = config.scale.source
            what = "root depth" if config.camera.model == "pinhole" else "scale"
            text += (
                f"; if {', '.join(flat)} {'is' if len(flat) == 1 else 'are'} clearly tilted "
                f"there in the video, the {what} is "
                f'wrong instead: [scale] source = "{source}" takes a segment to lie in the '
                f"image plane, so give [camera] {'root_depth' if what == 'root depth' else 'scale'}"
            )
        out.append(text)
    for j, rows_inside in span_rows.items():
        if all(inside for _, inside in rows_inside):
            h = config.hints[j]
            k = skeleton.segment_of(h.child)
            seg = skeleton.segments[k]
            rows = [i for i, _ in rows_inside]
            out.append(
                f"hint at {h.describe()} ({h.child}): {seg.parent}-{seg.child} is nearly in "
                f"the image plane in every frame of it for the tracks' noise (tilt at most "
                f"{mag[rows, k].max():.2f} of its length, within its plane band of "
                f"{tau[k]:.2f}): a hint where it is tilted beyond that is safer"
            )
    return out


def vague_hint_warnings(
    hints: list[tuple[int, int, int]],
    origin: list[int],
    vague: list[str],
    config: Config,
    frames: np.ndarray,
) -> list[str]:
    """Warnings for the hints :func:`uninformative_hints` leaves out (``vague``: its reasons,
    per entry of ``hints``): one line per segment and reason for one-frame hints; a hint
    over a stretch of frames only where none of its frames is used (a stretch loses its
    frames where a hint cannot choose, and keeps the others)."""
    skeleton = config.skeleton
    single: dict[tuple[int, int, str], list[int]] = {}
    span: dict[int, list[str]] = {}
    for (i, k, sign), j, why in zip(hints, origin, vague, strict=True):
        if config.hints[j].last is None:
            if why:
                single.setdefault((k, sign, why), []).append(i)
        else:
            span.setdefault(j, []).append(why)
    out = []
    for (k, sign, why), rows in single.items():
        child = skeleton.segments[k].child
        if len(rows) == 1:
            where = f"hint at frame {int(frames[rows[0]])} ({child})"
        else:
            where = f"hints at {len(rows)} frames ({child}: {frame_list(frames[rows])})"
        out.append(_vague_text(where, k, sign, why, skeleton, len(rows) > 1))
    for j, whys in span.items():
        if all(whys):
            h = config.hints[j]
            k = skeleton.segment_of(h.child)
            sign = 1 if h.depth == "toward" else -1
            where = f"hint at {h.describe()} ({h.child})"
            out.append(_vague_text(where, k, sign, whys[0], skeleton, False))
    return out


def _vague_text(where: str, k: int, sign: int, why: str, skeleton: Skeleton, many: bool) -> str:
    seg = skeleton.segments[k]
    side = "nearer the camera than" if sign > 0 else "farther from the camera than"
    if why == "one":
        reading = (
            f"{seg.parent}-{seg.child} looks at least its length long there (it lies across "
            "its pixel's ray): its one reading tells nothing of the side it turns to"
        )
    elif why == "parent":
        above = skeleton.segments[skeleton.segment_of(seg.parent)]
        reading = (
            f"the hint chooses between the readings of {seg.parent}-{seg.child} there only "
            f"with {above.parent}-{above.child} pointing the way the first pass has it"
        )
    else:
        reading = (
            f"both readings of {seg.parent}-{seg.child} there put {seg.child} {side} "
            f"{seg.parent}: the hint cannot choose between them"
        )
    verb = "they are" if many else "it is"
    return (
        f"{where}: through the pinhole {reading}, so {verb} not used; give one "
        "where the segment is clearly tilted (posefit solve --suggest-hints lists such frames)"
    )
