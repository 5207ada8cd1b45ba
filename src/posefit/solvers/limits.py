"""Joint limits from the config's ``[[limits]]`` tables, and their cost on candidate poses.

A limit is a hinge: the joint bends one way, like a knee or an elbow seen against a body axis.
With ``d_in`` the direction of the segment into ``joint``, ``d_out`` of the segment from
``joint`` to ``child`` and ``a`` a reference axis, the hinge asks

    sign * (d_in x d_out) . a >= 0,

so the bend normal points along ``+a`` (``sign = "positive"``) or ``-a``. ``axis`` is either
two markers ``[from, to]`` (e.g. the left and right hips: the axis is then a direction of the
body, and the test is what the mirror image of a pose violates) or three numbers, a fixed
direction in camera axes. A depth reflection flips every triple product (a reflection has
determinant -1), so a hinge decides between a pose and its mirror image.

A hinge with ``cone`` (degrees, below 90) also asks that the bend's axis lie within that
angle of ``a``:

    sign * (d_in x d_out) . a_hat >= |d_in x d_out| cos(cone).

Mirroring the thigh alone turns a bent knee's bend sideways, its axis across the hips' line:
the triple product is then about 0 and the plain hinge holds at no cost (the CMU walks seen
from the front and at 60 deg: a swinging thigh mirrored for 30-60 frames, the knee bent by
35 deg sideways), where the cone refuses it. On the CMU walks a knee's bend axis stays within 40 deg
of the hips' line (98 % of frames within 37); an elbow's turns with the upper arm (up to
90 deg from the shoulders' line), so an elbow keeps the plain hinge. Example::

    [[limits]]
    joint = "right_knee"
    child = "right_ankle"            # optional when the joint has one child
    axis = ["left_hip", "right_hip"]
    sign = "negative"                # a human knee, seen against the hips' left-to-right axis
    cone = 45                        # optional, degrees: the bend axis within 45 deg of axis
    weight = 10.0                    # optional: cost of a violation, relative to smoothness

A limit of ``type = "perpendicular"`` keeps a segment within ``tolerance`` degrees of
perpendicular to an axis (two markers, or a camera-frame direction), as a trunk segment is to
the hips' or the shoulders' line: ``|d . a_hat| <= sin(tolerance)``, cost per frame
``weight * max(0, |d . a_hat| - sin(tolerance))^2``. A mirror image of the segment alone,
tilted toward the camera where the axis is tilted too, breaks it; a mirror image of both
does not (a reflection keeps angles), so it ties the trunk's lean to the hips and the
shoulders, which the hinges decide. On the CMU walks the segment from the pelvis to the
lower back stays within 11 deg of perpendicular to the hips' line and the one from there to
the base of the neck within 10 deg of the shoulders' (``configs/body17.toml``: 15 each)::

    [[limits]]
    type = "perpendicular"
    child = "thorax"                 # the segment ending at this marker
    axis = ["left_shoulder", "right_shoulder"]
    tolerance = 15                   # degrees from perpendicular

A limit of ``type = "parallel"`` keeps a second axis within ``tolerance`` degrees of a first,
as the shoulders' line is to the hips' (the trunk's twist): cost per frame ``weight *
max(0, cos(tolerance) - a_hat . b_hat)^2``. Mirroring one line in depth where both lie out
of the image plane (a side view: both along the line of sight) turns it against the other,
so the shoulders' signs follow the hips', which the knees decide more often than the elbows
decide the shoulders (on the CMU walks the two lines stay within 33 deg;
``configs/body17.toml``: 45)::

    [[limits]]
    type = "parallel"
    axes = [["left_hip", "right_hip"], ["left_shoulder", "right_shoulder"]]
    tolerance = 45                   # degrees

A limit of ``type = "distance"`` holds two markers a fixed distance apart, a rigid part of
the body that the tree does not make rigid: the two hip joints (the pelvis is one bone), the
two shoulders. Reflecting one of two sibling segments in depth changes the distance between
their ends, so a distance ties their depth signs: the one seen clearly decides the other,
which alone may be near the image plane or too foreshortened to judge. The cost per frame is
``weight * ((|p_a - p_b| - distance) / distance)^2``::

    [[limits]]
    type = "distance"
    between = ["left_hip", "right_hip"]
    distance = 0.26                  # metres, measured on the subject
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..model import Skeleton, bound_problem

_KEYS = {"type", "joint", "child", "axis", "sign", "cone", "weight"}
_DISTANCE_KEYS = {"type", "between", "distance", "weight"}
_PERPENDICULAR_KEYS = {"type", "child", "axis", "tolerance", "weight"}
_PARALLEL_KEYS = {"type", "axes", "tolerance", "weight"}
DEFAULT_WEIGHT = 10.0


@dataclass(frozen=True)
class Hinge:
    """A parsed hinge: segment indices ``seg_in`` -> ``seg_out``; ``axis_markers`` (a, b)
    marker indices or ``axis_vector`` (3,); ``sign`` +1/-1; ``cone``: degrees within which the
    bend axis must lie of the axis (90: the side of the axis only); ``name`` for reports."""

    name: str
    seg_in: int
    seg_out: int
    sign: int
    weight: float
    axis_markers: tuple[int, int] | None = None
    axis_vector: tuple[float, float, float] | None = None
    cone: float = 90.0


@dataclass(frozen=True)
class Distance:
    """A parsed distance limit: markers ``a``, ``b`` (indices) kept ``distance`` m apart."""

    name: str
    a: int
    b: int
    distance: float
    weight: float


@dataclass(frozen=True)
class Perpendicular:
    """A parsed perpendicular limit: segment index ``seg`` within ``tolerance`` degrees of
    perpendicular to ``axis_markers`` (a, b) or ``axis_vector`` (3,)."""

    name: str
    seg: int
    tolerance: float
    weight: float
    axis_markers: tuple[int, int] | None = None
    axis_vector: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Parallel:
    """A parsed parallel limit: the axis between markers ``b`` (from, to) within
    ``tolerance`` degrees of the axis between markers ``a``."""

    name: str
    a: tuple[int, int]
    b: tuple[int, int]
    tolerance: float
    weight: float


Limit = Hinge | Distance | Perpendicular | Parallel
_KINDS = {
    "hinge": _KEYS,
    "distance": _DISTANCE_KEYS,
    "perpendicular": _PERPENDICULAR_KEYS,
    "parallel": _PARALLEL_KEYS,
}


def parse_limits(items: Any, skeleton: Skeleton, *, source: str | None = None) -> list[Limit]:
    """``[[limits]]`` (a list of dicts, or None) -> hinges, distances, perpendiculars and
    parallels; errors name ``limits[k].key``."""
    if items is None:
        return []
    if not isinstance(items, list):
        raise ConfigError("must be an array of tables ([[limits]])", path=source, where="limits")
    markers = skeleton.markers
    out: list[Limit] = []
    for k, item in enumerate(items):
        where = f"limits[{k + 1}]"

        def fail(key: str, message: str, where: str = where) -> ConfigError:
            return ConfigError(message, path=source, where=f"{where}.{key}" if key else where)

        if not isinstance(item, dict):
            raise fail("", "must be a table with joint, axis, sign")
        kind = item.get("type", "hinge")
        if kind not in _KINDS:
            raise fail("type", f"must be one of {', '.join(map(repr, _KINDS))}, got {kind!r}")
        keys = _KINDS[kind]
        unknown = sorted(set(item) - keys)
        if unknown:
            raise fail(unknown[0], f"unknown key; expected {', '.join(sorted(keys))}")
        if kind == "distance":
            out.append(_parse_distance(item, skeleton, fail))
            continue
        if kind == "perpendicular":
            out.append(_parse_perpendicular(item, skeleton, fail))
            continue
        if kind == "parallel":
            out.append(_parse_parallel(item, skeleton, fail))
            continue
        joint = item.get("joint")
        if joint not in markers or joint == skeleton.root:
            raise fail("joint", f"{joint!r} is not a marker with a parent segment")
        seg_in = skeleton.segment_of(joint)
        children = [s.child for s in skeleton.segments if s.parent == joint]
        child = item.get("child")
        if child is None:
            if len(children) != 1:
                raise fail(
                    "child",
                    f"joint {joint!r} has {len(children)} child segments: name one "
                    f"({', '.join(children) or 'none'})",
                )
            child = children[0]
        if child not in children:
            raise fail("child", f"{child!r} is not a child of {joint!r}")
        seg_out = skeleton.segment_of(child)
        axis_markers, axis_vector = _parse_axis(item.get("axis"), skeleton, fail)
        sign = item.get("sign")
        if sign not in ("positive", "negative"):
            raise fail("sign", 'must be "positive" or "negative"')
        cone = item.get("cone", 90.0)
        if isinstance(cone, bool) or not isinstance(cone, int | float) or not 0 < cone <= 90:
            raise fail("cone", f"must be a number of degrees above 0 and at most 90, got {cone!r}")
        weight = _weight(item, fail)
        out.append(
            Hinge(
                name=f"{joint}->{child}",
                seg_in=seg_in,
                seg_out=seg_out,
                sign=1 if sign == "positive" else -1,
                weight=float(weight),
                axis_markers=axis_markers,
                axis_vector=axis_vector,
                cone=float(cone),
            )
        )
    return out


def _parse_axis(
    axis: Any, skeleton: Skeleton, fail
) -> tuple[tuple[int, int] | None, tuple[float, float, float] | None]:
    """A limit's ``axis``: two markers (their indices) or a camera-frame direction (unit)."""
    markers = skeleton.markers
    if isinstance(axis, list) and len(axis) == 2 and all(isinstance(a, str) for a in axis):
        for a in axis:
            if a not in markers:
                raise fail("axis", f"marker {a!r} is not in the skeleton")
        if axis[0] == axis[1]:
            raise fail("axis", "the two axis markers coincide")
        return (markers.index(axis[0]), markers.index(axis[1])), None
    if (
        isinstance(axis, list)
        and len(axis) == 3
        and all(isinstance(a, int | float) and not isinstance(a, bool) for a in axis)
    ):
        v = np.asarray(axis, dtype=float)
        if not np.isfinite(v).all() or np.linalg.norm(v) == 0:
            raise fail("axis", "a direction must be finite and non-zero")
        v = v / np.linalg.norm(v)
        return None, (float(v[0]), float(v[1]), float(v[2]))
    raise fail("axis", 'must be two markers ["from", "to"] or a direction [x, y, z]')


