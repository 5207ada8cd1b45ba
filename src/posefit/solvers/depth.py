"""The prior depth curve of a pinhole root whose depth no rule gives (``min_feasible``).

At a few metres perspective barely tells depth: a whole body nearer the camera with its
segments tilted out of the image plane reprojects as well as the true pose, so a free
per-frame root depth drifts (2-8x on a side view at 5 m). What the image does tell is the
apparent size: no segment can look longer than it is, so at every frame the weak-perspective
scale f / Z_root is at least each segment's projected length over its true length. This
module turns that per-frame lower bound into a smooth depth curve:

1. per frame, the largest temporally smoothed, noise-lowered ratio l' / L over the segments
   (as the sequence's ``min_feasible`` scale, frame by frame), each segment read on its
   child's ray (:func:`per_frame_scale`);
2. a smooth soft upper envelope of those values (:func:`upper_envelope`: a frame whose
   segments all leave the image plane says little, so frames above the curve weigh more than
   frames below), smooth over ``half`` frames so that it follows a subject walking toward
   the camera but not the gait, turned into depth Z = f / s;
3. once a first reconstruction is known, again with every segment read at its parent's
   depth (the fit calls this twice): the near-side limbs look larger than the root's scale.

The level comes from the frames themselves, not from the sequence's ``min_feasible`` scale:
that one is a max over the sequence, so a subject who comes nearer once would set it for
every frame.

Like the scale it comes from, the curve is a bound: the farthest the root can be for the
segments to fit, so the depth it gives is an upper-bound-like estimate (nearer is possible
when no segment ever lies in the image plane).

Shapes: F frames, M markers, K = M - 1 segments; px, m.
"""

from __future__ import annotations

import numpy as np

from ..camera import backproject_pinhole, ray_distance
from ..model import Camera, Tracks
from .init import NOISE_MARGIN, smoothed_segment_vectors
from .scale_estimate import length_spikes
from .smoothing import local_quadratic

ENVELOPE_P = 0.4  # weight of a frame above the envelope is 1 - this: a soft upper quantile
# A root that stays within this share of its longest segment's image length (or within 3 of
# its own pixel noise) is taken to stay at one depth: a pendulum's pivot, a shoulder.
STATIC_SHARE = 0.05


def root_stays_put(uv: np.ndarray, parents: np.ndarray) -> bool:
    """Whether the root of ``uv`` (F, M, 2) px, NaN where unseen, keeps its place in the
    image: 95 % of its sightings within ``STATIC_SHARE`` of the median image length of its
    longest segment from its median position, or within 3 sigma of its own noise (from its
    second differences). Such a root (the seed's precondition 3, a point that does not move
    along the optical axis) is held at one depth: the apparent-size curve, made for a
    subject who walks toward the camera, would follow the segments' tilts instead (a
    pendulum's pivot moved 10 % with its swing)."""
    root = uv[:, 0]
    ok = np.isfinite(root).all(axis=1)
    if ok.sum() < 5:
        return False
    pts = root[ok]
    spread = float(np.percentile(np.linalg.norm(pts - np.median(pts, axis=0), axis=1), 95))
    first = parents == 0
    seg = np.linalg.norm(uv[:, 1:][:, first] - root[:, None], axis=-1)  # (F, K0) px
    longest = np.max(np.where(np.isfinite(seg), seg, 0.0), axis=1)[ok]
    if not (longest > 0).any():
        return False
    size = float(np.median(longest[longest > 0]))
    d2 = np.diff(pts, n=2, axis=0)
    sigma = 1.4826 * float(np.median(np.abs(d2))) / np.sqrt(6.0) if len(d2) else 0.0
    return spread <= max(STATIC_SHARE * size, 3.0 * sigma)


REACH_SLACK = 0.03  # relative excess over a marker's reach from the root that is tolerated
REACH_FRAMES = 0.05  # share of the frames (at least MIN_REACH_FRAMES) that must exceed it
MIN_REACH_FRAMES = 5


