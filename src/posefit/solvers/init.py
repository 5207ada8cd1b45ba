"""Everything the fit starts from: the scale, filled-in image tracks, and the two candidate
3D directions of every segment in every frame (its two depth-sign branches).

Shapes: F frames, M markers, K = M - 1 segments; pixels and metres as in :mod:`posefit.model`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import backproject_pinhole
from ..model import Camera, Config, Tracks
from ..scale import (
    ScaleEstimate,
    bound_lengths,
    closed_form_scale,
    projected_lengths,
    segment_index,
)
from ..skeleton import segment_vectors
from .scale_estimate import (
    length_spikes,
    mixture_scale,
    peak_ratios,
    smoothed_lengths,
    standard_error,
)
from .smoothing import local_quadratic

NOISE_MARGIN = 2.0  # standard deviations taken off each smoothed projected length (old rule)
SCALE_SAFETY = 2.0  # standard errors taken off the min_feasible likelihood estimate
# Branch index 0 is sign +1 ("toward": the child nearer the camera, smaller Z), 1 is sign -1.
SIGNS = np.array([1, -1])


def fill_tracks(tracks: Tracks, parents: np.ndarray) -> np.ndarray:
    """(F, M, 2) px: ``tracks.uv`` (markers in skeleton order, ``parents`` (M-1,)) with
    every gap filled: the root by linear interpolation in frame number (constant beyond the
    ends), every other marker by interpolating its offset from its parent's (filled) track
    the same way, so a marker lost for a while moves on with the body. A marker never seen
    takes its parent's track (the root: the mean of the seen markers), so every candidate
    pose is finite; the fit then moves it."""
    # Offsets, not pixels: a marker hidden from some frame to the end (the far hip or
    # shoulder of a subject walking across a side-on view, behind the torso) held at its last
    # pixel was left behind by the body, and the segment to it read as stretched far beyond
    # its length: a poor start for the refinement, where nothing else holds that marker.
    uv = tracks.uv.copy()
    seen = tracks.observed
    t = tracks.frames.astype(float)
    for m in range(uv.shape[1]):  # parents before their children (topological order)
        ok = seen[:, m]
        if ok.all():
            continue
        if not ok.any():
            if m:
                uv[:, m] = uv[:, parents[m - 1]]
            else:
                with np.errstate(invalid="ignore"):
                    mean = np.nanmean(np.where(seen[..., None], tracks.uv, np.nan), axis=1)
                uv[:, 0] = _fill_rows(mean, t)
            continue
        base = uv[:, parents[m - 1]] if m else np.zeros_like(uv[:, 0])
        off = tracks.uv[ok, m] - base[ok]
        for c in range(2):
            uv[:, m, c] = base[:, c] + np.interp(t, t[ok], off[:, c])
    return uv


def _fill_rows(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Interpolate NaN rows of ``values`` (F, D) over ``t``; all-NaN becomes zeros."""
    ok = np.isfinite(values).all(axis=1)
    if not ok.any():
        return np.zeros_like(values)
    return np.stack([np.interp(t, t[ok], values[ok, c]) for c in range(values.shape[1])], axis=1)


def smoothed_segment_vectors(
    tracks: Tracks, parents: np.ndarray, half: int, weights: np.ndarray | None = None
) -> np.ndarray:
    """(F, K, 2) px: each segment's image vector fitted by a local quadratic in time over
    frames within ``half`` frame numbers (a Savitzky-Golay filter that respects gaps and
    missing points), weighted by ``weights`` (F, K) if given; NaN where fewer than 5 points
    are available.

    A quadratic through a smooth peak keeps the peak's height (to fourth order), so the
    projected length of a segment passing the image plane is kept while the pixel noise of a
    single frame is averaged down (by about 2x for ``half = 4``).
    """
    a = tracks.uv[:, 1:, :] - tracks.uv[:, parents, :]
    return local_quadratic(a, tracks.frames, half, weights)