def _parse_perpendicular(item: dict, skeleton: Skeleton, fail) -> Perpendicular:
    child = item.get("child")
    if child not in skeleton.markers or child == skeleton.root:
        raise fail("child", f"{child!r} is not a marker with a parent segment")
    seg = skeleton.segment_of(child)
    axis_markers, axis_vector = _parse_axis(item.get("axis"), skeleton, fail)
    if axis_markers is not None and seg in path_segments(skeleton, *axis_markers):
        raise fail("axis", f"the segment to {child!r} lies between the axis markers")
    tolerance = _tolerance(item, fail)
    parent = skeleton.segments[seg].parent
    return Perpendicular(
        f"{parent}-{child} perpendicular",
        seg,
        tolerance,
        _weight(item, fail),
        axis_markers,
        axis_vector,
    )


def _parse_parallel(item: dict, skeleton: Skeleton, fail) -> Parallel:
    axes = item.get("axes")
    if not (isinstance(axes, list) and len(axes) == 2):
        raise fail("axes", 'must be two marker pairs [["a", "b"], ["c", "d"]]')
    pairs = []
    for axis in axes:
        markers, _ = _parse_axis(axis, skeleton, lambda key, message: fail("axes", message))
        if markers is None:
            raise fail("axes", 'must be two marker pairs [["a", "b"], ["c", "d"]]')
        pairs.append(markers)
    tolerance = _tolerance(item, fail)
    names = skeleton.markers
    (a0, a1), (b0, b1) = pairs
    name = f"{names[b0]}-{names[b1]} parallel to {names[a0]}-{names[a1]}"
    return Parallel(name, pairs[0], pairs[1], tolerance, _weight(item, fail))


