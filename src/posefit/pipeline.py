"""The solve pipeline, files kept out: tracks + config -> :class:`posefit.model.Result`."""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any, Literal

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.signal import find_peaks

from .camera import (
    backproject_pinhole,
    distort_points,
    from_square_pixels,
    ray_distance,
    square_pixels,
    to_square_pixels,
    undistort_points,
)
from .errors import InputError, SolveError
from .model import Config, Result, Tracks
from .scale import focal_px, stated_depth
from .solvers.depth import (
    beyond_reach,
    out_of_reach_frames,
    over_reach,
    pair_weight,
    reach_of,
    weighted_noise,
)
from .solvers.limits import path_segments

log = logging.getLogger("posefit")

Method = Literal["optimize", "naive"]


def prepare_tracks(tracks: Tracks, config: Config) -> Tracks:
    """Select the skeleton's markers in skeleton order and undistort them.

    A marker of the config that the tracks never name is a marker never seen (the solvers
    leave it empty, and what lies beyond it, with a warning), unless the tracks name markers
    the config does not use, or never name the root: then the names do not match, an
    :class:`InputError`. Markers the config does not use are dropped with a warning.
    """
    markers = config.skeleton.markers
    missing = [m for m in markers if m not in tracks.markers]
    unused = [m for m in tracks.markers if m not in markers]
    root = config.skeleton.root
    if missing and root in missing and not unused:
        # the names match; the root was never found (a tracker writes no rows for it)
        raise InputError(
            f"the root marker {root!r} has no rows in the tracks (never seen): the results "
            "are relative to it, so it must be seen; a root fixed out of view (a pivot above "
            "the frame) can be given as rows at its pixel position, negative or past the "
            f"image edge (the tracks have: {', '.join(tracks.markers)})",
            path=tracks.source,
        )
    if missing and (unused or root in missing):
        raise InputError(
            f"marker(s) of the config not in the tracks: {', '.join(missing)} "
            f"(the tracks have: {', '.join(tracks.markers)})",
            path=tracks.source,
        )
    if unused:
        log.warning("markers not in the config, ignored: %s", ", ".join(unused))
    selected = tracks.select(markers)
    # A weight-0 row is no observation (Tracks.observed): blanked here so that every stage
    # agrees (the naive method and the scale rules read the pixels, not the weights, and
    # reconstructed from them while saying the marker was never seen)
    seen = selected.weight > 0
    if not seen[:, 0].any() and np.isfinite(selected.uv[:, 0, 0]).any():
        raise InputError(
            f"the root marker {root!r} is never seen: its rows all have weight 0 (no "
            "observation); the results are relative to it, so it must be seen",
            path=tracks.source,
        )
    observed = np.where(seen[..., None], selected.uv, np.nan)
    uv = undistort_points(observed, config.camera)
    _check_undistortion(observed, uv, config)
    return Tracks(markers, selected.frames, uv, selected.weight, selected.time, tracks.source)


UNDISTORT_TOLERANCE_PX = 0.5  # distorting an undistorted point must give it back this close


def _check_undistortion(observed: np.ndarray, uv: np.ndarray, config: Config) -> None:
    """Warn where OpenCV's iterative undistortion did not invert the distortion: with
    coefficients that do not fit the image (k1 = -2, or 50 where 0.05 was meant) it returned
    points hundreds of pixels off, or the input unchanged, and the solve went on silently."""
    if config.camera.model != "pinhole" or not any(config.camera.distortion):
        return
    back = distort_points(uv, config.camera)
    err = np.linalg.norm(back - observed, axis=-1)
    bad = np.isfinite(observed).all(axis=-1) & ~(err <= UNDISTORT_TOLERANCE_PX)
    if bad.any():
        log.warning(
            "%s: camera.distortion: undistortion does not invert at %d of %d observations "
            "(distorted again they land up to %.0f px off): the coefficients do not fit "
            "this image (their order is k1, k2, p1, p2, k3)",
            config.source or "config",
            int(bad.sum()),
            int(np.isfinite(observed).all(axis=-1).sum()),
            float(np.nanmax(np.where(bad, err, np.nan))),
        )