def estimate_scale(
    tracks: Tracks, config: Config, half: int, steady: bool = False
) -> tuple[ScaleEstimate, list[str], dict]:
    """The orthographic scale (px/m), or for a pinhole camera the weak-perspective f / Z_root
    that sets the initial root depth, as ``config.scale`` states.

    ``min_feasible`` is made robust: the plain max of l'/L over all segment-frames is biased
    up by noise (it picks the noisiest short segment). Here each segment's image length is
    smoothed in time (:func:`~posefit.solvers.scale_estimate.smoothed_lengths`, ``half``
    frames either side; 0 keeps the plain max), its peak is lowered by the expected excess
    of a max over its near-peak frames, and the segments' peaks are combined by likelihood
    (:mod:`posefit.solvers.scale_estimate`), so one overshooting segment no longer sets the
    scale. The pixel noise comes from the residuals of :func:`smoothed_segment_vectors`.
    The lengths read are :func:`~posefit.scale.bound_lengths` (for a pinhole camera, a
    segment from the root read on its child's ray). ``steady``: a pinhole root that keeps
    one depth (:func:`~posefit.solvers.depth.root_stays_put`); ``min_feasible`` then reads
    the segments from the root alone, since a segment farther out, read at the root's depth,
    bounds nothing: a forearm 0.3 m nearer the camera than a shoulder 3 m away looks 10 %
    longer (an arm's shoulder put 8 % too near).
    Reported: ``plain_max``, ``lowered_max`` (the former rule: smoothed, 2 sigma off, max),
    ``segment_peaks`` (px/m per segment) and the noise. Returns the estimate, warnings and
    report facts.
    """
    skeleton = config.skeleton
    spec = config.scale
    bounds = bound_lengths(tracks, skeleton, config.camera)
    if steady and spec.source == "min_feasible" and config.camera.model == "pinhole":
        bounds[:, skeleton.parents != 0] = np.nan
    est = closed_form_scale(
        tracks, skeleton, spec, config.camera, source=config.source, bounds=bounds
    )
    warnings: list[str] = []
    facts: dict = {"rule": spec.source, "closed_form": est.scale, "detail": est.detail}
    if (
        config.camera.model == "pinhole"
        and spec.source in ("segment_in_plane", "widest_segment")
        and spec.segment is not None
        and spec.segment[0] != skeleton.root
    ):
        # the root is put at the named segment's parent's depth (a forearm's elbow 0.3 m
        # nearer than the shoulder at 2.5 m: the root depth 13 % short, 122-134 mm, silent)
        p, c = spec.segment
        warnings.append(
            f"[scale] {spec.source} names {p}-{c}, which does not start at the root "
            f"{skeleton.root}: through the pinhole the rule gives {p}'s depth and the root "
            f"is put there, off by however much nearer or farther {p} is; name a segment "
            "from the root, or give [camera] root_depth"
        )
    smooth = half > 0 and tracks.n_frames >= 5
    if spec.source == "widest_segment" and smooth:
        est = _smoothed_widest(tracks, config, half, est, facts, bounds)
    if spec.source == "min_feasible":
        plain = est.scale
        if smooth:
            sm_len, sigma, lowered = _smoothed_lengths(tracks, config, half, facts, bounds)
            if np.isfinite(lowered).any():
                facts["lowered_max"] = float(np.nanmax(lowered))
            r, e, at = peak_ratios(sm_len, skeleton.lengths, sigma, half)
            if np.isfinite(r).any():
                s_ml, k = mixture_scale(r, e)
                se = standard_error(s_ml, r, e)
                facts.update(likelihood_scale=s_ml, standard_error=se)
                # err low: a scale too large by 0.5 % hides plane passings from the sign
                # stage (body17 at 1 px: 27 -> 55 mm), one too small by 1 % costs little
                s_ml -= SCALE_SAFETY * se
                i = int(at[k])
                seg = skeleton.segments[k]
                names = [f"{g.parent}-{g.child}" for g in skeleton.segments]
                facts["segment_peaks"] = {
                    name: float(v) for name, v in zip(names, r, strict=True) if np.isfinite(v)
                }
                facts["combined_by"] = "mixture likelihood of the segments' peaks"
                est = ScaleEstimate(
                    s_ml,
                    "min_feasible",
                    f"smallest feasible after temporal smoothing (±{half} frames), the "
                    f"segments' peaks combined by likelihood, nearest {seg.parent}-{seg.child} "
                    f"at frame {tracks.frames[i]} (a lower-bound style estimate)",
                    int(tracks.frames[i]),
                )
        facts.update(plain_max=plain, smoothing_half_window=half, detail=est.detail)
        if config.camera.model == "orthographic":
            warnings.append(
                "scale is a lower bound (smallest feasible): no segment was known to lie in "
                "the image plane; give [camera] scale or a [scale] rule if you know better"
            )
    facts["scale"] = est.scale
    return est, warnings, facts