def _tolerance(item: dict, fail) -> float:
    """A perpendicular's or a parallel's ``tolerance``, degrees; no default: how far a body
    leans or twists is the user's to say."""
    tolerance = item.get("tolerance")
    if (
        isinstance(tolerance, bool)
        or not isinstance(tolerance, int | float)
        or not 0 < tolerance < 90
    ):
        raise fail(
            "tolerance", f"must be a number of degrees above 0 and below 90, got {tolerance!r}"
        )
    return float(tolerance)


def _weight(item: dict, fail) -> float:
    weight = item.get("weight", DEFAULT_WEIGHT)
    number = not isinstance(weight, bool) and isinstance(weight, int | float)
    if not number or not math.isfinite(weight) or weight <= 0:
        raise fail("weight", f"must be a positive finite number, got {weight!r}")
    return float(weight)


def _parse_distance(item: dict, skeleton: Skeleton, fail) -> Distance:
    markers = skeleton.markers
    between = item.get("between")
    if not (
        isinstance(between, list) and len(between) == 2 and all(isinstance(m, str) for m in between)
    ):
        raise fail("between", 'must be two markers ["a", "b"]')
    for m in between:
        if m not in markers:
            raise fail("between", f"marker {m!r} is not in the skeleton")
    if between[0] == between[1]:
        raise fail("between", "the two markers coincide")
    a, b = markers.index(between[0]), markers.index(between[1])
    path = path_segments(skeleton, a, b)
    if len(path) < 2:
        raise fail("between", "the two markers are the ends of one segment: its length fixes that")
    distance = item.get("distance")
    if isinstance(distance, bool) or not isinstance(distance, int | float) or distance <= 0:
        raise fail("distance", f"must be a positive number of metres, got {distance!r}")
    problem = bound_problem(float(distance), "length") if math.isfinite(distance) else None
    if problem:
        # two siblings of one length allow 0 m, and a distance of 1e-300 divided the cost
        raise fail("distance", problem)
    lengths = skeleton.lengths[path]
    reach = float(lengths.sum())
    shortest = max(0.0, 2 * float(lengths.max()) - reach)
    if not shortest - 1e-9 <= distance <= reach + 1e-9:
        raise fail(
            "distance",
            f"{distance} m cannot be: the segments between {between[0]!r} and {between[1]!r} "
            f"put them {shortest:.4g} to {reach:.4g} m apart",
        )
    return Distance(f"{between[0]}<->{between[1]}", a, b, float(distance), _weight(item, fail))