def solve(tracks: Tracks, config: Config, method: Method = "optimize", **options: Any) -> Result:
    """Reconstruct root-relative 3D poses from ``tracks`` with ``method``.

    ``tracks``: :class:`posefit.Tracks` (:func:`posefit.load_tracks`, or built from arrays);
    ``config``: :class:`posefit.Config` (:func:`posefit.load_config` or
    :func:`posefit.parse_config`); ``method``: "optimize" (the fit) or "naive" (the seed's
    closed form). ``options`` override the config's ``[naive]`` or ``[fit]`` table for this
    call (keys as there, e.g. ``smoothness=10.0``). Returns a :class:`posefit.Result` whose
    arrays follow the skeleton's marker order (``result.poses.markers``; the tracks' own order
    may differ: ``tracks.select(result.poses.markers)`` lines them up). Raises
    :class:`posefit.InputError` or :class:`posefit.SolveError` (subclasses of
    :class:`posefit.PosefitError`, each with one clear message) for input it cannot solve.
    """
    if not isinstance(tracks, Tracks) or not isinstance(config, Config):
        raise TypeError(
            "solve(tracks, config): a posefit.Tracks (posefit.load_tracks) and a "
            f"posefit.Config (posefit.load_config), got {type(tracks).__name__} and "
            f"{type(config).__name__}"
        )
    return solve_prepared(prepare_tracks(tracks, config), config, method, **options)


def check_options(config: Config) -> None:
    """Check every option table of ``config`` (``[naive]``, ``[fit]``, ``[[limits]]``,
    ``[track]``), not only the chosen method's: a typo in another one's must not pass unseen
    (one config serves ``posefit track`` and both methods). Raises
    :class:`posefit.errors.ConfigError` naming the key."""
    from .config import parse_options
    from .solvers.naive import NaiveOptions

    parse_options(NaiveOptions, config.options.get("naive"), name="naive", source=config.source)
    if "fit" in config.options or "limits" in config.options:
        # Only then: importing the fit (casadi) costs a naive solve 0.4 s.
        from .solvers.fit import fit_options
        from .solvers.limits import parse_limits

        fit_options(config)
        parse_limits(config.options.get("limits"), config.skeleton, source=config.source)
    if "track" in config.options:
        from .video.track import track_options

        track_options(config)


def solve_prepared(
    prepared: Tracks, config: Config, method: Method = "optimize", **options: Any
) -> Result:
    """:func:`solve` on tracks that :func:`prepare_tracks` has already selected and undistorted."""
    start = time.perf_counter()
    check_options(config)
    if not config.skeleton.segments:
        raise SolveError(
            "the skeleton has no segment: nothing to reconstruct (a root alone is enough for "
            "posefit track, not for a solve)",
            path=config.source,
        )
    if not prepared.observed[:, 0].any():
        raise SolveError(
            f"the root marker {config.skeleton.root!r} is never seen: the results are relative "
            "to it, so nothing can be reconstructed (a root fixed out of view can be given as "
            "rows at its pixel position, negative or past the image edge)",
            path=prepared.source,
        )
    if method not in ("naive", "optimize"):
        raise ValueError(f"unknown method {method!r}: use 'optimize' or 'naive'")
    outer = config.camera
    prepared, config = square_pixel_problem(prepared, config)
    if method == "naive":
        from .solvers.naive import solve_naive

        result = solve_naive(prepared, config, **options)
        unseen = naive_unseen_warning(prepared, config, result)
        if unseen is not None:
            result.warnings.append(unseen)
    else:
        from .solvers.fit import solve_fit

        result = solve_fit(prepared, config, **options)
    result.wall_time_s = time.perf_counter() - start
    result.warnings += consistency_warnings(prepared, config, result)
    if config.camera is not outer:
        result.uv_fit = from_square_pixels(result.uv_fit, outer)
    missing = int((~prepared.observed).sum())
    if missing:
        result.info.setdefault("missing_observations", missing)
    return result