def _smoothed_lengths(
    tracks: Tracks, config: Config, half: int, facts: dict, bounds: np.ndarray
) -> tuple[np.ndarray, float, np.ndarray]:
    """(F, K) px every segment's length ``bounds`` (F, K) px (its image length, or the
    pinhole's :func:`~posefit.scale.bound_lengths`) smoothed in time (spikes dropped, never
    above its longest raw length), the pixel noise of one smoothed vector component (from the
    residuals of :func:`smoothed_segment_vectors`) and (F, K) the former rule's ratios
    (smoothed length less ``NOISE_MARGIN`` noise, over the length); the noise and the spikes
    dropped go to ``facts``."""
    skeleton = config.skeleton
    parents = skeleton.parents
    sm = smoothed_segment_vectors(tracks, parents, half)
    raw = tracks.uv[:, 1:, :] - tracks.uv[:, parents, :]
    resid = (raw - sm)[np.isfinite(raw - sm).all(axis=-1)]
    sigma = 0.0
    if resid.size >= 8:
        n = 2 * half + 1  # centre weight of a quadratic Savitzky-Golay filter
        hat = 3 * (3 * n**2 - 7) / (4 * n * (n**2 - 4))
        sigma = 1.4826 * float(np.median(np.abs(resid))) * np.sqrt(hat / (1 - hat))
    # the old rule: each segment's ratio less NOISE_MARGIN of its own noise, max over
    # everything; still 6 % too large at 1 px on body17 (the noisiest peak wins)
    lowered = (np.linalg.norm(sm, axis=-1) - NOISE_MARGIN * sigma) / skeleton.lengths
    facts["noise_px_per_component"] = sigma
    raw_len = bounds.copy()
    spikes = length_spikes(raw_len)
    raw_len[spikes] = np.nan
    if spikes.any():
        facts["length_spikes_dropped"] = int(spikes.sum())
    # a smoothed peak above every raw length is the smoothing's, not the segment's
    top = np.max(np.where(np.isfinite(raw_len), raw_len, -np.inf), axis=0)
    # (np.minimum: a frame the smoothing leaves unknown stays unknown; np.fmin gave it the
    # longest raw length of the clip, the noisiest: 7 % on a walk with every 4th frame absent)
    return np.minimum(smoothed_lengths(raw_len, tracks.frames, half), top), sigma, lowered


def _smoothed_widest(
    tracks: Tracks,
    config: Config,
    half: int,
    est: ScaleEstimate,
    facts: dict,
    bounds: np.ndarray,
) -> ScaleEstimate:
    """``widest_segment`` read on the segment's smoothed length: the seed's rule takes the
    noisiest maximum of all (a pendulum seen from the side: its scale 0.6 % too large at
    1 px, 172 mm against 7.6 with the true scale, since a scale even 0.5 % too large hides
    plane passings). The smoothed peak is lowered by the expected excess of a max over its
    near-peak frames and, like ``min_feasible``, by ``SCALE_SAFETY`` of its standard error.
    (``segment_in_plane`` stays one frame's raw length: its noise is not biased, and the
    smoothing flattened a fast segment's sharp in-plane peak, a double pendulum's second
    link 1.8 % short: 196 mm, against 67 read raw.)"""
    skeleton = config.skeleton
    k = segment_index(skeleton, config.scale.segment)
    sm_len, sigma, _ = _smoothed_lengths(tracks, config, half, facts, bounds)
    r, e, at = peak_ratios(sm_len[:, [k]], skeleton.lengths[[k]], sigma, half)
    scale = float(r[0] - SCALE_SAFETY * e[0])
    if not np.isfinite(scale) or not scale > 0:
        return est
    facts["smoothed_rule"] = scale
    detail = (
        f"{est.detail}; its smoothed peak, less the noise's excess (±{half} frames), "
        f"{est.scale:.6g} read raw"
    )
    return ScaleEstimate(scale, est.source, detail, int(tracks.frames[int(at[0])]))


def segment_vectors_of(points: np.ndarray, parents: np.ndarray) -> np.ndarray:
    return points[:, 1:, :] - points[:, parents, :]


