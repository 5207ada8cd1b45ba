"""The fit's hints: their frame indices, which ones a pinhole reading can use, and the
warnings about them.

A hint gives the depth order in camera Z: the child nearer the camera plane than its
parent, or farther. Through a pinhole the two readings of a segment are the nearer and the
farther point at which its child's pixel ray meets the sphere of the segment's length
around the parent. Along the ray the nearer point also has the smaller camera Z, so a hint
usually picks one of them. Off the optical axis, for a segment nearly perpendicular to its
ray, both points can lie on the hint's side of the parent. Then the hint cannot choose
between them, and reading it as "the nearer point" is a coin toss that a hint enforces
over the whole run (measured in README, the fit's stage 2). Where the ray misses the
sphere (the segment looks at least its length long: it lies across its ray) the two
readings are one point, whose camera Z beside the parent's comes from where the segment is
in the image, not from the side it leaves that plane to; such a hint cannot choose either.
And the parent's own place comes from its segment's sign in a first pass: a hint that
chooses only with the parent there, not at the other point of the parent's ray, is not
used.
"""

from __future__ import annotations

import numpy as np

from ..config import hints_without_data
from ..model import Camera, Config, Skeleton
from .init import ray_sphere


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
    config: Config, frames: np.ndarray, skeleton: Skeleton
) -> tuple[list[tuple[int, int, int]], list[str]]:
    """The config's hints as (frame index, segment, sign +1 toward) on ``frames`` (the frame
    numbers with data), and warnings for those at frames without data."""
    index = {int(f): i for i, f in enumerate(frames)}
    out = [
        (index[h.frame], skeleton.segment_of(h.child), 1 if h.depth == "toward" else -1)
        for h in config.hints
        if h.frame in index
    ]
    return out, hints_without_data(config, frames)


def weak_hint_warnings(
    hints: list[tuple[int, int, int]],
    mag: np.ndarray,
    tau: np.ndarray,
    frames: np.ndarray,
    skeleton: Skeleton,
) -> list[str]:
    """Warnings for hints at frames where their segment lies within the plane band: there
    the image hardly tells toward from away (and, with a pinhole camera off the axis, both
    mirror points can be nearer than the parent), so a hint may mislead the whole run."""
    out = []
    for i, k, _ in hints:
        if mag[i, k] < tau[k]:
            seg = skeleton.segments[k]
            out.append(
                f"hint at frame {int(frames[i])} ({seg.child}): {seg.parent}-{seg.child} is "
                f"nearly in the image plane there (tilt about {mag[i, k]:.2f} of its length): "
                "a hint where it is clearly tilted is safer"
            )
    return out


def vague_hint_warning(
    hint: tuple[int, int, int], skeleton: Skeleton, frames: np.ndarray, why: str = "both"
) -> str:
    """The warning for a hint :func:`uninformative_hints` leaves out, for its reason
    ``why``."""
    i, k, sign = hint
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
    return (
        f"hint at frame {int(frames[i])} ({seg.child}): through the pinhole {reading}, so it "
        "is not used; give one where the segment is clearly tilted (posefit solve "
        "--suggest-hints lists such frames)"
    )
