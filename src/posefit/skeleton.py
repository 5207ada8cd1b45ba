"""The segment tree: validation, topological order, forward kinematics.

Everything here is pure numpy on arrays; shapes are stated per function.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from .errors import ConfigError
from .model import Segment, Skeleton


def make_skeleton(root: str, segments: Iterable[Segment], *, source: str | None = None) -> Skeleton:
    """Order ``segments`` parent-before-child from ``root`` and check they form a tree.

    Raises :class:`ConfigError` naming the offending segment (by its 1-based position in the
    config, ``segments[k]``) for a length <= 0, a marker with two parents, the root as a
    child, a cycle, or a segment not connected to the root.
    """
    segs = list(segments)
    parent_of: dict[str, int] = {}
    for k, s in enumerate(segs):
        where = f"segments[{k + 1}]"
        if not (np.isfinite(s.length) and s.length > 0):
            raise ConfigError(
                f"length must be a positive number of metres, got {s.length!r}",
                path=source,
                where=where,
            )
        if s.parent == s.child:
            raise ConfigError(f"segment joins {s.parent!r} to itself", path=source, where=where)
        if s.child == root:
            raise ConfigError(
                f"the root {root!r} cannot be a segment's child",
                path=source,
                where=where,
            )
        if s.child in parent_of:
            first = parent_of[s.child] + 1
            raise ConfigError(
                f"marker {s.child!r} has two parents (also segments[{first}]): "
                "the segments must form a tree",
                path=source,
                where=where,
            )
        parent_of[s.child] = k
    children: dict[str, list[int]] = {}
    for k, s in enumerate(segs):
        children.setdefault(s.parent, []).append(k)
    ordered: list[Segment] = []
    stack = [root]
    seen = {root}
    while stack:
        marker = stack.pop(0)
        for k in children.get(marker, []):
            child = segs[k].child
            seen.add(child)
            ordered.append(segs[k])
            stack.append(child)
    if len(ordered) != len(segs):
        k = next(k for k, s in enumerate(segs) if s.child not in seen)
        raise ConfigError(
            f"segment {segs[k].parent!r} -> {segs[k].child!r} is not connected to the root "
            f"{root!r} (a cycle, or a parent that is never a child of the tree)",
            path=source,
            where=f"segments[{k + 1}]",
        )
    return Skeleton(root=root, segments=tuple(ordered))


def depths(skeleton: Skeleton) -> np.ndarray:
    """(M-1,) int: how many segments lie between each segment and the root (1 for the
    segments out of the root)."""
    parents = skeleton.parents
    out = np.zeros(skeleton.n_markers, dtype=int)
    for k, p in enumerate(parents):
        out[k + 1] = out[p] + 1
    return out[1:]


def descendants(parents: np.ndarray, m: int) -> np.ndarray:
    """(M,) bool: the markers below marker ``m`` in the tree (not ``m`` itself); ``parents``
    (M-1,) each segment's parent marker, segments in tree order."""
    below = np.zeros(len(parents) + 1, dtype=bool)
    for k, p in enumerate(parents):  # children come after their parents
        below[k + 1] = p == m or below[p]
    return below


def forward_kinematics(skeleton: Skeleton, directions: np.ndarray) -> np.ndarray:
    """Root-relative positions from unit segment directions.

    ``directions``: (..., M-1, 3) unit vectors, parent to child. Returns (..., M, 3) metres
    with the root at the origin and every segment exactly its length.
    """
    parents = skeleton.parents
    lengths = skeleton.lengths
    shape = directions.shape[:-2]
    xyz = np.zeros((*shape, skeleton.n_markers, 3))
    for k, p in enumerate(parents):
        xyz[..., k + 1, :] = xyz[..., p, :] + lengths[k] * directions[..., k, :]
    return xyz


def segment_vectors(skeleton: Skeleton, points: np.ndarray) -> np.ndarray:
    """Child minus parent for every segment. ``points``: (..., M, D) -> (..., M-1, D)."""
    return points[..., 1:, :] - points[..., skeleton.parents, :]


def segment_name(segment: Segment) -> str:
    """The name reports use for a segment: ``parent-child``."""
    return f"{segment.parent}-{segment.child}"
