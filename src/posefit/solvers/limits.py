"""Joint limits from the config's ``[[limits]]`` tables, and their cost on candidate poses.

A limit is a hinge: the joint bends one way, like a knee or an elbow seen against a body axis.
With ``d_in`` the direction of the segment into ``joint``, ``d_out`` of the segment from
``joint`` to ``child`` and ``a`` a reference axis, the hinge asks

    sign * (d_in x d_out) . a >= 0,

so the bend normal points along ``+a`` (``sign = "positive"``) or ``-a``. ``axis`` is either
two markers ``[from, to]`` (e.g. the left and right hips: the axis is then a direction of the
body, and the test is what the mirror image of a pose violates) or three numbers, a fixed
direction in camera axes. A depth reflection flips every triple product (a reflection has
determinant -1), so a hinge decides between a pose and its mirror image. Example::

    [[limits]]
    joint = "right_knee"
    child = "right_ankle"            # optional when the joint has one child
    axis = ["left_hip", "right_hip"]
    sign = "negative"                # a human knee, seen against the hips' left-to-right axis
    weight = 10.0                    # optional: cost of a violation, relative to smoothness
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..model import Skeleton

_KEYS = {"type", "joint", "child", "axis", "sign", "weight"}
DEFAULT_WEIGHT = 10.0


@dataclass(frozen=True)
class Hinge:
    """A parsed hinge: segment indices ``seg_in`` -> ``seg_out``; ``axis_markers`` (a, b)
    marker indices or ``axis_vector`` (3,); ``sign`` +1/-1; ``name`` for reports."""

    name: str
    seg_in: int
    seg_out: int
    sign: int
    weight: float
    axis_markers: tuple[int, int] | None = None
    axis_vector: tuple[float, float, float] | None = None


def parse_limits(items: Any, skeleton: Skeleton, *, source: str | None = None) -> list[Hinge]:
    """``[[limits]]`` (a list of dicts, or None) -> hinges; errors name ``limits[k].key``."""
    if items is None:
        return []
    if not isinstance(items, list):
        raise ConfigError("must be an array of tables ([[limits]])", path=source, where="limits")
    markers = skeleton.markers
    hinges = []
    for k, item in enumerate(items):
        where = f"limits[{k + 1}]"

        def fail(key: str, message: str, where: str = where) -> ConfigError:
            return ConfigError(message, path=source, where=f"{where}.{key}" if key else where)

        if not isinstance(item, dict):
            raise fail("", "must be a table with joint, axis, sign")
        unknown = sorted(set(item) - _KEYS)
        if unknown:
            raise fail(unknown[0], f"unknown key; expected {', '.join(sorted(_KEYS))}")
        if item.get("type", "hinge") != "hinge":
            raise fail("type", f'only "hinge" limits exist, got {item.get("type")!r}')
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
        axis = item.get("axis")
        axis_markers = axis_vector = None
        if isinstance(axis, list) and len(axis) == 2 and all(isinstance(a, str) for a in axis):
            for a in axis:
                if a not in markers:
                    raise fail("axis", f"marker {a!r} is not in the skeleton")
            if axis[0] == axis[1]:
                raise fail("axis", "the two axis markers coincide")
            axis_markers = (markers.index(axis[0]), markers.index(axis[1]))
        elif (
            isinstance(axis, list)
            and len(axis) == 3
            and all(isinstance(a, int | float) and not isinstance(a, bool) for a in axis)
        ):
            v = np.asarray(axis, dtype=float)
            if not np.isfinite(v).all() or np.linalg.norm(v) == 0:
                raise fail("axis", "a direction must be finite and non-zero")
            v = v / np.linalg.norm(v)
            axis_vector = (float(v[0]), float(v[1]), float(v[2]))
        else:
            raise fail("axis", 'must be two markers ["from", "to"] or a direction [x, y, z]')
        sign = item.get("sign")
        if sign not in ("positive", "negative"):
            raise fail("sign", 'must be "positive" or "negative"')
        weight = item.get("weight", DEFAULT_WEIGHT)
        if isinstance(weight, bool) or not isinstance(weight, int | float) or weight <= 0:
            raise fail("weight", f"must be a positive number, got {weight!r}")
        hinges.append(
            Hinge(
                name=f"{joint}->{child}",
                seg_in=seg_in,
                seg_out=seg_out,
                sign=1 if sign == "positive" else -1,
                weight=float(weight),
                axis_markers=axis_markers,
                axis_vector=axis_vector,
            )
        )
    return hinges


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


def involved_segments(hinge: Hinge, skeleton: Skeleton) -> list[int]:
    """Every segment whose depth sign changes the hinge's triple product."""
    segs = {hinge.seg_in, hinge.seg_out}
    if hinge.axis_markers is not None:
        segs |= set(path_segments(skeleton, *hinge.axis_markers))
    return sorted(segs)


def hinge_cost(hinge: Hinge, skeleton: Skeleton, directions: np.ndarray) -> np.ndarray:
    """Cost per frame of the hinge on poses with unit ``directions`` (..., F, M-1, 3).

    Returns (..., F): ``weight * max(0, -sign * (d_in x d_out) . a_hat)^2`` (0 when it holds).
    """
    d_in = directions[..., hinge.seg_in, :]
    d_out = directions[..., hinge.seg_out, :]
    if hinge.axis_vector is not None:
        axis = np.broadcast_to(np.asarray(hinge.axis_vector), d_in.shape)
    else:
        lengths = skeleton.lengths
        a, b = hinge.axis_markers
        axis = _marker(skeleton, directions, lengths, b) - _marker(skeleton, directions, lengths, a)
        norm = np.linalg.norm(axis, axis=-1, keepdims=True)
        axis = axis / np.where(norm > 0, norm, 1.0)
    triple = np.einsum("...i,...i->...", np.cross(d_in, d_out), axis)
    return hinge.weight * np.maximum(0.0, -hinge.sign * triple) ** 2


def _marker(skeleton: Skeleton, directions: np.ndarray, lengths: np.ndarray, m: int) -> np.ndarray:
    parents = skeleton.parents
    pos = np.zeros((*directions.shape[:-2], 3))
    while m != 0:
        pos = pos + lengths[m - 1] * directions[..., m - 1, :]
        m = int(parents[m - 1])
    return pos