def square_pixel_problem(prepared: Tracks, config: Config) -> tuple[Tracks, Config]:
    """The same problem seen through square pixels where a pinhole camera's fx and fy
    differ: the tracks (and a reference distance's points, undistorted) mapped by
    :func:`posefit.camera.to_square_pixels`, the camera by
    :func:`posefit.camera.square_pixels`. The rays, hence the 3D, are the same; the solvers
    then need not carry two focal lengths through every image length they read (fy / fx =
    1.01 put an arm 131 mm off, noise-free, where fx = fy gave 0.1 mm). The result's
    ``uv_fit`` is mapped back to the camera's pixels; other pixel quantities the solvers
    report (the noise estimate, misfits in warnings, objectives) are the square pixels',
    within sqrt(fy / fx) of the camera's. A reference distance's points are undistorted
    here for any pinhole with distortion, fx = fy or not."""
    cam = config.camera
    if cam.model != "pinhole":
        return prepared, config
    spec = config.scale
    square = cam.fx != cam.fy
    if spec.points is not None and (square or any(cam.distortion)):
        # the reference points are pixels of the image, as the tracks were before
        # prepare_tracks undistorted them (a stick at 3 m through k1 = -0.3: 23 mm off)
        pts = undistort_points(np.asarray(spec.points, dtype=float), cam)
        if square:
            pts = to_square_pixels(pts, cam)
        spec = dataclasses.replace(spec, points=tuple(tuple(map(float, p)) for p in pts))
        config = dataclasses.replace(config, scale=spec)
    if not square:
        return prepared, config
    tracks = dataclasses.replace(prepared, uv=to_square_pixels(prepared.uv, cam))
    return tracks, dataclasses.replace(config, camera=square_pixels(cam))


def naive_unseen_warning(prepared: Tracks, config: Config, result: Result) -> str | None:
    """The warning for the marker-frames the closed form left empty because the marker, or
    one between it and the root, is unseen in that frame (the fit says as much of its own;
    the closed form said nothing, and its result had holes unexplained). Frames without the
    root and markers never seen are left out: the solver warns of those itself."""
    sk = config.skeleton
    seen = prepared.observed
    never = ~seen.any(axis=0)
    chain = ~seen  # (F, M): the marker or an ancestor unseen in the frame
    for k, p in enumerate(sk.parents):  # parents come before their children
        never[k + 1] |= never[p]
        chain[:, k + 1] |= chain[:, p]
    empty = ~np.isfinite(np.asarray(result.poses.xyz, dtype=float)).all(axis=-1)
    counted = empty & chain & seen[:, :1] & ~never[None, :]
    n = int(counted[:, 1:].sum())
    if not n:
        return None
    return (
        f"{n} marker-frame(s) unseen, or beyond a marker unseen in their frame: left empty "
        "(the closed form measures each depth from the parent's)"
    )


RULE_REFUTED = 1.5  # a segment this many times its length in the image refutes a scale rule


def _rule_contradiction(prepared: Tracks, config: Config, result: Result) -> str:
    """For a rule that lays a named segment in the image plane: the segment-frame that
    refutes it (looking ``RULE_REFUTED`` times its length or more at the rule's scale), as
    a sentence to append, or "" (a forearm along the line of sight at frame 0, seen from
    above, gave 5.7 px/m, 70 times too few, said only as a misfit of 39 px)."""
    spec = config.scale
    if spec.source not in ("segment_in_plane", "widest_segment") or spec.segment is None:
        return ""
    if result.scale is not None:
        s = float(result.scale)
    elif result.root_depth is not None and np.isfinite(result.root_depth).any():
        s = focal_px(config.camera) / float(np.nanmedian(result.root_depth))
    else:
        return ""
    sk = config.skeleton
    seg_px = np.linalg.norm(prepared.uv[:, 1:] - prepared.uv[:, sk.parents], axis=-1)
    ratio = seg_px / (s * sk.lengths)
    if not np.isfinite(ratio).any() or np.nanmax(ratio) < RULE_REFUTED:
        return ""
    i, k = np.unravel_index(int(np.nanargmax(ratio)), ratio.shape)
    seg = sk.segments[k]
    where = f"at frame {spec.frame}" if spec.source == "segment_in_plane" else "where widest"
    return (
        f"; at the rule's {s:.1f} px/m {seg.parent}-{seg.child} looks {ratio[i, k]:.1f} times "
        f"its length (frame {int(prepared.frames[i])}), so {spec.segment[0]}-"
        f"{spec.segment[1]} cannot lie in the image plane {where}: name another segment "
        "or frame, or give the scale"
    )