def path_segments(skeleton: Skeleton, a: int, b: int) -> list[int]:
    """Segment indices on the tree path between markers ``a`` and ``b``."""
    parents = skeleton.parents

    def chain(m: int) -> list[int]:
        out = []
        while m != 0:
            out.append(m - 1)
            m = int(parents[m - 1])
        return out

    ca, cb = chain(a), chain(b)
    return sorted(set(ca) ^ set(cb))


def involved_segments(hinge: Limit, skeleton: Skeleton) -> list[int]:
    """Every segment whose depth sign changes the limit's cost."""
    if isinstance(hinge, Distance):
        return path_segments(skeleton, hinge.a, hinge.b)
    if isinstance(hinge, Parallel):
        return sorted(
            set(path_segments(skeleton, *hinge.a)) | set(path_segments(skeleton, *hinge.b))
        )
    segs = {hinge.seg} if isinstance(hinge, Perpendicular) else {hinge.seg_in, hinge.seg_out}
    if hinge.axis_markers is not None:
        segs |= set(path_segments(skeleton, *hinge.axis_markers))
    return sorted(segs)


def limit_cost(limit: Limit, skeleton: Skeleton, directions: np.ndarray) -> np.ndarray:
    """Cost per frame (..., F) of a hinge, a distance or a perpendicular on poses with unit
    ``directions`` (..., F, M-1, 3); 0 where it holds."""
    if isinstance(limit, Hinge):
        return hinge_cost(limit, skeleton, directions)
    if isinstance(limit, Parallel):
        a = _between(skeleton, directions, limit.a)
        b = _between(skeleton, directions, limit.b)
        cos = np.einsum("...i,...i->...", a, b)
        return limit.weight * np.maximum(0.0, np.cos(np.radians(limit.tolerance)) - cos) ** 2
    if isinstance(limit, Perpendicular):
        d = directions[..., limit.seg, :]
        off = np.abs(np.einsum("...i,...i->...", d, _axis_of(limit, skeleton, directions)))
        return limit.weight * np.maximum(0.0, off - np.sin(np.radians(limit.tolerance))) ** 2
    lengths = skeleton.lengths
    gap = _marker(skeleton, directions, lengths, limit.b) - _marker(
        skeleton, directions, lengths, limit.a
    )
    rel = np.linalg.norm(gap, axis=-1) / limit.distance - 1.0
    return limit.weight * rel**2


