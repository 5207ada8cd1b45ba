"""Closed-form scale rules: how many pixels a metre at the root's depth spans.

Under orthography a segment of true length L (m) that spans l' px in the image satisfies
l' <= s L, with equality only when it lies in the image plane; so the data bound the scale
s (px/m) from below (Taylor 2000, "Reconstruction of articulated objects from point
correspondences in a single uncalibrated image"). Each rule here picks s from one stated
assumption. For a pinhole camera the same number is the weak-perspective scale f / Z_root,
which gives the root depth Z_root = f / s (f = sqrt(fx fy)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import backproject_pinhole
from .errors import SolveError
from .model import Camera, ScaleSpec, Skeleton, Tracks
from .skeleton import segment_vectors


@dataclass(frozen=True)
class ScaleEstimate:
    """``scale`` px/m at the root's depth; ``detail`` says how it was fixed, for reports;
    ``frame`` is the frame number the rule used, if any."""

    scale: float
    source: str
    detail: str
    frame: int | None = None


def projected_lengths(tracks: Tracks, skeleton: Skeleton) -> np.ndarray:
    """(F, M-1) px: each segment's length in the image (seed formula 1.1), NaN if unseen.

    ``tracks`` must hold the skeleton's markers in skeleton order (see ``prepare_tracks``).
    """
    return np.linalg.norm(segment_vectors(skeleton, tracks.uv), axis=-1)


def bound_lengths(tracks: Tracks, skeleton: Skeleton, camera: Camera) -> np.ndarray:
    """(F, M-1) px: the image length that bounds each segment's scale, ``l / L <= s``.

    Orthographic, and a pinhole segment whose parent is not the root: its image length (for
    the pinhole, read at the root's depth: its parent's own depth is not known yet). A pinhole
    segment from the root: ``f g``, where ``g`` is the root's distance from the child's pixel
    ray per metre of the root's depth. The child lies on that ray, L from the root at depth
    Z, so ``Z g <= L``, with equality where the segment is perpendicular to the line of sight
    to its child, not where it lies in the image plane: there, off the optical axis, a
    segment tilted toward the camera looks longer than one in the plane (a pendulum 1 m long
    3 m away looked 2 % longer; read so, its widest frame put the pivot 2 % too near).
    """
    lp = projected_lengths(tracks, skeleton)
    if camera.model != "pinhole":
        return lp
    first = skeleton.parents == 0
    root = backproject_pinhole(tracks.uv[:, :1], 1.0, camera)  # (F, 1, 3) m per m of depth
    ray = backproject_pinhole(tracks.uv[:, 1:][:, first], 1.0, camera)
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    off = root - np.sum(root * ray, axis=-1, keepdims=True) * ray
    lp[:, first] = focal_px(camera) * np.linalg.norm(off, axis=-1)
    return lp


def focal_px(camera: Camera) -> float:
    """The focal length (px) that turns a pinhole root depth into a scale: sqrt(fx fy)."""
    return float(np.sqrt(camera.fx * camera.fy))


def stated_depth(spec: ScaleSpec, camera: Camera) -> str:
    """How a message names the one pinhole root depth that the config states: the root
    depth of a reference distance, else ``[camera] root_depth``."""
    if spec.source == "reference_distance":
        return "the root depth of the [scale] reference distance"
    return f"[camera] root_depth = {camera.root_depth:g} m"


def segment_index(skeleton: Skeleton, pair: tuple[str, str]) -> int:
    """Index of the segment joining the two markers ``pair`` (either order)."""
    a, b = pair
    for k, s in enumerate(skeleton.segments):
        if {s.parent, s.child} == {a, b}:
            return k
    raise SolveError(f"scale.segment: {a!r} and {b!r} are not joined by a segment")


def closed_form_scale(
    tracks: Tracks,
    skeleton: Skeleton,
    spec: ScaleSpec,
    camera: Camera,
    *,
    source: str | None = None,
    bounds: np.ndarray | None = None,
) -> ScaleEstimate:
    """The scale that ``spec`` states, from the tracks where it needs them.

    ``min_feasible`` here is the plain max of l'/L over all segment-frames (noise biases it
    up; the fit refines it). ``bounds`` (F, M-1) px: the lengths that ``widest_segment`` and
    ``min_feasible`` read instead of the image lengths (the fit's :func:`bound_lengths`;
    ``--method naive`` reads the image lengths, as the seed). Raises :class:`SolveError` when
    the rule's data are missing, naming the config file ``source`` where the rule is at fault.
    """
    lp = projected_lengths(tracks, skeleton)
    if bounds is not None and spec.source in ("widest_segment", "min_feasible"):
        lp = bounds
    lengths = skeleton.lengths
    if spec.source == "given":
        if camera.model == "pinhole":
            if camera.root_depth is None:
                raise SolveError('scale.source "given" needs [camera] root_depth')
            s = focal_px(camera) / camera.root_depth
            return ScaleEstimate(s, "given", f"root depth {camera.root_depth:g} m (given)")
        if camera.scale is None:
            raise SolveError('scale.source "given" needs [camera] scale')
        return ScaleEstimate(camera.scale, "given", f"{camera.scale:g} px/m (given)")
    if spec.source == "reference_distance":
        (x1, y1), (x2, y2) = spec.points
        px = float(np.hypot(x2 - x1, y2 - y1))
        s = px / spec.distance
        return ScaleEstimate(
            s, spec.source, f"{px:.2f} px between reference points {spec.distance:g} m apart"
        )
    if spec.source in ("segment_in_plane", "widest_segment"):
        k = segment_index(skeleton, spec.segment)
        name = f"{skeleton.segments[k].parent}-{skeleton.segments[k].child}"
        seen = np.isfinite(lp[:, k])
        if spec.source == "segment_in_plane":
            hit = np.flatnonzero(tracks.frames == spec.frame)
            if hit.size == 0 or not seen[hit[0]]:
                raise SolveError(
                    f"segment {name} is not seen in frame {spec.frame}, which the scale rule needs",
                    path=source,
                    where="scale.frame",
                )
            i = int(hit[0])
            detail = f"segment {name} in the image plane at frame {spec.frame}"
        else:
            if not seen.any():
                raise SolveError(
                    f"segment {name} is never seen", path=source, where="scale.segment"
                )
            i = int(np.nanargmax(lp[:, k]))
            detail = f"segment {name} in the image plane where widest (frame {tracks.frames[i]})"
        s = float(lp[i, k] / lengths[k])
        if not s > 0:
            raise SolveError(
                f"segment {name} is 0 px long in the image at frame {tracks.frames[i]}: "
                "it cannot give the scale",
                path=source,
                where="scale.segment",
            )
        return ScaleEstimate(s, spec.source, detail, int(tracks.frames[i]))
    ratio = lp / lengths
    if not np.isfinite(ratio).any():
        raise SolveError(
            "no segment is seen in any frame: nothing fixes the scale", path=tracks.source
        )
    flat = int(np.nanargmax(ratio))
    if not ratio.flat[flat] > 0:
        raise SolveError(
            "every segment is 0 px long in the image: nothing fixes the scale "
            "(are the markers' x, y columns right, and the [camera] distortion?)",
            path=tracks.source,
        )
    i, k = np.unravel_index(flat, ratio.shape)
    seg = skeleton.segments[k]
    return ScaleEstimate(
        float(ratio[i, k]),
        "min_feasible",
        f"smallest feasible (a lower bound): set by {seg.parent}-{seg.child} at frame "
        f"{tracks.frames[i]}",
        int(tracks.frames[i]),
    )