def consistency_warnings(prepared: Tracks, config: Config, result: Result) -> list[str]:
    """Warnings for a result that its own constraints allow but the input does not: the fit
    missing the markers by far more than the noise (the lengths, scale or root depth are
    wrong, e.g. not in metres or px/m), or markers behind a pinhole camera."""
    out = []
    err = reprojection_errors(prepared, result)
    noise = result.info.get("noise_px_estimate")
    misfit = False
    if result.method == "optimize" and np.isfinite(err).any() and noise is not None:
        # The median, so that a few outlier detections do not raise it.
        typical = float(np.nanmedian(err))
        if typical > max(5.0 * float(noise), 2.0):
            misfit = True
            if config.scale.source == "given":
                given = {
                    "orthographic": "[camera] scale (px per metre)",
                    "pinhole": "[camera] root_depth (metres)",
                }[config.camera.model]
            else:
                given = f'the scale of [scale] source = "{config.scale.source}"'
            out.append(
                f"the segment lengths and {given} do not fit the tracks: the fit misses the "
                f"markers by {typical:.1f} px (median; noise about {float(noise):.2f} px). "
                "Check both (lengths in metres?)" + _rule_contradiction(prepared, config, result)
            )
    shortest = _largest_image_share(prepared, config, result)
    if shortest is not None and shortest < STEEP_SHARE and config.scale.source in _STATED:
        given = {
            "orthographic": "[camera] scale (px per metre)",
            "pinhole": "[camera] root_depth (metres)",
        }[config.camera.model]
        if config.scale.source == "reference_distance":
            given = "the [scale] reference distance"
        # the data cannot refuse a scale too large (every segment can tilt out of the plane
        # to fit), so 50,000 px/m for a 465 px/m arm passed without a word
        out.append(
            f"with {given} no segment ever shows more than {shortest:.2f} of its length in the "
            f"image: all would point within {np.degrees(np.arcsin(shortest)):.0f}° of "
            "the line of sight in every frame. Right for a pendulum seen from above; "
            "otherwise check that value"
        )
    if not misfit:
        out += _long_segment_warnings(prepared, config, result)
        if config.scale.source in _STATED:
            out += _short_segment_warnings(prepared, config, result)
    reach = None if misfit else _reach_warning(prepared, config, result)
    if reach is not None:
        out.append(reach)
    loss = result.info.get("options", {}).get("loss")
    # only where the fit is good elsewhere: a misfit everywhere is the lengths' or scale's
    if (
        not misfit
        and result.method == "optimize"
        and loss == "l2"
        and noise is not None
        and np.isfinite(err).any()
    ):
        far = err > max(OUTLIER_NOISES * float(noise), OUTLIER_MIN_PX)
        if far.any():
            # squared errors let one detection 1,000 px off pull the whole window (the
            # synthetic arm at 4 m: 5.1 -> 91.5 mm; with loss = "huber" 5.7 mm), unsaid
            i, m = np.unravel_index(int(np.nanargmax(np.where(far, err, -1.0))), err.shape)
            out.append(
                f"{int(far.sum())} observation(s) lie far from the fit (the worst "
                f"{float(err[i, m]):.0f} px, {prepared.markers[m]!r} at frame "
                f"{int(prepared.frames[i])}; noise about {float(noise):.2f} px): detection "
                'errors? [fit] loss = "huber" keeps them from pulling their neighbours'
            )
    if config.camera.model == "pinhole":
        if result.root_depth is not None:
            depth = np.asarray(result.root_depth, dtype=float)[:, None]
        elif result.scale:
            depth = np.sqrt(config.camera.fx * config.camera.fy) / result.scale
        else:
            depth = None
        if depth is not None:
            with np.errstate(invalid="ignore"):
                behind = int((result.poses.xyz[..., 2] + depth <= 0).sum())
            if behind:
                out.append(
                    f"{behind} marker-frame(s) come out behind the camera (Z <= 0): is "
                    "[camera] root_depth (metres) right?"
                )
    return out


OUTLIER_NOISES = 20.0  # a residual this many noise estimates ...
OUTLIER_MIN_PX = 20.0  # ... and pixels away is a detection error, not noise
STEEP_SHARE = 0.1  # image length / true length below which no segment is ever "in view"
_STATED = ("given", "reference_distance")  # rules that do not look at the segments


LONG_SIGMAS = 4.0  # a segment image this many noise sigmas longer than it can be...
LONG_SHARE = 0.02  # ... in this share of its seen frames (3 at least) is warned about