def hinge_cost(hinge: Hinge, skeleton: Skeleton, directions: np.ndarray) -> np.ndarray:
    """Cost per frame of the hinge on poses with unit ``directions`` (..., F, M-1, 3).

    Returns (..., F): ``weight * max(0, |c| cos(cone) - sign * c . a_hat)^2`` with
    ``c = d_in x d_out`` (0 when it holds; the plain hinge at ``cone`` 90).
    """
    d_in = directions[..., hinge.seg_in, :]
    d_out = directions[..., hinge.seg_out, :]
    axis = _axis_of(hinge, skeleton, directions)
    bend = np.cross(d_in, d_out)
    triple = np.einsum("...i,...i->...", bend, axis)
    floor = 0.0
    if hinge.cone < 90.0:
        floor = np.linalg.norm(bend, axis=-1) * np.cos(np.radians(hinge.cone))
    return hinge.weight * np.maximum(0.0, floor - hinge.sign * triple) ** 2


def hinge_against(
    hinge: Hinge, skeleton: Skeleton, directions: np.ndarray, bent: float = 0.25
) -> tuple[np.ndarray, np.ndarray]:
    """(against, bent) (..., F) bool on poses with unit ``directions`` (..., F, M-1, 3):
    frames where the joint is bent (|d_in x d_out| > ``bent``, about 15 deg) and bent
    clearly the other way about the hinge's axis (the bend's axis more than 60 deg past the
    plain hinge's half space), and the bent frames."""
    bend = np.cross(directions[..., hinge.seg_in, :], directions[..., hinge.seg_out, :])
    size = np.linalg.norm(bend, axis=-1)
    axis = _axis_of(hinge, skeleton, directions)
    with np.errstate(invalid="ignore", divide="ignore"):
        along = hinge.sign * np.einsum("...i,...i->...", bend, axis) / size
    is_bent = size > bent
    return is_bent & (along < -0.5), is_bent


def _axis_of(
    limit: Hinge | Perpendicular, skeleton: Skeleton, directions: np.ndarray
) -> np.ndarray:
    """(..., F, 3) unit axis of a hinge or a perpendicular on poses with ``directions``."""
    if limit.axis_vector is not None:
        return np.broadcast_to(np.asarray(limit.axis_vector), (*directions.shape[:-2], 3))
    return _between(skeleton, directions, limit.axis_markers)


def _between(skeleton: Skeleton, directions: np.ndarray, pair: tuple[int, int]) -> np.ndarray:
    """(..., F, 3) unit direction from marker ``pair[0]`` to ``pair[1]``."""
    lengths = skeleton.lengths
    a, b = pair
    axis = _marker(skeleton, directions, lengths, b) - _marker(skeleton, directions, lengths, a)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    return axis / np.where(norm > 0, norm, 1.0)


def _marker(skeleton: Skeleton, directions: np.ndarray, lengths: np.ndarray, m: int) -> np.ndarray:
    parents = skeleton.parents
    pos = np.zeros((*directions.shape[:-2], 3))
    while m != 0:
        pos = pos + lengths[m - 1] * directions[..., m - 1, :]
        m = int(parents[m - 1])
    return pos