def reach_of(parents: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(M,) m: each marker's reach from the root, the sum of the segment lengths between
    them (``parents`` (K,), ``lengths`` (K,) m; a parent comes before its children)."""
    reach = np.zeros(len(parents) + 1)
    for k, parent in enumerate(parents):
        reach[k + 1] = reach[parent] + lengths[k]
    return reach


def beyond_reach(
    uv: np.ndarray,
    depth: np.ndarray,
    camera: Camera,
    parents: np.ndarray,
    lengths: np.ndarray,
    noise_px: float,
    weight: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Markers farther from the root than their reach, with the root at ``depth`` (F,) m on
    its pixel's ray: (over (F, K) bool, ratio (F, K) distance over reach). ``uv`` (F, M, 2)
    px, undistorted; the distance is the root's from the marker's pixel ray, a lower bound
    on their distance whatever the marker's depth; ``noise_px`` widens the tolerance, and
    ``weight`` (F, M), the tracks' confidences, widens it by 1 / sqrt(w) as the fit reads
    them (see :func:`pair_weight`)."""
    reach = reach_of(parents, lengths)
    root = backproject_pinhole(uv[:, 0], np.asarray(depth, dtype=float), camera)  # (F, 3) m
    dist = ray_distance(root[:, None], uv[:, 1:], camera)  # (F, K) m
    metres_per_px = np.asarray(depth, dtype=float)[:, None] / np.sqrt(camera.fx * camera.fy)
    w = None if weight is None else pair_weight(weight)
    return over_reach(dist, reach[1:], noise_px, metres_per_px, w)


def pair_weight(weight: np.ndarray) -> np.ndarray:
    """(F, K): the lesser of the root's and each other marker's weight ``weight`` (F, M)."""
    w = np.asarray(weight, dtype=float)
    return np.minimum(w[:, :1], w[:, 1:])


def weighted_noise(noise_px: float, weight: np.ndarray) -> np.ndarray:
    """px: the noise of detections of ``weight`` (any shape, 0..1) where a weight-1 one has
    ``noise_px``: ``noise_px / sqrt(w)``, as the fit's weighted squares read a weight."""
    return noise_px / np.sqrt(np.clip(np.asarray(weight, dtype=float), 1e-6, 1.0))


def over_reach(
    dist: np.ndarray,
    reach: np.ndarray,
    noise_px: float,
    metres_per_px: np.ndarray,
    weight: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(over (F, K) bool, ratio (F, K)): ``dist`` (F, K) m over ``reach`` (K,) m beyond the
    slack and four times the noise ``noise_px`` at ``metres_per_px`` (F, 1), the noise of a
    marker of ``weight`` (F, K) (its pair's, :func:`pair_weight`; None: 1) taken as
    ``noise_px / sqrt(weight)``: the fit's reading of a weight (20 % of a walk's detections
    6 px off and weighted 0.1 passed for a subject moving in depth)."""
    spread = noise_px
    if weight is not None:
        spread = weighted_noise(noise_px, weight)
    with np.errstate(invalid="ignore"):
        ratio = dist / reach[None]
        limit = 1.0 + REACH_SLACK + 4.0 * spread * metres_per_px / reach[None]
        over = np.nan_to_num(ratio - limit, nan=-1.0) > 0
    return over, ratio


def out_of_reach_frames(over: np.ndarray) -> np.ndarray | None:
    """Frame indices where ``over`` (F, K) has a marker beyond its reach, if they are a
    stretch worth a word (``REACH_FRAMES`` of the frames, at least ``MIN_REACH_FRAMES``);
    None otherwise."""
    frames = np.flatnonzero(over.any(axis=1))
    if frames.size < max(MIN_REACH_FRAMES, REACH_FRAMES * over.shape[0]):
        return None
    return frames


def image_noise_px(tracks: Tracks) -> float:
    """px: the per-coordinate noise of ``tracks`` from the residuals of a local quadratic in
    time over 7 frames (robust: median absolute deviation), as the fit estimates it from
    its segments (:func:`posefit.solvers.init.depth_evidence`)."""
    sm = local_quadratic(tracks.uv, tracks.frames, 3)
    r = (tracks.uv - sm)[np.isfinite(tracks.uv - sm)]
    if r.size < 8:
        return 0.0
    return 1.4826 * float(np.median(np.abs(r - np.median(r)))) / np.sqrt(1.0 - 1.0 / 3.0)


def per_frame_scale(
    tracks: Tracks,
    parents: np.ndarray,
    lengths: np.ndarray,
    half: int = 4,
    depth_gain: np.ndarray | None = None,
    camera: Camera | None = None,
) -> np.ndarray:
    """(F,) px/m: per frame the largest smoothed, noise-lowered l' / L (NaN where no segment
    is measurable), the frame's lower bound on the weak-perspective scale at the root.

    With a pinhole ``camera`` each segment is read on its child's ray: its parent, at depth
    Z on its own pixel's ray r (r_z = 1), lies Z |r| sin θ from the child's ray (θ the angle
    between the two rays), and that is at most L, with equality where the segment is
    perpendicular to the child's ray. So f |r| sin θ / L bounds f / Z from below exactly,
    where the image length over L (weak perspective) overstates it for a segment off the
    optical axis tilted toward the camera (the CMU walk's shank at the image's bottom edge:
    up to 7 % over its parent's scale, the root put that much too near).

    ``depth_gain`` (F, K): Z of each segment's parent over Z of the root, from a first
    reconstruction. A segment on the near side of the body looks larger than one at the
    root's depth (3 % for 0.15 m at 5 m; a front knee 0.45 m nearer on the CMU walk: 9 %),
    which the max would otherwise pick; times the gain its ratio is the root's scale again."""
    raw = tracks.uv[:, 1:, :] - tracks.uv[:, parents, :]
    # a detection far off in one frame would pull the root that frame's way (a wrist 1,000
    # px off: the synthetic arm at 4 m came out at 3.2 m), so it weighs nothing here
    spikes = length_spikes(np.linalg.norm(raw, axis=-1))
    sm = smoothed_segment_vectors(tracks, parents, max(half, 2), np.where(spikes, 0.0, 1.0))
    resid = (raw - sm)[np.isfinite(raw - sm).all(axis=-1)]
    sigma = 0.0
    if resid.size >= 8:
        n = 2 * max(half, 2) + 1
        hat = 3 * (3 * n**2 - 7) / (4 * n * (n**2 - 4))  # centre weight of the quadratic fit
        sigma = 1.4826 * float(np.median(np.abs(resid))) * np.sqrt(hat / (1 - hat))
    length = np.linalg.norm(sm, axis=-1)
    lowered = length - NOISE_MARGIN * sigma  # px
    if camera is None or camera.model != "pinhole":
        ratio = lowered / lengths
    else:
        at = tracks.uv[:, parents, :]
        rp = backproject_pinhole(at, 1.0, camera)
        rc = backproject_pinhole(at + sm, 1.0, camera)
        # |rp| sin θ, θ the angle between the rays of the parent and the child
        off = np.linalg.norm(np.cross(rp, rc), axis=-1) / np.linalg.norm(rc, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.sqrt(camera.fx * camera.fy) * off / lengths * (lowered / length)
    if depth_gain is not None:
        ratio = ratio * depth_gain
    ratio = np.where(np.isfinite(ratio), ratio, -np.inf)
    out = ratio.max(axis=1)
    return np.where(np.isfinite(out) & (out > 0), out, np.nan)


def upper_envelope(values: np.ndarray, half: float, p: float, iterations: int = 30) -> np.ndarray:
    """(F,) a smooth curve over ``values`` (F,), NaN allowed, that most of them lie under.

    Asymmetric least squares (Eilers' baseline smoother turned upside down): minimise
    ``Σ w (v - e)² + μ Σ (Δ²e)²`` with ``w = 1 - p`` where ``v`` lies above ``e`` and ``p``
    below, reweighted until the sides stop changing. ``μ = (half / 2)⁴`` puts the smoother's
    half-power period at about π ``half`` frames: slower changes are followed. Where the values say
    little (a stretch far below the rest), the curve keeps its level and slope instead of
    following them down: the penalty on curvature carries it across.
    """
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    F = len(values)
    ok = np.isfinite(values)
    v = np.where(ok, values, 0.0)
    D = sparse.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(F - 2, F))
    P = (half / 2.0) ** 4 * (D.T @ D)
    w = np.where(ok, 0.5, 0.0)
    e = np.full(F, np.nanmedian(values))
    for _ in range(iterations):
        e = spsolve((sparse.diags(w) + P).tocsc(), w * v)
        w_new = np.where(ok, np.where(v > e, 1.0 - p, p), 0.0)
        if np.array_equal(w_new, w):
            break
        w = w_new
    return e


def depth_curve(
    tracks: Tracks,
    parents: np.ndarray,
    lengths: np.ndarray,
    focal: float,
    scale: float,
    half: int,
    rel_depth: np.ndarray | None = None,
    z_prev: np.ndarray | None = None,
    camera: Camera | None = None,
) -> np.ndarray:
    """(F,) m: the prior root depth per frame (see the module docstring). ``focal``: px
    (sqrt(fx fy)); ``scale``: the sequence's weak-perspective scale, px/m, used alone (the
    constant f / scale) when ``half`` is 0, there are fewer than 5 frames or no segment is
    measurable; ``half``: frames of smoothing (frame gaps are not stretched); ``rel_depth``
    (F, K) m: each segment's parent's depth minus the root's in a first reconstruction whose
    root depth was ``z_prev`` (F,) m (corrects the near-side bias, see
    :func:`per_frame_scale`); ``camera``: the pinhole, to read each segment on its child's
    ray."""
    F = tracks.n_frames
    if half <= 0 or F < 5:
        return np.full(F, focal / scale)
    gain = None
    if rel_depth is not None and z_prev is not None:
        gain = np.clip(1.0 + rel_depth / z_prev[:, None], 0.5, 2.0)
    s_t = per_frame_scale(tracks, parents, lengths, depth_gain=gain, camera=camera)
    if not np.isfinite(s_t).any():
        return np.full(F, focal / scale)
    env = upper_envelope(s_t, half, ENVELOPE_P)
    env = np.clip(env, 1e-3 * np.nanmax(s_t), None)
    return focal / env


__all__ = [
    "beyond_reach",
    "depth_curve",
    "image_noise_px",
    "out_of_reach_frames",
    "over_reach",
    "per_frame_scale",
    "reach_of",
    "root_stays_put",
]