def candidate_directions(planar: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(F, K, 2, 3) unit directions of both depth branches from in-plane extents.

    ``planar``: (F, K, 2) m. Where a segment looks longer than it is (noise, slip, a scale
    too small), it is put in the image plane (depth 0) at its image direction: the closed
    form's cos α > 1 becomes the nearest consistent direction, not a hole.
    """
    c = planar / lengths[None, :, None]
    n = np.linalg.norm(c, axis=-1, keepdims=True)
    c = np.where(n > 1.0, c / np.where(n > 0, n, 1.0), c)
    dz = np.sqrt(np.clip(1.0 - (c**2).sum(-1), 0.0, None))
    out = np.empty((*c.shape[:2], 2, 3))
    out[..., :2] = c[:, :, None, :]
    out[..., 0, 2] = -dz  # toward the camera: the child has the smaller Z
    out[..., 1, 2] = dz
    return out


def branch_directions(D: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """(F, K, 3) the branch ``signs`` (F, K) choose (+1: branch 0) of the candidate
    directions ``D`` (F, K, 2, 3) (:func:`candidate_directions`)."""
    idx = np.where(signs > 0, 0, 1)
    return np.take_along_axis(D, idx[:, :, None, None], axis=2)[:, :, 0]


def ray_sphere(
    uv: np.ndarray, P: np.ndarray, length: np.ndarray | float, camera: Camera
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the ray of pixel ``uv`` (..., 2) px meets the sphere of radius ``length`` (m)
    around ``P`` (..., 3) m, camera axes: the ray ``t q`` with ``q`` (..., 3) at depth 1, and
    the two ``t`` (..., ) nearer and farther, which are the points' camera Z. Where the ray
    misses the sphere both are the ``t`` of the ray's point nearest ``P``."""
    q = backproject_pinhole(uv, 1.0, camera)
    qq = (q * q).sum(-1)
    qp = (q * P).sum(-1)
    disc = qp**2 - qq * ((P * P).sum(-1) - np.asarray(length) ** 2)
    root = np.sqrt(np.clip(disc, 0.0, None))
    return q, (qp - root) / qq, (qp + root) / qq


def perspective_chain(
    uv_filled: np.ndarray,
    seen: np.ndarray,
    root_xyz: np.ndarray,
    parents: np.ndarray,
    lengths: np.ndarray,
    camera: Camera,
    signs: np.ndarray,
    fallback: np.ndarray,
) -> np.ndarray:
    """(F, K, 3) unit directions for a pinhole camera: each child on its pixel's ray at its
    segment's length from its parent, on the side ``signs`` (F, K) asks for (+1: the nearer
    intersection along the ray). Where the ray misses the sphere, the point of the ray
    nearest the parent; where the child is unseen, ``fallback`` (F, K, 3) unit directions.

    Hints give the depth order in camera Z, the signs here the order along the ray; the two
    agree except where both intersections lie on one side of the parent's camera Z (a
    segment nearly perpendicular to its ray off the optical axis): such hints are not used
    (:func:`posefit.solvers.hints.uninformative_hints`)."""
    F, K = signs.shape
    pos = np.zeros((F, K + 1, 3))
    pos[:, 0] = root_xyz
    out = np.empty((F, K, 3))
    for k in range(K):
        P = pos[:, parents[k]]
        q, near, far = ray_sphere(uv_filled[:, k + 1], P, lengths[k], camera)
        lam = np.where(signs[:, k] > 0, near, far)
        d = lam[:, None] * q - P
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        d = np.where(n > 1e-12, d / np.where(n > 0, n, 1.0), fallback[:, k])
        d = np.where(seen[:, k + 1, None], d, fallback[:, k])
        out[:, k] = d
        pos[:, k + 1] = P + lengths[k] * d
    return out


def projected_ratio(tracks: Tracks, config: Config) -> np.ndarray:
    """(F, K) l'/L in px per metre (NaN if unseen), the closed form's per-segment scales."""
    return projected_lengths(tracks, config.skeleton) / config.skeleton.lengths


__all__ = [
    "SIGNS",
    "candidate_directions",
    "estimate_scale",
    "fill_tracks",
    "perspective_chain",
    "projected_ratio",
    "segment_vectors",
    "smoothed_segment_vectors",
]


TAU_FACTOR = 2.0  # plane band in units of the |z| noise gives an in-plane segment
TAU_MIN = 0.15  # floor of the plane band (|z| of the unit direction)
SG_HALF = 3  # half-window of the smoothing that measures depth evidence and noise
SG_CENTRE = 1 / 3  # hat value at the centre of a 7-point quadratic fit (weights -2..7../21)


@dataclass(frozen=True)
class ImageEvidence:
    """What :func:`depth_evidence` reads from the image alone, the same in every sign pass:
    ``raw`` (F, K, 2) px segment vectors of the filled tracks, ``sm`` (F, K, 2) px their
    temporal smoothing (raw where it has none), ``w_seg`` (F, K) the segments' weights (0
    where a marker is unseen) and ``sigma_seg`` px, the noise of one vector component."""

    raw: np.ndarray
    sm: np.ndarray
    w_seg: np.ndarray
    sigma_seg: float


def image_evidence(
    tracks: Tracks, uv_filled: np.ndarray, parents: np.ndarray, robust_px: float | None = None
) -> ImageEvidence:
    """The pass-independent part of :func:`depth_evidence` (``robust_px``: one Huber
    reweighting of the smoothing, so that outlier detections do not pass for depth)."""
    raw = segment_vectors_of(uv_filled, parents)
    seen = tracks.observed[:, 1:] & tracks.observed[:, parents]
    w_seg = np.where(seen, np.minimum(tracks.weight[:, 1:], tracks.weight[:, parents]), 0.0)
    sm = smoothed_segment_vectors(tracks, parents, SG_HALF, w_seg)
    if robust_px is not None:
        r = np.linalg.norm(raw - sm, axis=-1)
        r = np.where(np.isfinite(r), r, 0.0)
        w_seg = w_seg * np.minimum(1.0, robust_px / np.maximum(r, 1e-12))
        sm = smoothed_segment_vectors(tracks, parents, SG_HALF, w_seg)
    ok = np.isfinite(sm).all(axis=-1)
    resid = (raw - sm)[ok & seen]
    if resid.size >= 8:
        mad = np.median(np.abs(resid - np.median(resid, axis=0)))
        sigma_seg = 1.4826 * mad / np.sqrt(1 - SG_CENTRE)  # px, per component of a segment
    else:
        sigma_seg = 0.0
    return ImageEvidence(raw, np.where(ok[..., None], sm, raw), w_seg, float(sigma_seg))


def depth_evidence(
    image: ImageEvidence,
    lengths: np.ndarray,
    sx: np.ndarray,
    sy: np.ndarray,
    model_cos: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """How far out of the image plane each segment is, and how well that is known.

    ``image``: :func:`image_evidence`; ``sx``, ``sy``: (F, K) px per metre in x and y at each
    segment's parent (orthographic: the scale; pinhole: fx / Z, fy / Z). Returns ``mag``
    (F, K) ``|z|`` of the unit direction from the temporally smoothed image vectors, ``tau``
    (K,) the band around the plane where the sign cannot be read (twice the ``|z|`` that
    noise alone gives an in-plane segment, sqrt(2 noise)), ``cos_obs`` (F, K) the
    unsmoothed in-plane length over true length and ``cos_w`` (F, K) its weight (1 / noise
    variance, 0 where unobserved), and the pixel noise ``sigma_px`` estimated from the
    residuals of the smoothing (robust: median absolute deviation). ``model_cos`` (K,) or
    scalar: cosine noise of the reading itself (a pinhole read by weak perspective), added
    in quadrature to the pixel noise in ``cos_w``.
    """
    sigma_seg = image.sigma_seg
    planar = image.sm / np.stack([sx, sy], axis=-1)
    mag = np.abs(candidate_directions(planar, lengths)[:, :, 0, 2])
    s_mean = np.mean(np.sqrt(sx * sy), axis=0)  # (K,)
    dc = sigma_seg * np.sqrt(SG_CENTRE) / (s_mean * lengths)  # noise of cos α, smoothed
    tau = np.clip(TAU_FACTOR * np.sqrt(2 * dc), TAU_MIN, 0.7)
    cos_obs = np.linalg.norm(image.raw / np.stack([sx, sy], axis=-1), axis=-1) / lengths
    dc_raw = np.maximum(np.hypot(sigma_seg / (s_mean * lengths), model_cos), 1e-3)
    cos_w = image.w_seg / dc_raw**2
    return mag, tau, cos_obs, cos_w, float(sigma_seg / np.sqrt(2))
