"""posefit's main solver: exact segment lengths, an explicit scale, depth signs chosen over
the whole sequence, then one casadi refinement of all frames (Newton, Ipopt as the retry).

Stages (each in its own module):

1. the scale (:func:`posefit.solvers.init.estimate_scale`): orthographic px/m fixed for the
   sequence by ``config.scale``; for a pinhole camera the same rule gives the initial root
   depth f / s, pinned where the rule says so; with ``min_feasible`` the depth is held near
   a smooth per-frame curve from the apparent size (:mod:`posefit.solvers.depth`);
2. per frame and segment, the two mirror directions the image allows
   (:func:`~posefit.solvers.init.candidate_directions`; a segment that looks too long lies in
   the image plane instead of failing);
3. the depth signs over the sequence (:mod:`posefit.solvers.branches`): a dynamic programme
   on accelerations, hints, joint limits;
4. the refinement (:mod:`posefit.solvers.refine`): windows of ``window`` frames overlapping by
   ``overlap``, each an unconstrained sparse problem started on the chosen branch and solved
   by a banded Newton method (:mod:`posefit.solvers.newton`); a window it fails on is
   retried by Ipopt (monotone barrier, more iterations) and otherwise keeps its start, and
   the frames say so in ``Result.status``;
5. pinhole only, the sign repair (:mod:`posefit.solvers.sign_repair`): a sign the refined fit's
   misses contradict is flipped over the stretch and the frames refined again.

Subjects that move in depth: use the pinhole model (the root depth varies per frame, held
near the apparent-size curve, so the weak-perspective scale f / Z varies); the orthographic
scale is one number for the sequence.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..camera import backproject_pinhole, project_orthographic, project_pinhole, ray_distance
from ..config import parse_options
from ..errors import ConfigError, SolveError
from ..frames import frame_runs
from ..model import Config, Poses, Result, Skeleton, Tracks
from ..scale import focal_px, stated_depth
from ..skeleton import descendants, forward_kinematics, segment_name
from .branches import Branches, choose_branches, sign_stretches
from .depth import (
    beyond_reach,
    depth_curve,
    image_noise_px,
    out_of_reach_frames,
    root_stays_put,
)
from .hints import (
    hint_indices,
    uninformative_hints,
    vague_hint_warnings,
    weak_hint_warnings,
)
from .init import (
    branch_directions,
    candidate_directions,
    depth_evidence,
    estimate_scale,
    fill_tracks,
    image_evidence,
    perspective_chain,
    segment_vectors_of,
)
from .limits import Distance, Hinge, hinge_against, involved_segments, parse_limits
from .outliers import gross_outliers, spikes
from .refine import refine_windows
from .sign_repair import Flip, Solution, repair_signs

# Pinhole sign passes at most. A parent's depth comes from the signs of the segments above
# it, read at their parents' depths in the pass before: body17 at 3 m (tests/scenes.py, 1 px,
# hints, 6 seeds, the sign stage's poses) 90.9 mm after 2 passes, 50.5 after 4, no change
# after 6; at 5 m (bench/windows.py's pinhole rows) 69.0 -> 70.1 mm, no gain and no real loss.
MAX_PASSES = 6
# A plane passing judged where the segment was unseen this many frames or more is reported
# (warning, hint request): a third of a second at 30 fps, longer than a plane passing lasts.
GAP_FRAMES = 10
# Weak perspective at the parent's depth misreads a segment tilted by z by about
# z * L / Z of its length (its far end is smaller): the evidence of such a reading gets that
# much cosine noise at least, or noise-free pinhole tracks pass the model's error off as exact
# (body17 at 3 m, 6 seeds, sigma 0: 92.2 -> 56.7 mm, the arm 43.5 -> 0.0; unchanged at 1 px;
# bench/windows.py's pinhole rows at 5 m within 0.5 mm of their means).
MODEL_C = 0.1
PIN = 1e2  # depth-prior weight where a rule fixes the pinhole root depth (px² per px²)


@dataclass(frozen=True)
class FitOptions:
    """Settings of ``[fit]`` (all optional).

    - ``smoothness``: λ, weight of the squared second differences of every segment's
      direction (times its length in px, per frame²) and of the root's image position,
      against the squared reprojection error (px²). 0.05 keeps fast human motion at 30 fps
      (wrists ~ 5 px/frame²) while tying depth across frames.
    - ``loss``: ``"l2"`` or ``"huber"`` (pseudo-Huber, for outlier detections);
      ``huber_px``: where it turns linear.
    - ``window``, ``overlap``: frames per window problem and shared by neighbours (the
      branch is chosen over the whole sequence first, so windows only refine; 40 frames
      was the fastest per frame for body17 with Ipopt, whose MUMPS cost grows faster than
      W; the banded Newton step costs W times a constant, but windows of 60 or 80 frames
      took about as many frame-iterations in all: 11.6k, 11.6k, 12.9k for 1,000 frames).
    - ``max_iter``, ``tol``: iterations and the largest gradient component (px² per unit of
      the unknowns) of the Newton method (:mod:`posefit.solvers.newton`) and of the Ipopt
      retry (Newton also stops after a step predicted to gain less than 10 tol px², or
      than a tenth of the tracks' noise variance: ``refine.LAST_CHI2``);
      ``retry_max_iter``: the retry's limit. 1e-4 moves body17 results by 0.1 mm at most
      against 1e-10 (1e-1: 0.2 mm on average).
    - ``scale_smoothing``: half-window (sampling steps: frames, or the frame numbers'
      usual step where they skip) of the temporal smoothing used by the
      ``min_feasible`` scale (0: the plain max of l'/L).
    - ``depth_prior``: pinhole with a free root depth (``min_feasible``): weight per frame of
      the pull toward the apparent-size depth curve (:mod:`posefit.solvers.depth`), px² per
      px² of weak-perspective shift ``f/Z · ΔZ`` (0.01: a 0.1 m shift at 5 m, f = 1400 px,
      costs 7.8 px², as 0.7 px of error on each of 17 markers; weak, so that the image wins
      where the curve is infeasible); 0 leaves it free (it then drifts: perspective at a few
      metres barely tells depth).
    - ``depth_smoothing``: frames of that curve's smoothing (it follows depth changes slower
      than about π times this; 0: one depth f / s for the whole sequence).
    - ``event_context``: frames either side of a near-plane stretch that judge whether the
      segment crossed the image plane there (:mod:`posefit.solvers.branches`).
    - ``flip_cost``: prior cost of a depth-sign change at a plane passing (χ² units of the
      event test): a crossing must be shown by the data, not merely allowed.
    - ``refine``: False returns the branch solution unrefined (for comparisons).
    - ``sign_repair``: pinhole: after the refinement, flip a segment's depth sign over a
      stretch where the fit misses its markers by far more than the noise and the flip
      removes the miss (:mod:`posefit.solvers.sign_repair`); False: never.
    """

    smoothness: float = 0.05
    loss: str = "l2"
    huber_px: float = 5.0
    window: int = 40
    overlap: int = 6
    max_iter: int = 50
    tol: float = 1e-4
    retry_max_iter: int = 500
    scale_smoothing: int = 4
    depth_prior: float = 0.01
    depth_smoothing: int = 20
    event_context: int = 15
    flip_cost: float = 3.0
    refine: bool = True
    sign_repair: bool = True

    def check(self, source: str | None) -> None:
        def fail(key: str, msg: str) -> ConfigError:
            return ConfigError(msg, path=source, where=f"fit.{key}")

        if self.loss not in ("l2", "huber"):
            raise fail("loss", f'must be "l2" or "huber", got {self.loss!r}')
        for key in ("smoothness", "depth_prior"):
            if not getattr(self, key) >= 0:
                raise fail(key, "must be >= 0")
        for key in ("huber_px", "tol"):
            if not getattr(self, key) > 0:
                raise fail(key, "must be > 0")
        for key in ("max_iter", "retry_max_iter", "window"):
            if getattr(self, key) < 1:
                raise fail(key, "must be >= 1")
        if self.window < 3:
            raise fail("window", "must be >= 3 frames")
        if not 0 <= self.overlap < self.window // 2:
            raise fail("overlap", "must be >= 0 and less than half the window")
        if self.scale_smoothing < 0:
            raise fail("scale_smoothing", "must be >= 0")
        if self.depth_smoothing < 0:
            raise fail("depth_smoothing", "must be >= 0")
        if self.event_context < 1:
            raise fail("event_context", "must be >= 1 frame")
        if not self.flip_cost >= 0:
            raise fail("flip_cost", "must be >= 0")


def fit_options(config: Config, **overrides: Any) -> FitOptions:
    """``[fit]`` of ``config`` with ``overrides`` (same names) applied and checked."""
    opts = parse_options(FitOptions, config.options.get("fit"), name="fit", source=config.source)
    names = {f.name for f in dataclasses.fields(FitOptions)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(
            f"unknown fit option {unknown[0]!r}; expected one of {', '.join(sorted(names))}"
        )
    opts = dataclasses.replace(opts, **overrides)
    opts.check(config.source)
    return opts


def solve_fit(tracks: Tracks, config: Config, **overrides: Any) -> Result:
    """Fit root-relative 3D poses to prepared ``tracks`` (see ``pipeline.prepare_tracks``).

    ``tracks.uv``: (F, M, 2) px in skeleton order, NaN where missing. Returns a Result with
    poses (F, M, 3) m (NaN in frames that show no marker, status ``"failed"``), ``uv_fit``
    (F, M, 2) px, ``scale`` px/m (orthographic; None for pinhole, whose per-frame root depth
    is ``root_depth`` (F,) m), ``signs`` (F, M-1) of the fitted poses (0 in failed frames) and
    ``info`` with the scale, sign decisions, solver facts per window and the settings used.
    """
    opts = fit_options(config, **overrides)
    skeleton, camera = config.skeleton, config.camera
    if tuple(tracks.markers) != skeleton.markers:
        raise SolveError("tracks are not in skeleton order: call pipeline.prepare_tracks first")
    if skeleton.n_markers < 2:
        raise SolveError("the skeleton has no segment: nothing to fit")
    F, M = tracks.n_frames, skeleton.n_markers
    if F == 0:
        raise SolveError("the tracks hold no frame", path=tracks.source)
    limits = parse_limits(config.options.get("limits"), skeleton, source=config.source)
    held = [h for h in limits if isinstance(h, Distance)]  # they hold the refinement too
    tracks, outlier_warn, dropped = _without_gross_outliers(tracks, skeleton)
    seen_all = tracks.observed
    alive = seen_all.any(axis=1)
    if not alive.any():
        raise SolveError("no marker is seen in any frame: nothing to fit", path=tracks.source)
    # Results are relative to the root: before its first and after its last sighting its
    # image position would be extrapolated by the smoothness prior alone (invented), so those
    # frames are left empty. Its gaps in between are filled like any marker's.
    root_seen = np.flatnonzero(seen_all[:, 0])
    if root_seen.size == 0:
        raise SolveError(f"the root marker {skeleton.root!r} is never seen", path=tracks.source)
    no_root = np.ones(F, dtype=bool)
    no_root[root_seen[0] : root_seen[-1] + 1] = False
    n_no_root = int((alive & no_root).sum())
    alive &= ~no_root
    sub = Tracks(
        tracks.markers,
        tracks.frames[alive],
        tracks.uv[alive],
        tracks.weight[alive],
        None if tracks.time is None else tracks.time[alive],
        tracks.source,
    )
    pinhole = camera.model == "pinhole"
    pinned = config.scale.source in ("given", "reference_distance")
    # a root that keeps its place in the image keeps its depth: the rule's depth in every frame
    motion = config.scale.root_motion
    steady = (
        pinhole
        and not pinned
        and (motion == "fixed" or (motion == "auto" and root_stays_put(sub.uv, skeleton.parents)))
    )
    est, warnings, scale_info = estimate_scale(sub, config, opts.scale_smoothing, steady)
    warnings = outlier_warn + warnings
    if not (np.isfinite(est.scale) and est.scale > 0):
        raise SolveError(f"the scale rule gave {est.scale!r} px/m: {est.detail}")
    n = sub.n_frames
    parents = skeleton.parents
    lengths = skeleton.lengths
    seen = sub.observed
    # where a distance pins an unseen marker to its seen sibling, the sign stage reads it at
    # the sibling's mirror image through their parent (exact for two hips on one bone seen
    # orthographically): else its segment, and every segment beyond it, would be read from
    # a filled-in guess (the far hip side-on: its thigh mirrored, its knee 50-330 mm off)
    pins = held_by_distance(seen, held, skeleton)
    evidence = _mirrored(sub, pins, skeleton)
    uv_f = fill_tracks(evidence, parents)
    hints, origin, hint_warn = hint_indices(config, sub.frames, skeleton, tracks.frames)
    warnings += hint_warn
    K = len(parents)
    zp = wp = None
    free_depth = pinhole and config.scale.source == "min_feasible" and not steady
    # a rule that sets the depth at one frame: elsewhere the curve's shape, anchored there
    anchor = None
    if pinhole and not steady and config.scale.source in ("segment_in_plane", "widest_segment"):
        anchor = sub.frames == est.frame
        if motion == "auto":
            # the guess cannot tell a root moving sideways at one distance from one moving in
            # depth, and the curve is poor where limbs reach far toward the camera (random
            # motions at 3 m, root 0.1 m sideways: 30-370 mm, fixed 0.1-39; docs/method.md)
            warnings.append(
                f"the root moves in the image: its depth is the [scale] rule's at frame "
                f"{est.frame} and follows the subject's apparent size elsewhere; if the "
                'subject keeps its distance from the camera, set [scale] root_motion = "fixed"'
            )
    level_only = pinhole and _one_depth_as_level(sub, config, est.scale, motion)
    if level_only:
        # the stated depth is the curve's level (at its median), its shape the apparent size
        anchor = np.ones(n, dtype=bool)
        why = (
            '[scale] root_motion = "moving"'
            if motion == "moving"
            else "it cannot hold in every frame (markers out of reach from the root in a "
            "stretch of frames: the subject moves in depth)"
        )
        warnings.append(
            f"{stated_depth(config.scale, camera)}: {why}; the depth follows the subject's "
            "apparent size, at that value's level (the median frame)"
        )
    if pinhole:
        z0 = np.full(n, focal_px(camera) / est.scale)
        wp = np.full(n, opts.depth_prior)
        if pinned or steady:
            wp[:] = PIN
        elif anchor is not None:
            wp[anchor] = PIN
        if free_depth or (steady and config.scale.source == "min_feasible"):
            warnings.append(
                "root depth estimated from the apparent size (a bound-like estimate: the "
                "farthest the segment lengths allow); give [camera] root_depth or a [scale] "
                "rule if you know better"
            )
        if free_depth or (anchor is not None and anchor.any()):
            z0 = _curve(sub, parents, lengths, camera, est.scale, opts, anchor)
        zp = z0
        root0 = backproject_pinhole(uv_f[:, 0], z0, camera)
        z_parent = np.repeat(z0[:, None], K, axis=1)
        # Later passes read each segment at its parent's depth, not the root's, from the
        # signs of the pass before: repeated until the signs settle.
        passes = MAX_PASSES
    else:
        root0 = uv_f[:, 0].copy()
        passes = 1
    # what the sign passes read from the image alone (the smoothing, the noise): once
    image = image_evidence(evidence, uv_f, parents, opts.huber_px if opts.loss == "huber" else None)
    previous = None
    runs_cache: dict = {}  # a segment's evidence unchanged from the pass before: its runs
    on_rays = False  # segments read on their children's rays (pinhole, after the first pass)
    for pass_no in range(passes):
        if pinhole:
            sx, sy = camera.fx / z_parent, camera.fy / z_parent
        else:
            sx = sy = np.full((n, K), est.scale)
        planar = segment_vectors_of(uv_f, parents) / np.stack([sx, sy], axis=-1)
        D = candidate_directions(planar, lengths)
        model = 0.0
        if pinhole:
            # Read on its child's ray, a segment has no weak-perspective error. (A floor there
            # too, for its parent's placement, took body17 at 3 m and 1 px 44.5 -> 37.3 mm but
            # bench/tracking.py's arm at 1.6 m and 0.005 px 0.2 -> 40 mm.)
            model = 0.0 if on_rays else MODEL_C * lengths / np.median(z_parent, axis=0)
        mag, tau, cos_obs, cos_w, sigma_px = depth_evidence(image, lengths, sx, sy, model)
        branches = choose_branches(
            D,
            mag,
            sub.frames,
            skeleton,
            hints,
            limits,
            tau,
            cos_obs,
            cos_w,
            opts.event_context,
            opts.flip_cost,
            runs_cache,
        )
        if pinhole:
            branches = _flatter_conventions(branches, D, uv_f, seen, root0, lengths, camera, config)
        settled = previous is not None and np.array_equal(branches.signs, previous)
        previous = branches.signs
        d0 = branch_directions(D, branches.signs)
        if pinhole:
            d0 = perspective_chain(uv_f, seen, root0, parents, lengths, camera, branches.signs, d0)
            pts = forward_kinematics(skeleton, d0) + root0[:, None, :]
            rel = pts[..., 2] - pts[:, :1, 2]  # (n, M) m, depth relative to the root
            if pass_no == 0 and hints:
                # a hint both readings satisfy cannot choose between them: not used (body17
                # at 3 m, 1 px, 6 seeds 44.5 -> 27.5 mm; bench/windows.py's pinhole 70.1 -> 67.9)
                vague = uninformative_hints(hints, uv_f, seen, pts, skeleton, camera)
                warnings += vague_hint_warnings(hints, origin, vague, config, sub.frames)
                origin = [j for j, v in zip(origin, vague, strict=True) if not v]
                hints = [h for h, v in zip(hints, vague, strict=True) if not v]
            curved = free_depth or (anchor is not None and anchor.any())
            if curved and pass_no == 0 and opts.depth_smoothing > 0:
                # the curve again, each segment read at its parent's depth (near-side limbs)
                z0 = _curve(
                    sub, parents, lengths, camera, est.scale, opts, anchor, rel[:, parents], z0
                )
                zp = z0
                root0 = backproject_pinhole(uv_f[:, 0], z0, camera)
            if settled or pass_no + 1 == passes:
                break  # what follows only feeds the next pass
            # Weak perspective at the parent's depth misreads a tilted segment off the optical
            # axis: its depth component shifts its child's pixel by about (X / Z) z of its
            # length, and near the image plane that is enough to read cos > 1 (an arm at 3 m,
            # noise-free: a 0.25 L tilt read as 0, 63.5 mm MPJPE). From the second pass on
            # every segment is read exactly instead: the child lies on its pixel's ray, L from
            # the parent, so the in-plane length is the parent's distance from that ray. (The
            # arm 63.5 -> 0.1 mm, two arms side-on at 1 px 63.4 -> 19.9 but from above 19.5
            # -> 39.6. At 5 m, bench/windows.py's windows seen through the pinhole, frame-0
            # hints: the CMU right arm at 1 px 62.8 -> 51.7 mm, noise-free 54.8 -> 44.5;
            # body17 noise-free 57.0 -> 54.1, at 1 px 66.4 -> 68.1, 48.3 -> 46.2 asked.)
            on_rays = True
            at_root = pts - pts[:, :1] + root0[:, None, :]  # root0 may have moved
            z_parent = _ray_depth(uv_f, at_root, parents, camera)

    observed = seen[:, 1:] & seen[:, parents]
    warnings += weak_hint_warnings(hints, origin, config, mag, tau, sub.frames, observed)
    windows_info: list[dict] = []
    status = np.array(["ok"] * n, dtype=object)
    flips: list[Flip] = []
    if opts.refine:
        root, d, status, windows_info = refine_windows(
            sub, seen, root0, d0, est.scale, lengths, parents, camera, opts, zp, wp,
            distances=held, noise_px=sigma_px,
        )  # fmt: skip
        if pinhole and opts.sign_repair:
            fixed = np.zeros(branches.signs.shape, dtype=bool)  # a hint's own frame stays
            for i, k, _ in hints:
                fixed[i, k] = True
            done = Solution(root, d, status, windows_info, branches.signs)
            done, flips = repair_signs(
                sub, seen, uv_f, root0, D, mag, fixed, done, skeleton, camera, lengths,
                est.scale, sigma_px, opts, zp, wp, held,
            )  # fmt: skip
            root, d, status, windows_info = done.root, done.d, done.status, done.windows
            if flips:
                _relabel_runs(branches, done.signs, flips, hints)
    else:
        root, d = root0, d0
    bad = [w for w in windows_info if w["attempt"] != "first"]
    for w in bad:
        if w["attempt"] == "fallback":
            tried = "; ".join(f"{a.get('solver', '?')}: {a['status']}" for a in w["attempts"])
            warnings.append(
                f"the refinement failed on frames {w['frames'][0]}..{w['frames'][1]} "
                f"({tried}): kept the branch solution there"
            )

    warnings += _hinges_against(limits, skeleton, d, config)
    rel = forward_kinematics(skeleton, d)
    # A marker the distance limits pin to a seen sibling is placed as if seen (the far hip
    # of a walk seen side-on, always behind the body, from the near one).
    for m, j in sorted({(m, j) for m, j, _, _ in pins}):
        if not seen[:, m].any():
            warnings.append(
                f"marker never seen: {skeleton.markers[m]}: placed by its distance to "
                f"{skeleton.markers[j]} ([[limits]])"
            )
    placed = seen.copy()
    for m, _, frames, _ in pins:
        placed[:, m] |= frames
    # A marker seen neither itself nor through a descendant in a frame is placed there by the
    # smoothness prior alone: the contract wants such a marker empty, not invented.
    unsupported = ~_supported(placed, parents)
    # A marker never seen at all has no frame to carry it from, and the markers beyond it
    # are only seen through it: all of them are left empty in every frame.
    never_seen = ~placed.any(axis=0)
    never_seen[0] = False  # the root: checked above
    below = np.zeros(M, dtype=bool)
    for m in np.flatnonzero(never_seen):
        below |= descendants(parents, m)
    never = never_seen | below
    rel[unsupported | never[None, :]] = np.nan
    n_unsupported = int((unsupported & ~never[None, :]).sum())
    if n_unsupported:
        warnings.append(
            f"{n_unsupported} marker-frame(s) unseen, with nothing seen beyond them: left empty"
        )
    for m in np.flatnonzero(never_seen & ~below):
        names = [skeleton.markers[j] for j in np.flatnonzero(descendants(parents, m))]
        warnings.append(
            f"marker never seen: {skeleton.markers[m]}"
            + (f" (and {', '.join(names)} beyond it)" if names else "")
            + ": left empty"
        )
    unsupported |= never[None, :]
    warnings += _placed_unseen_warnings(placed, unsupported, skeleton, sub.frames)
    unresolved = [
        segment_name(sg)
        for sg, by in zip(skeleton.segments, branches.decided_by, strict=True)
        if by == "unresolved"
    ]
    if unresolved:
        loose = {k for k, by in enumerate(branches.decided_by) if by == "unresolved"}
        names = [h.name for h in limits if isinstance(h, Hinge) and {h.seg_in, h.seg_out} & loose]
        held_either_way = (
            f"; their [[limits]] hinge(s) {', '.join(names)} hold on either side here (a "
            "joint bending in the image plane shows the same bend mirrored): a hint where "
            "each segment is clearly tilted fixes them"
            if names
            else ""
        )
        warnings.append(
            f"depth sign of {len(unresolved)} segment(s) not fixed by [[hints]] or [[limits]] "
            f"(a convention, may be mirrored): {', '.join(unresolved)}{held_either_way}"
        )
    xyz = np.full((F, M, 3), np.nan)
    xyz[alive] = rel
    uv_fit = np.full((F, M, 2), np.nan)
    root_depth = None
    if pinhole:
        uv_fit[alive] = project_pinhole(rel + root[:, None, :], camera)
        root_depth = np.full(F, np.nan)
        root_depth[alive] = root[:, 2]
    else:
        uv_fit[alive] = project_orthographic(rel, root, est.scale)
    signs = np.zeros((F, M - 1), dtype=int)
    signs[alive] = np.where(d[..., 2] < 0, 1, -1)
    signs[np.flatnonzero(alive)[:, None], np.arange(M - 1)[None]] *= ~unsupported[:, 1:]
    status_all = ["failed"] * F
    for j, i in enumerate(np.flatnonzero(alive)):
        status_all[i] = str(status[j])
    if n_no_root:
        warnings.append(
            f"{n_no_root} frame(s) before the first or after the last sighting of the root "
            f"{skeleton.root!r}: left empty (failed)"
        )
    if int((~alive).sum()) > n_no_root:
        warnings.append(
            f"{int((~alive).sum()) - n_no_root} frame(s) show no marker: left empty (failed)"
        )

    sign_report = _sign_report(branches, skeleton, sub.frames, observed)
    _refined_across(sign_report, branches.signs, d, tau, skeleton, sub.frames)
    warnings += _unseen_passing_warnings(sign_report)
    info = {
        "scale": {**scale_info, "px_per_m": None if pinhole else est.scale},
        "signs": sign_report,
        "branch_costs": branches.cost,
        "plane_band": {segment_name(sg): float(tau[k]) for k, sg in enumerate(skeleton.segments)},
        "noise_px_estimate": sigma_px,
        "windows": windows_info,
        "options": dataclasses.asdict(opts),
        "limits": [h.name for h in limits],
        "smoothness_weight": opts.smoothness,
        "gross_outliers": dropped,
        "sign_repair": [
            {
                "segment": segment_name(skeleton.segments[f.k]),
                "first": int(sub.frames[f.first]),
                "last": int(sub.frames[f.last]),
                "gain_px2": round(f.gain_px2, 1),
            }
            for f in flips
        ],
    }
    if pinhole:
        info["scale"]["initial_root_depth_m"] = float(zp[0])
        if steady:
            why = "[scale] root_motion" if motion == "fixed" else "the root keeps its place"
            info["scale"]["depth"] = f"one depth in every frame ({why})"
        elif level_only:
            info["scale"]["depth"] = (
                f"the apparent-size curve at the level of {stated_depth(config.scale, camera)} ("
                + ("[scale] root_motion" if motion == "moving" else "one depth out of reach")
                + ")"
            )
        elif (wp >= PIN).all():
            info["scale"]["depth"] = "pinned"
        elif anchor is not None and anchor.any() and opts.depth_prior > 0:
            info["scale"]["depth"] = (
                f"pinned at frame {est.frame}, elsewhere near the apparent-size curve"
            )
        elif free_depth and opts.depth_prior > 0:
            info["scale"]["depth"] = "near the apparent-size curve (an upper-bound-like estimate)"
        else:
            info["scale"]["depth"] = "free per frame (smooth)"
        info["scale"]["prior_root_depth_m"] = {
            "min": float(zp.min()), "median": float(np.median(zp)), "max": float(zp.max())
        }  # fmt: skip
    return Result(
        method="optimize",
        poses=Poses(skeleton.markers, tracks.frames.copy(), xyz),
        uv_fit=uv_fit,
        scale=None if pinhole else float(est.scale),
        scale_source=est.source,
        root_depth=root_depth,
        signs=signs,
        status=status_all,
        warnings=warnings,
        info=info,
    )


def _without_gross_outliers(
    tracks: Tracks, skeleton: Skeleton
) -> tuple[Tracks, list[str], list[dict]]:
    """``tracks`` with the detections :func:`posefit.solvers.outliers.gross_outliers` blames
    made missing, the warning that names them, and which they are (frame number, marker)."""
    long = gross_outliers(tracks.uv, skeleton.parents) & tracks.observed
    jump = spikes(np.where(tracks.observed[..., None], tracks.uv, np.nan), tracks.frames) & ~long
    gross = long | jump
    n = int(gross.sum())
    if not n:
        return tracks, [], []
    uv = tracks.uv.copy()
    uv[gross] = np.nan
    weight = np.where(gross, 0.0, tracks.weight)
    f, m = np.nonzero(gross)
    pairs = zip(f[:3], m[:3], strict=True)
    named = ", ".join(f"{skeleton.markers[j]} at frame {int(tracks.frames[i])}" for i, j in pairs)
    more = f" and {n - 3} more" if n > 3 else ""
    why = []
    if long.any():
        why.append("makes a segment look at least twice as long as in any other frame")
    if jump.any():
        why.append("jumps off its marker's course for one frame and back")
    warning = (
        f"{n} detection(s) left out as missing ({named}{more}): each {' or '.join(why)}, so "
        "no pose explains it; check the tracks there"
    )
    out = dataclasses.replace(tracks, uv=uv, weight=weight)
    which = [
        {"frame": int(tracks.frames[i]), "marker": skeleton.markers[j]}
        for i, j in zip(f, m, strict=True)
    ]
    return out, [warning], which


def _one_depth_as_level(sub: Tracks, config: Config, scale: float, motion: str) -> bool:
    """Whether the one pinhole root depth that ``[camera] root_depth`` or a reference
    distance states (as ``scale`` = f / Z px/m) is to set the level of the apparent-size
    curve rather than every frame's depth: with ``[scale] root_motion = "moving"``, or with
    ``"auto"`` for a root that moves in the image where that depth puts markers beyond
    their reach from the root in a stretch of frames
    (:func:`posefit.solvers.depth.beyond_reach`). The subject then comes nearer the camera
    than that depth, and held there the fit can only miss those markers (the CMU walk seen
    at yaw 30°, 3.5-5.7 m from the camera, pinned at its median depth: 120.1 mm; its
    apparent size at that level: 76.8 mm)."""
    if config.scale.source not in ("given", "reference_distance") or motion == "fixed":
        return False
    if motion == "moving":
        return True
    parents = config.skeleton.parents
    if root_stays_put(sub.uv, parents):
        return False
    depth = np.full(sub.n_frames, focal_px(config.camera) / scale)
    over, _ = beyond_reach(
        sub.uv, depth, config.camera, parents, config.skeleton.lengths, image_noise_px(sub),
        sub.weight,
    )  # fmt: skip
    return out_of_reach_frames(over) is not None


AGAINST_SHARE = 0.25  # a hinge the result bends against in this share of its bent frames...
AGAINST_FRAMES = 10  # ... and this many at least, is warned about


def _hinges_against(limits, skeleton: Skeleton, d: np.ndarray, config: Config) -> list[str]:
    """A warning (one line) for the hinges of ``limits`` that the result (unit directions
    ``d`` (n, K, 3)) bends clearly against in a share of their bent frames: a hinge is a
    soft cost, so [[hints]] stating the wrong side, or a hinge's wrong sign, won over it
    silently (every frame-0 hint of a walk inverted: 153 mm, the knees bent forward in
    46 % of the frames)."""
    broken, hinted = [], set()
    for h in limits:
        if not isinstance(h, Hinge):
            continue
        against, bent = hinge_against(h, skeleton, d)
        n, of = int(against.sum()), int(bent.sum())
        if n < max(AGAINST_FRAMES, AGAINST_SHARE * of):
            continue
        broken.append(f"{h.name} in {n} of {of} frames where bent")
        segs = set(involved_segments(h, skeleton))
        on = [x for x in config.hints if skeleton.segment_of(x.child) in segs]
        hinted |= {f"{x.child} ({x.describe()})" for x in on}
    if not broken:
        return []
    blame = (
        f"the [[hints]] on {', '.join(sorted(hinted))} may state the wrong side, or "
        if hinted
        else ""
    )
    return [
        f"the result bends joints against their [[limits]] hinges: {'; '.join(broken)}. "
        f"{blame[0].upper() + blame[1:] if blame else ''}"
        f"{'a' if blame else 'A'} hinge's sign is wrong, this one's or that of another "
        "the fit kept instead (d_in and d_out run from parent to child along the tree)"
    ]


def _flatter_conventions(
    branches: Branches,
    D: np.ndarray,
    uv: np.ndarray,
    seen: np.ndarray,
    root: np.ndarray,
    lengths: np.ndarray,
    camera,
    config: Config,
) -> Branches:
    """Through a pinhole, each block of segments whose side neither a hint nor the limits
    decide (an unresolved segment with the segments below it, none of them named by a
    hint) takes, of its two readings along the rays, the one whose segments lie nearer the
    image plane on average: a convention either way, but off the optical axis the two are
    far apart (a lunge's legs seen side-on 4 m away: in the plane, or 24 deg toward the
    camera), and the body seldom turns its limbs toward the lens. ``D`` (n, K, 2, 3)
    candidate directions, ``uv`` (n, M, 2) px filled, ``seen`` (n, M), ``root`` (n, 3) m."""
    skeleton = config.skeleton
    parents = np.asarray(skeleton.parents)
    decided = branches.decided_by
    named = {skeleton.segment_of(h.child) for h in config.hints}
    signs = branches.signs.copy()
    runs = list(branches.runs)

    def chain(s: np.ndarray) -> np.ndarray:
        return perspective_chain(
            uv, seen, root, parents, lengths, camera, s, branch_directions(D, s)
        )

    def flatness(d: np.ndarray, block: list[int]) -> float:
        return float(np.nanmean(np.abs(d[:, block, 2])))

    now = None  # the current signs' chain, made when first needed, remade only on a flip

    for k, by in enumerate(decided):
        parent_segment = int(parents[k]) - 1
        if by != "unresolved" or (parent_segment >= 0 and decided[parent_segment] == "unresolved"):
            continue  # not the top of an unresolved block
        below = descendants(parents, k + 1)
        block = [k] + [j for j, b in enumerate(decided) if below[j + 1] and b == "unresolved"]
        if named.intersection(block):
            # a hint the fit left out there (both readings satisfy it) still says which:
            # the flatter one was the wrong one in 4 of bench/windows.py's 18 windows
            continue
        mirrored = signs.copy()
        mirrored[:, block] *= -1
        now = chain(signs) if now is None else now
        alt = chain(mirrored)
        if flatness(alt, block) < flatness(now, block) - 1e-9:
            signs, now = mirrored, alt
            for j in block:
                runs[j] = [(a, b, -sg, why, ev) for a, b, sg, why, ev in runs[j]]
    if np.array_equal(signs, branches.signs):
        return branches
    return Branches(signs, decided, runs, branches.cost, branches.passings)


def _ray_depth(uv, pts, parents, camera) -> np.ndarray:
    """(n, K) m: the depth at which weak perspective gives each segment its exact in-plane
    length, the distance of its parent (first-pass positions ``pts`` (n, M, 3) m, camera
    frame) from the ray of its child's pixel ``uv`` (n, M, 2) px."""
    d_perp = ray_distance(pts[:, parents], uv[:, 1:], camera)
    seg_px = np.linalg.norm(segment_vectors_of(uv, parents), axis=-1)
    return np.maximum(d_perp, 1e-9) * focal_px(camera) / np.maximum(seg_px, 1e-9)


def _curve(sub, parents, lengths, camera, scale, opts, anchor, rel=None, z_prev=None):
    """(n,) m: the apparent-size depth curve (:func:`posefit.solvers.depth.depth_curve`),
    scaled to the rule's depth f / scale at the ``anchor`` frame when there is one."""
    f = focal_px(camera)
    z = depth_curve(sub, parents, lengths, f, scale, opts.depth_smoothing, rel, z_prev, camera)
    if anchor is not None and anchor.any():
        z = z * (f / scale) / float(np.median(z[anchor]))
    return z


def _sign_report(branches, skeleton, frames: np.ndarray, seen: np.ndarray) -> dict:
    """Per segment, what decided its sign, its runs, and the plane passings the sign stage
    judged (with how many of their near-plane frames the segment is unseen in: ``seen``
    (n, K) bool, both of its markers observed)."""
    out = {}
    for k, seg in enumerate(skeleton.segments):
        out[segment_name(seg)] = {
            "decided_by": branches.decided_by[k],
            "runs": [
                {
                    "first": int(frames[a]),
                    "last": int(frames[b]),
                    "sign": "toward" if s > 0 else "away",
                    "by": by,
                    "evidence": round(ev, 3),
                }
                for a, b, s, by, ev in branches.runs[k]
            ],
            "passings": [
                {
                    "frame": int(frames[min(at, len(frames) - 1)]),  # at the very end: F
                    "crossed": crossed,
                    "margin": round(margin, 3),
                    "data_margin": round(data, 3),
                    "unseen": _gap_at(band, ~seen[:, k], at),
                }
                for at, crossed, margin, band, data in branches.passings[k]
            ],
        }
    return out


def _gap_at(band: np.ndarray, unseen: np.ndarray, at: int) -> int:
    """Frames in the unseen stretch (``unseen`` (n,) bool) within a passing's near-plane
    frames ``band`` (indices) that holds the passing's frame index ``at`` or the one before:
    the frames the passing was judged across blind. Counting every unseen frame of the band
    blamed a side-on pendulum's passing on all 57 unseen frames of a clip it lies in."""
    hidden = np.zeros(unseen.size, bool)
    hidden[band] = unseen[band]
    for a, b in sign_stretches(hidden.astype(int)) if hidden.size else []:
        if hidden[a] and a <= at and at - 1 <= b:
            return b - a + 1
    return 0


def _refined_across(
    report: dict,
    chosen: np.ndarray,
    d: np.ndarray,
    tau: np.ndarray,
    skeleton: Skeleton,
    frames: np.ndarray,
) -> None:
    """Add to each segment's entry of the sign ``report`` the stretches ``refined_across``
    ([first, last] frame numbers) where the refinement moved it across the image plane,
    out of the band ``tau``, against the sign stage's ``chosen`` (n, K) signs: the runs are
    the sign stage's decisions, the result's signs those of ``d`` (n, K, 3) (a distance limit
    held the left hip opposite the right one: 10 frames the other way at 0.7 of its length,
    while the runs said otherwise)."""
    fitted = np.where(d[..., 2] < 0, 1, -1)
    for k, seg in enumerate(skeleton.segments):
        moved = (fitted[:, k] != chosen[:, k]) & (np.abs(d[:, k, 2]) >= tau[k])
        report[segment_name(seg)]["refined_across"] = [
            [int(frames[a]), int(frames[b])]
            for a, b in sign_stretches(moved.astype(int))
            if moved[a]
        ]


def _unseen_passing_warnings(report: dict) -> list[str]:
    """A warning for each plane passing the sign stage judged where the segment was unseen
    for ``GAP_FRAMES`` frames or more: nothing but the smoothness prior chose between a
    crossing and a turn back there (an arm's forearm hidden for 24 frames, its tilt turning
    back at 0.37 of its length: judged a crossing, mirrored for the rest of the clip, 226 mm
    off at the wrist)."""
    out = []
    for name, seg in report.items():
        for p in seg.get("passings", []):
            if p["unseen"] >= GAP_FRAMES:
                what = "a crossing" if p["crossed"] else "a turn back (no crossing)"
                out.append(
                    f"{name}: a plane passing at frame {p['frame']} was judged {what} across "
                    f"{p['unseen']} frames where the segment is unseen (the smoothness prior "
                    "alone chose it): check its sign on either side in the video (posefit "
                    "solve --suggest-hints names frames there where it is clearly out of the "
                    "image plane, if any)"
                )
    return out


def _relabel_runs(
    branches, signs: np.ndarray, flips: list[Flip], hints: list[tuple[int, int, int]]
) -> None:
    """The sign report's runs after the repair: ``branches.signs`` becomes ``signs`` (n, K),
    and in each flipped segment a run overlapping a flip is decided by ``"reprojection"``
    (its evidence the flip's gain, px²); the others keep what decided them, but a run cut
    off from its hinted frame by a flip is decided by ``"continuity"``. ``hints``: (frame
    index, segment, sign)."""
    branches.signs = signs
    for k in sorted({f.k for f in flips}):
        old = branches.runs[k]
        items = []
        for a, b in sign_stretches(signs[:, k]):
            mine = [f for f in flips if f.k == k and f.first <= b and f.last >= a]
            if mine:
                items.append((int(a), int(b), int(signs[a, k]), "reprojection", mine[-1].gain_px2))
                continue
            by, ev = next(((r[3], r[4]) for r in old if r[0] <= a <= r[1]), ("continuity", 0.0))
            if by == "hint" and not any(kk == k and a <= i <= b for i, kk, _ in hints):
                by = "continuity"
            items.append((int(a), int(b), int(signs[a, k]), by, ev))
        branches.runs[k] = items


def _placed_unseen_warnings(
    placed: np.ndarray, unsupported: np.ndarray, skeleton: Skeleton, frames: np.ndarray
) -> list[str]:
    """The warnings for markers the result places in frames where they are unseen: the root
    between its sightings, and (one line for all of them) markers with one beyond them seen
    there (an elbow hidden, its wrist seen). Such a marker is not invented (what is seen
    beyond it holds it to a circle about the line from its parent), but where on that circle
    comes from the smoothness prior and the limits: an elbow seen at one frame of 60 was
    placed in all, 120 mm off, unsaid, while a leaf's gap was left empty with a warning. One
    line, since a video's scattered dropouts (2 % of 17 markers' frames: 8 markers) would
    otherwise bury the rest in eight. ``placed``, ``unsupported``: (n, M) over the solved
    frames ``frames``."""
    out, items = [], []
    n = len(frames)
    for m, name in enumerate(skeleton.markers):
        gap = ~placed[:, m] & ~unsupported[:, m]
        if not gap.any():
            continue
        count, runs = int(gap.sum()), frame_runs(frames, gap, most=2)
        if m == 0:
            out.append(
                f"the root {name!r} unseen in {count} of {n} frame(s) between its sightings "
                f"({runs}): its image position there is the smoothness prior's, from the "
                "markers seen, not seen (and the poses there are relative to it)"
            )
        else:
            items.append((count, f"{name} {count} of {n} frame(s) ({runs})"))
    if items:
        items.sort(key=lambda c: -c[0])
        listed = "; ".join(text for _, text in items[:MOST_PLACED])
        if len(items) > MOST_PLACED:
            listed += f"; and {len(items) - MOST_PLACED} more marker(s)"
        out.append(
            f"placed where unseen while a marker beyond is seen: {listed}. Each lies on the "
            "circle the segment lengths leave it about the line from its parent to the "
            "marker seen beyond it, at the point the smoothness prior (and any [[limits]]) "
            "choose: a frame or two follows its neighbours, a long gap can be far off"
        )
    return out


MOST_PLACED = 6  # markers the placed-unseen warning names before it counts the rest


# m: a distance that leaves a marker on a circle this small pins it (about the fit's own
# error on seen markers, bench/windows.py: 35-55 mm)
PINNED_RADIUS = 0.05
# m: a pinned marker is read at its sibling's mirror image only if that is where it lies to
# within this, a few pixels at a few metres: the CMU walks' shoulders (171 degrees at the
# thorax, 2.7 cm) read so scored 1-3 mm worse on bench/windows.py's windows seen side-on
MIRROR_RADIUS = 0.01


def held_by_distance(
    seen: np.ndarray, distances: list[Distance], skeleton: Skeleton
) -> list[tuple[int, int, np.ndarray, float]]:
    """(marker, sibling, frames (F,) bool, radius m) for each marker a distance limit pins
    to a seen sibling: two children of one parent, their lengths and the distance between
    them leaving the marker on a circle of ``radius`` at most ``PINNED_RADIUS`` m about the
    line from the parent through the sibling (two hips of one bone: on that line, radius
    0), in the frames where the sibling and the parent are seen. ``seen``: (F, M)."""
    parents = skeleton.parents
    lengths = np.asarray(skeleton.lengths)
    out = []
    for h in distances:
        for m, j in ((h.a, h.b), (h.b, h.a)):
            if m == 0 or j == 0 or parents[m - 1] != parents[j - 1]:
                continue
            lm, lj = lengths[m - 1], lengths[j - 1]
            # the angle at the parent between the two, from the law of cosines
            cos = np.clip((lm**2 + lj**2 - h.distance**2) / (2 * lm * lj), -1.0, 1.0)
            radius = float(lm * np.sqrt(1.0 - cos**2))
            if radius <= PINNED_RADIUS:
                out.append((int(m), int(j), seen[:, j] & seen[:, parents[m - 1]], radius))
    return out


def _mirrored(tracks: Tracks, pins: list, skeleton: Skeleton) -> Tracks:
    """``tracks`` with each pinned marker (:func:`held_by_distance`) observed, where it is not,
    at its sibling's mirror image through their parent scaled by their lengths, if the pin
    puts it there within ``MIRROR_RADIUS``; those observations weigh as the sibling's. The
    sign stage's evidence, not the refinement's."""
    pins = [pin for pin in pins if pin[3] <= MIRROR_RADIUS]
    if not pins:
        return tracks
    uv, weight = tracks.uv.copy(), tracks.weight.copy()
    lengths = np.asarray(skeleton.lengths)
    for m, j, frames, _ in pins:
        p = skeleton.parents[m - 1]
        at = frames & ~tracks.observed[:, m]
        ratio = lengths[m - 1] / lengths[j - 1]
        uv[at, m] = tracks.uv[at, p] - ratio * (tracks.uv[at, j] - tracks.uv[at, p])
        weight[at, m] = weight[at, j]
    return dataclasses.replace(tracks, uv=uv, weight=weight)


def _supported(seen: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(F, M) bool: the marker, or one of its descendants, is seen in that frame; the root
    always is (results are relative to it). ``seen``: (F, M); ``parents``: (M-1,)."""
    out = seen.copy()
    out[:, 0] = True
    for k in range(len(parents) - 1, -1, -1):  # children come after their parents
        out[:, parents[k]] |= out[:, k + 1]
    return out
