"""Accuracy of a reconstruction against ground truth, pure numpy.

Both ``truth`` and ``estimate`` are (F, M, 3) metres, root-relative, in the camera's axes
(OpenCV: X right, Y down, Z away from the camera), the same markers in the same order and the
same frames; NaN marks a marker the estimate did not reconstruct. Marker 0 is the root unless
said otherwise (it is at the origin in both, so it carries no error and is left out of means).
Use :func:`align` to bring two :class:`posefit.model.Poses` to that common layout first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import Poses

# A segment this close to the image plane in the truth has no meaningful depth sign: the two
# mirror poses differ by less than 2 * 0.05 * L in depth, well inside what pixel noise moves.
NEAR_PLANE = 0.05


def _check(truth: np.ndarray, estimate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    truth = np.asarray(truth, dtype=float)
    estimate = np.asarray(estimate, dtype=float)
    if truth.ndim != 3 or truth.shape[-1] != 3:
        raise ValueError(f"truth must be (F, M, 3), got {truth.shape}")
    if estimate.shape != truth.shape:
        raise ValueError(
            f"estimate must have the truth's shape {truth.shape}, got {estimate.shape}"
        )
    return truth, estimate


def joint_errors_mm(truth: np.ndarray, estimate: np.ndarray) -> np.ndarray:
    """(F, M) Euclidean error per marker and frame in millimetres, NaN where either is NaN."""
    truth, estimate = _check(truth, estimate)
    return 1000.0 * np.linalg.norm(estimate - truth, axis=-1)


def mpjpe_per_marker_mm(truth: np.ndarray, estimate: np.ndarray, *, root: int = 0) -> np.ndarray:
    """(M,) mean error per marker (mm) over the frames where it was reconstructed.

    The root's entry and markers never reconstructed are NaN.
    """
    err = joint_errors_mm(truth, estimate)
    err[:, root] = np.nan
    seen = np.isfinite(err)
    total = np.where(seen, err, 0.0).sum(axis=0)
    count = seen.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def mpjpe_mm(truth: np.ndarray, estimate: np.ndarray, *, root: int = 0) -> float:
    """Mean per-joint position error (mm) over every reconstructed non-root marker-frame.

    NaN when nothing was reconstructed. Missing markers do not count as errors here: report
    :func:`failed_fraction` beside it.
    """
    err = joint_errors_mm(truth, estimate)
    err[:, root] = np.nan
    if not np.isfinite(err).any():
        return float("nan")
    return float(np.nanmean(err))


def reflect_depth(xyz: np.ndarray) -> np.ndarray:
    """The mirror image Z -> -Z of root-relative points (..., 3): what a camera cannot tell
    apart from ``xyz`` under orthography."""
    out = np.array(xyz, dtype=float, copy=True)
    out[..., 2] = -out[..., 2]
    return out


def mpjpe_reflected_mm(truth: np.ndarray, estimate: np.ndarray, *, root: int = 0) -> float:
    """:func:`mpjpe_mm` allowing ONE depth reflection for the whole sequence: the smaller of
    the errors of ``estimate`` and of its mirror image (Z -> -Z in every frame)."""
    a = mpjpe_mm(truth, estimate, root=root)
    b = mpjpe_mm(truth, reflect_depth(estimate), root=root)
    if np.isnan(a):
        return a
    return float(min(a, b))


@dataclass(frozen=True)
class SignScore:
    """Depth signs of segments, estimate vs truth.

    ``fraction`` = ``wrong`` / ``counted`` (NaN if nothing counted); ``counted``: segment-frames
    scored; ``near_plane``: segment-frames left out because the true segment lies within
    ``near`` · L of the image plane in depth; ``missing``: left out because the estimate lacks
    the segment's parent or child.
    """

    fraction: float
    wrong: int
    counted: int
    near_plane: int
    missing: int


def wrong_sign_fraction(
    truth: np.ndarray,
    estimate: np.ndarray,
    parents: np.ndarray,
    *,
    near: float = NEAR_PLANE,
) -> SignScore:
    """Share of segment-frames whose depth sign (child Z minus parent Z) differs from the truth.

    ``parents``: (M-1,) marker index of the parent of marker k + 1 (``Skeleton.parents``).
    Segment-frames with |ΔZ_true| < ``near`` · L (L the true segment length in that frame) are
    excluded: there the sign is a coin toss that no method can be blamed for. An estimate with
    ΔZ exactly 0 where the truth is clearly signed counts as wrong.
    """
    truth, estimate = _check(truth, estimate)
    parents = np.asarray(parents, dtype=int)
    if parents.shape != (truth.shape[1] - 1,):
        raise ValueError(f"parents must be ({truth.shape[1] - 1},), got {parents.shape}")
    child = np.arange(1, truth.shape[1])
    seg_true = truth[:, child] - truth[:, parents]
    seg_est = estimate[:, child] - estimate[:, parents]
    length = np.linalg.norm(seg_true, axis=-1)
    dz_true = seg_true[..., 2]
    dz_est = seg_est[..., 2]
    valid_truth = np.isfinite(dz_true) & np.isfinite(length)
    signed = valid_truth & (np.abs(np.where(valid_truth, dz_true, 0.0)) >= near * length)
    near_plane = int((valid_truth & ~signed).sum())
    have = np.isfinite(dz_est)
    missing = int((signed & ~have).sum())
    use = signed & have
    wrong = int((np.sign(dz_est[use]) != np.sign(dz_true[use])).sum())
    counted = int(use.sum())
    fraction = wrong / counted if counted else float("nan")
    return SignScore(fraction, wrong, counted, near_plane, missing)


def depth_signs(xyz: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(F, M-1) sign of child-minus-parent depth ΔZ per segment-frame: +1 away from the
    camera, -1 toward it, 0 exactly in the image plane, NaN where a marker is missing."""
    xyz = np.asarray(xyz, dtype=float)
    return np.sign(xyz[:, 1:, 2] - xyz[:, np.asarray(parents, dtype=int), 2])