def _long_segment_warnings(prepared: Tracks, config: Config, result: Result) -> list[str]:
    """A warning per segment that the image shows longer than its length allows at the
    fit's scale (orthographic: its image length over the scale; through a pinhole: the
    distance of the fitted parent from the child's pixel ray) by more than the noise, in a
    share of its frames: its length (or the scale, or the root depth) is too small. The fit
    then lays the segment in the image plane there and misjudges its plane passings (a
    pendulum seen from the side, its length 3 % short of the true one, scale given: 233 mm,
    56 % wrong signs; the fit's misfit of a few px stayed under the misfit warning's)."""
    if result.method != "optimize":
        return []
    sk = config.skeleton
    noise = float(result.info.get("noise_px_estimate") or 0.0)
    L = sk.lengths
    got = _segment_reach(prepared, config, result)
    if got is None:
        return []
    reach, px_per_m = got
    # a detection of weight w has the noise of 1 / sqrt(w) of them, as the fit reads it
    w = np.minimum(prepared.weight[:, 1:], prepared.weight[:, sk.parents])
    spread = weighted_noise(max(noise, 0.1), w)
    with np.errstate(invalid="ignore"):
        excess = reach / L - 1.0
        long = (excess * L * px_per_m > LONG_SIGMAS * np.sqrt(2) * spread) & (excess > 0.005)
    named, hinted = [], []
    seen = np.isfinite(reach)
    frames = np.asarray(prepared.frames)
    for k, seg in enumerate(sk.segments):
        n, of = int(long[:, k].sum()), int(seen[:, k].sum())
        if n >= max(3, LONG_SHARE * of):
            top = float(np.nanmax(np.where(long[:, k], excess[:, k], np.nan)))
            named.append(
                f"{seg.parent}-{seg.child} ({seg.length:g} m) in {n} of {of} frames, by up to "
                f"{100 * top:.1f} %"
            )
            # through a pinhole a hint forcing the wrong reading misfits the same way (the
            # elbow stated "away" where it is 0.74 L toward: this warning blamed the lengths)
            # (on the segment or one above it, which places its parent)
            chain = set(path_segments(sk, 0, k + 1))
            at = frames[long[:, k]]
            hinted += [
                f"{h.child}, {h.describe()}"
                for h in config.hints
                if sk.segment_of(h.child) in chain and ((at >= h.frame) & (at <= h.end)).any()
            ]
    if not named:
        return []
    also = (
        f", or [[hints]] there state the wrong side ({'; '.join(sorted(set(hinted)))})"
        if hinted
        else ""
    )
    # one line for all: through a pinhole a wrong depth makes many segments look long at once
    return [
        f"segment(s) looking longer in the image than their lengths allow: {'; '.join(named)}. "
        f"Their lengths, or the scale or root depth, are too small there{also}; the fit lays "
        "them in the image plane and their depth signs near the plane are unreliable"
    ]


SHORT_LEAST = 0.005  # a segment never reaching its length by more than this share ...
# ... and less than this: beyond it a segment staying out of the plane (a walk's shank
# seen 60 deg off side-on, 0.96) is the likelier reading than a length 4 % off
SHORT_MOST = 0.03
SHORT_TIMES = 4  # ... and peaking that close in this many separate stretches is warned about
SHORT_LEVEL = 0.002  # of its length: how far below the highest peak a peak still counts
SHORT_DIP = 0.005  # of its length: how far it must fall between two approaches
SHORT_HALF = 3  # frames either side of the running mean that reads a segment's image length


def _segment_reach(
    prepared: Tracks, config: Config, result: Result
) -> tuple[np.ndarray, np.ndarray] | None:
    """(F, K) m: how long each segment looks in the image at the fit's scale (orthographic:
    its image length over the scale; through a pinhole: the distance of the fitted parent
    from the child's pixel ray), and (F, K) its px per metre there; None without a scale or
    depth."""
    sk, cam = config.skeleton, config.camera
    uv = prepared.uv  # (F, M, 2) px, undistorted
    if cam.model == "pinhole":
        if result.root_depth is None:
            return None
        root = backproject_pinhole(uv[:, 0], np.asarray(result.root_depth, float), cam)
        parent = result.poses.xyz[:, sk.parents] + root[:, None, :]  # (F, K, 3) m
        return ray_distance(parent, uv[:, 1:], cam), focal_px(cam) / parent[..., 2]
    if result.scale is None:
        return None
    reach = np.linalg.norm(uv[:, 1:] - uv[:, sk.parents], axis=-1) / result.scale
    return reach, np.full(reach.shape, float(result.scale))


