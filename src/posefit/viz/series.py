"""Per-frame quantities the recording, the figures and ``posefit compare`` all plot.

Pure numpy. Shapes: F frames, M markers (marker 0 the root, marker k + 1 the child of
segment k, as :class:`posefit.model.Skeleton` orders them).
"""

from __future__ import annotations

import numpy as np

from ..model import Result, Skeleton, Tracks
from ..skeleton import segment_name, segment_vectors

# One colour per method, the same in the recording and the figures (RGB 0..255).
METHOD_COLORS: dict[str, tuple[int, int, int]] = {
    "optimize": (31, 119, 220),
    "naive": (230, 120, 20),
}
OBSERVED_COLOR = (40, 170, 60)
OTHER_COLOR = (120, 120, 120)


def method_color(method: str) -> tuple[int, int, int]:
    return METHOD_COLORS.get(method, OTHER_COLOR)


def segment_names(skeleton: Skeleton) -> list[str]:
    """(M-1,) ``parent-child`` names, in segment order."""
    return [segment_name(s) for s in skeleton.segments]


def alpha_deg(skeleton: Skeleton, xyz: np.ndarray) -> np.ndarray:
    """Each segment's angle out of the image plane (the seed's α), degrees.

    ``xyz``: (F, M, 3) m, camera axes (Z away from the camera). Returns (F, M-1): positive
    where the child is nearer the camera than its parent (the seed's sign: its camera looked
    down and α > 0 lifted the elbow toward it), NaN where either end is missing. The segment's
    own 3D length is the hypotenuse, so α stays defined for results that do not keep lengths
    exact.
    """
    d = segment_vectors(skeleton, np.asarray(xyz, dtype=float))
    norm = np.linalg.norm(d, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.clip(-d[..., 2] / norm, -1.0, 1.0)
    return np.degrees(np.arcsin(s))


def reprojection_rms_px(tracks: Tracks, result: Result) -> np.ndarray:
    """(F,) root-mean-square pixel distance between observed and reprojected markers per
    frame, over the markers both have; NaN in frames where none has both."""
    err = np.linalg.norm(np.asarray(tracks.uv, float) - np.asarray(result.uv_fit, float), axis=-1)
    ok = np.isfinite(err) & tracks.observed
    n = ok.sum(axis=1)
    sq = np.where(ok, err, 0.0) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(sq.sum(axis=1) / np.maximum(n, 1)), np.nan)


def check_result(tracks: Tracks, skeleton: Skeleton, method: str, result: Result) -> None:
    """Raise ``ValueError`` naming the method and array when a result does not match the
    prepared tracks (a programming error, not a user's)."""
    F, M = tracks.n_frames, skeleton.n_markers
    if tuple(tracks.markers) != tuple(skeleton.markers):
        raise ValueError(
            "tracks must be prepared (markers in skeleton order, posefit.prepare_tracks): "
            f"got {tracks.markers}, expected {skeleton.markers}"
        )
    shapes = {
        "poses.xyz": (result.poses.xyz.shape, (F, M, 3)),
        "uv_fit": (np.shape(result.uv_fit), (F, M, 2)),
    }
    if result.cos_failures is not None:
        shapes["cos_failures"] = (np.shape(result.cos_failures), (F, M - 1))
    if result.root_depth is not None:
        shapes["root_depth"] = (np.shape(result.root_depth), (F,))
    for name, (got, want) in shapes.items():
        if tuple(got) != want:
            raise ValueError(f"{method}: {name} has shape {tuple(got)}, expected {want}")