def sign_changes_per_second(xyz: np.ndarray, parents: np.ndarray, fps: float) -> float:
    """How often a segment's depth sign flips: flips per second per segment, averaged over
    segments (a measure of how hard a motion is for sign tracking). ``xyz``: (F, M, 3).
    Frames where the segment is missing or exactly in the image plane are passed over."""
    signs = depth_signs(xyz, parents)
    flips = 0
    for col in signs.T:
        col = col[np.isfinite(col) & (col != 0)]
        flips += int((np.diff(col) != 0).sum())
    duration = (signs.shape[0] - 1) / fps
    return flips / signs.shape[1] / duration if duration > 0 else float("nan")


def near_plane_fraction(xyz: np.ndarray, parents: np.ndarray, tol: float = 0.1) -> float:
    """Share of segment-frames with |ΔZ| < ``tol`` · L, L the segment's length in that frame
    (segments this close to the image plane have an ill-conditioned depth)."""
    xyz = np.asarray(xyz, dtype=float)
    seg = xyz[:, 1:] - xyz[:, np.asarray(parents, dtype=int)]
    length = np.linalg.norm(seg, axis=-1)
    ok = np.isfinite(length)
    return float((np.abs(seg[..., 2][ok]) < tol * length[ok]).mean())


def failed_fraction(estimate: np.ndarray) -> float:
    """Share of frames (0..1) in which any marker of ``estimate`` (F, M, 3) is NaN."""
    estimate = np.asarray(estimate, dtype=float)
    if estimate.shape[0] == 0:
        return float("nan")
    bad = ~np.isfinite(estimate).all(axis=(1, 2))
    return float(bad.mean())


def smoothness(xyz: np.ndarray, fps: float | None = None) -> float:
    """Mean squared 3D acceleration of the markers, from second differences.

    ``xyz``: (F, M, 3) m, consecutive frames equally spaced. Returns m²/frame⁴ (the mean of
    |x[t+1] - 2 x[t] + x[t-1]|²), or m²/s⁴ when ``fps`` (frames per second) is given. Triplets
    with a NaN are skipped; NaN when no triplet is complete.
    """
    xyz = np.asarray(xyz, dtype=float)
    if xyz.shape[0] < 3:
        return float("nan")
    acc = xyz[2:] - 2.0 * xyz[1:-1] + xyz[:-2]
    sq = (acc**2).sum(axis=-1)
    if not np.isfinite(sq).any():
        return float("nan")
    value = float(np.nanmean(sq))
    return value * fps**4 if fps is not None else value


@dataclass(frozen=True)
class Aligned:
    """Truth and estimate on a common layout: ``truth``/``estimate`` (F, M, 3) m, both re-rooted
    at ``markers[0]``; ``frames`` (F,) the truth's frame numbers."""

    markers: tuple[str, ...]
    frames: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray


def align(truth: Poses, estimate: Poses) -> Aligned:
    """Match ``estimate`` to ``truth`` by marker name and frame number.

    Markers: the estimate's, in its order (a marker the truth lacks is a ``ValueError``: it
    cannot be scored); the truth may hold more (a body truth scores an arm estimate). Frames:
    the truth's; a frame the estimate lacks is all NaN there (it counts as failed), frames only
    the estimate has are dropped. Both are re-rooted at the estimate's first marker (its
    skeleton's root), so a pelvis-rooted truth scores a shoulder-rooted arm.
    """
    missing = [m for m in estimate.markers if m not in truth.markers]
    if missing:
        raise ValueError(f"the truth has no marker(s) {', '.join(missing)}")
    markers = tuple(estimate.markers)
    t_idx = [truth.markers.index(m) for m in markers]
    frames = np.asarray(truth.frames, dtype=int)
    t_xyz = np.asarray(truth.xyz, dtype=float)[:, t_idx]
    e_xyz = np.full_like(t_xyz, np.nan)
    row = {int(f): i for i, f in enumerate(estimate.frames)}
    for i, f in enumerate(frames):
        j = row.get(int(f))
        if j is not None:
            e_xyz[i] = estimate.xyz[j]
    return Aligned(markers, frames, t_xyz - t_xyz[:, :1], e_xyz - e_xyz[:, :1])


def score(
    truth: np.ndarray,
    estimate: np.ndarray,
    parents: np.ndarray,
    *,
    fps: float | None = None,
    near: float = NEAR_PLANE,
) -> dict[str, float]:
    """Every metric of this module at once, for tables and reports (JSON-able floats)."""
    signs = wrong_sign_fraction(truth, estimate, parents, near=near)
    return {
        "mpjpe_mm": mpjpe_mm(truth, estimate),
        "mpjpe_reflected_mm": mpjpe_reflected_mm(truth, estimate),
        "wrong_sign_fraction": signs.fraction,
        "sign_segment_frames": float(signs.counted),
        "failed_fraction": failed_fraction(estimate),
        "smoothness": smoothness(estimate, fps),
        "smoothness_truth": smoothness(truth, fps),
    }