def _short_segment_warnings(prepared: Tracks, config: Config, result: Result) -> list[str]:
    """One warning naming the segments that, at a stated scale or root depth, never look
    their full length in the image but come within a few per cent of it again and again:
    if such a segment passes through the image plane there, its length or the scale is that
    much too large, and the sign stage reads each passing as a turn back (a pendulum
    swinging across the view, its length 1 % long: 267 mm, half the frames mirrored, where
    a [scale] rule would have taken the common factor: 13 mm). A segment that truly stays
    out of the plane (a pendulum seen from above) gives the same picture: hence "if"."""
    if result.method != "optimize":
        return []
    got = _segment_reach(prepared, config, result)
    if got is None:
        return []
    reach, px_per_m = got
    sk = config.skeleton
    L = np.asarray(sk.lengths)
    noise = max(float(result.info.get("noise_px_estimate") or 0.0), 0.1)
    seen = np.isfinite(reach)
    # a running mean over 2 SHORT_HALF + 1 frames (the raw maximum is the noise's), of the
    # frames seen in each window
    size = 2 * SHORT_HALF + 1
    total = uniform_filter1d(np.where(seen, reach, 0.0), size, axis=0, mode="constant")
    count = uniform_filter1d(seen.astype(float), size, axis=0, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(count * size >= SHORT_HALF + 1, total / count, np.nan) / L
    frames = np.asarray(prepared.frames)
    named = []
    for k, seg in enumerate(sk.segments):
        col = ratio[:, k]
        ok = np.isfinite(col)
        if not ok.any():
            continue
        # across a gap a straight line: an unseen stretch is no approach
        col = np.interp(np.arange(col.size), np.flatnonzero(ok), col[ok])
        top = float(col.max())
        at = int(col.argmax())
        # the running mean's noise, as a share of the length
        sigma = noise * np.sqrt(2.0 / size) / (L[k] * float(np.nanmedian(px_per_m[:, k])))
        deficit = 1.0 - top
        if not (max(3.0 * sigma, SHORT_LEAST) < deficit < SHORT_MOST):
            continue
        # each approach's peak, and how many sit as high as the highest: a length too long
        # caps every passing at one level (the pendulum 1 % long: 8 peaks within 0.004), a
        # limb that merely stays out of the plane peaks where its stride takes it
        # (an approach is a peak the segment turned out of the plane from and back: a
        # plateau's ripples are none; a noise-free sit-to-stand's thighs had 18)
        peaks, _ = find_peaks(col, distance=size, prominence=SHORT_DIP)
        times = int(np.count_nonzero(col[peaks] >= top - 1.5 * sigma - SHORT_LEVEL))
        if times >= SHORT_TIMES:
            named.append(
                f"{seg.parent}-{seg.child} ({seg.length:g} m) at most {top:.3f} of its length "
                f"(frame {int(frames[at])}), that close {times} times"
            )
    if not named:
        return []
    if config.scale.source == "reference_distance":
        stated, off = "the [scale] reference distance", "that distance's scale is off"
    elif config.camera.model == "pinhole":
        stated, off = "[camera] root_depth", "the root depth too small"
    else:
        stated, off = "[camera] scale", "the scale too large"
    return [
        f"segment(s) never looking their full length at {stated}, though they come near it "
        f"again and again: {'; '.join(named)}. If they pass through the image plane there "
        f"(a pendulum swinging across the view), their lengths are that much too large, or "
        f"{off}, and each passing is read as a turn back (half the frames mirrored); a "
        "[scale] rule (min_feasible, widest_segment) takes a common factor instead. Right "
        "as it is for a segment that stays out of the plane (a pendulum seen from above)"
    ]


def _reach_warning(prepared: Tracks, config: Config, result: Result) -> str | None:
    """A warning where a stated scale or root depth leaves markers beyond their reach.

    A marker can be no farther from the root than the sum of the segment lengths between
    them (its reach, metres). With the scale (orthographic) or root depth (pinhole) pinned by
    ``[camera]`` or a reference distance, the image says how far each marker is at least:
    under orthography its image distance from the root over the scale, through a pinhole
    the distance from the root's 3D position to the marker's pixel ray. Where that exceeds
    the reach in a stretch of frames, the subject is nearer the camera there than the pinned
    value says (a walk toward the camera seen through one ``root_depth``: the CMU walk at
    yaw 60 deg spans 3.5-5.7 m, pinned at 5.4 m the fit was 113 mm off, 67 mm with the
    depth left free), and the fit can only miss those markers, which was reported only as
    detection errors. Through a pinhole the same test holds the depth that the fit
    estimated from the apparent size (no ``root_depth``, or a rule that pins one frame)
    to the markers' reach. None if no stretch of frames is out of reach."""
    stated = config.scale.source in _STATED
    if result.method != "optimize" or not (stated or config.camera.model == "pinhole"):
        return None
    sk = config.skeleton
    uv = prepared.uv  # (F, M, 2) px, undistorted
    noise = float(result.info.get("noise_px_estimate") or 0.0)
    cam = config.camera
    if cam.model == "pinhole":
        if result.root_depth is None:
            return None
        depth = np.asarray(result.root_depth, dtype=float)  # (F,)
        over, ratio = beyond_reach(uv, depth, cam, sk.parents, sk.lengths, noise, prepared.weight)
        cause = (
            "the subject is nearer the camera there than that value allows (does it move in depth?)"
        )
        advice = "leave [camera] root_depth out, and the fit follows the subject's apparent size"
        if stated:
            given = stated_depth(config.scale, cam)
        else:
            # the depth curve of a pinhole without root_depth: a fixed root (an arm's
            # shoulder 3 m away) came out 2.7-3.7 m as the arm tilted, 186 mm off, unsaid
            given = (
                f"the root depth estimated from the apparent size (median {np.median(depth):.2f} m)"
            )
            cause = "the estimate is too far there"
            advice = "give [camera] root_depth (measured) or a [scale] rule"
    else:
        if not result.scale:
            return None
        dist = np.linalg.norm(uv[:, 1:] - uv[:, :1], axis=-1) / float(result.scale)
        metres_per_px = np.full((uv.shape[0], 1), 1.0 / float(result.scale))
        reach = reach_of(sk.parents, sk.lengths)[1:]
        over, ratio = over_reach(dist, reach, noise, metres_per_px, pair_weight(prepared.weight))
        given = f"[camera] scale = {float(result.scale):g} px/m"
        if config.scale.source == "reference_distance":
            given = "the scale of the [scale] reference distance"
        cause = (
            "the subject is nearer the camera there than that value allows (does it move in depth?)"
        )
        advice = 'a subject that moves in depth needs [camera] model = "pinhole"'
    frames = out_of_reach_frames(over)
    if frames is None:
        return None
    worst = float(np.nanmax(np.where(over, ratio, np.nan)))
    first, last = int(prepared.frames[frames[0]]), int(prepared.frames[frames[-1]])
    return (
        f"with {given} the markers lie beyond their reach from the root {sk.root!r} (the "
        f"sum of the segment lengths between them) in {frames.size} frame(s) between "
        f"{first} and {last}, up to {worst:.2f} times it: {cause}, or the lengths are too "
        f"short; {advice}"
    )


def _largest_image_share(prepared: Tracks, config: Config, result: Result) -> float | None:
    """The largest, over segments and frames, image length / (px per metre x true length)
    at the scale ``result`` used (a pinhole's f / root depth per frame); None if unknown.
    The 99th percentile per segment, so that one bad detection does not count."""
    from .scale import focal_px, projected_lengths

    if result.scale:
        scale = np.full(prepared.n_frames, float(result.scale))
    elif result.root_depth is not None and config.camera.model == "pinhole":
        scale = focal_px(config.camera) / np.asarray(result.root_depth, dtype=float)
    else:
        return None
    share = projected_lengths(prepared, config.skeleton) / (
        scale[:, None] * config.skeleton.lengths
    )
    seen = np.isfinite(share).any(axis=0)
    if not seen.any():
        return None
    return float(np.max(np.nanpercentile(share[:, seen], 99, axis=0)))


def reprojection_errors(tracks: Tracks, result: Result) -> np.ndarray:
    """(F, M) px distance between observed and reprojected points (NaN where either is
    missing, and where the fit left a detection out as no pose's: ``info["gross_outliers"]``,
    warned about on its own)."""
    err = np.linalg.norm(tracks.uv - result.uv_fit, axis=-1)
    row = {int(f): i for i, f in enumerate(tracks.frames)}
    for d in result.info.get("gross_outliers", []):
        err[row[d["frame"]], tracks.markers.index(d["marker"])] = np.nan
    return err
