"""The seed paper's closed-form method, reproduced exactly and generalised to any tree.

Per segment and frame (seed formulas 1.1-1.6, 2.1): the projected length l' (px), the
scale s (px/m, see :mod:`posefit.scale`) and the true length L (m) give
cos α = l' / (s L); the child's depth differs from its parent's by ± l' tan α =
± sqrt((s L)² - l'²) px, chained out from the root. Where cos α > 1 the closed form has no
answer: the segment (and everything beyond it) is left empty (NaN), as the paper's
spreadsheet shows, unless ``clamp`` sets cos α = 1 there.

Signs: the paper adds the first segment's depth toward the camera (the elbow is raised,
formula 1.5) and takes the next away (the wrist, 1.6). Generalised, a segment at odd depth
in the tree (1, 3, ...) defaults to ``toward`` and one at even depth to ``away``;
``[[segments]] naive_sign`` overrides one segment for all frames, and ``[[hints]]`` override
it from the hint's frame on (the first hint of a segment also covers the frames before it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import hints_without_data, parse_options
from ..errors import SolveError
from ..model import TOWARD, Config, Poses, Result, Tracks
from ..scale import closed_form_scale, projected_lengths
from ..skeleton import depths
from .hints import frame_list

_COS_TOLERANCE = 1e-9


@dataclass(frozen=True)
class NaiveOptions:
    """``[naive]`` settings. ``clamp``: cos α > 1 becomes 1 (depth 0) instead of empty;
    ``signs``: child marker -> "toward"/"away", the sign for all frames (from
    ``naive_sign`` in ``[[segments]]``)."""

    clamp: bool = False
    signs: dict[str, str] = field(default_factory=dict)


def default_signs(config: Config, frames: np.ndarray) -> np.ndarray:
    """(F, M-1) int: +1 where the child is taken nearer the camera than its parent, -1 farther,
    from the tree depth rule, ``naive_sign`` and ``[[hints]]`` (see the module docstring)."""
    skeleton = config.skeleton
    opts = parse_options(NaiveOptions, config.options.get("naive"), name="naive")
    per_segment = np.where(depths(skeleton) % 2 == 1, 1, -1)
    for child, sign in opts.signs.items():
        per_segment[skeleton.segment_of(child)] = 1 if sign == TOWARD else -1
    signs = np.tile(per_segment, (len(frames), 1))
    for k in range(len(skeleton.segments)):
        hints = sorted(
            (h for h in config.hints if skeleton.segment_of(h.child) == k), key=lambda h: h.frame
        )
        for j, h in enumerate(hints):
            start = -np.inf if j == 0 else h.frame
            signs[frames >= start, k] = 1 if h.depth == TOWARD else -1
    return signs


def solve_naive(
    tracks: Tracks,
    config: Config,
    *,
    clamp: bool | None = None,
    signs: np.ndarray | None = None,
    **unknown: Any,
) -> Result:
    """The seed's closed form on prepared ``tracks`` (markers in skeleton order).

    ``signs``: optional (F, M-1) array of +1/-1 replacing the sign rule (e.g. an oracle in
    benchmarks). Returns a Result whose ``info`` holds ``cos_alpha`` (F, M-1), unclamped, NaN
    where a segment is unseen.
    """
    if unknown:
        raise SolveError(f"unknown naive option(s): {', '.join(sorted(unknown))}")
    skeleton = config.skeleton
    opts = parse_options(
        NaiveOptions, config.options.get("naive"), name="naive", source=config.source
    )
    clamp = opts.clamp if clamp is None else clamp
    camera = config.camera
    estimate = closed_form_scale(tracks, skeleton, config.scale, camera, source=config.source)
    s = estimate.scale
    F, M = tracks.n_frames, skeleton.n_markers
    lp = projected_lengths(tracks, skeleton)  # (F, M-1) px
    true_px = s * skeleton.lengths  # (M-1,) px
    cos = lp / true_px
    # The segment that sets the scale has cos α = 1 up to rounding: not a failure.
    failed = cos > 1.0 + _COS_TOLERANCE
    if signs is None:
        signs = default_signs(config, tracks.frames)
    elif signs.shape != (F, M - 1):
        raise ValueError(f"signs: expected shape {(F, M - 1)}, got {signs.shape}")
    with np.errstate(invalid="ignore"):
        depth_px = np.sqrt(np.maximum(true_px**2 - lp**2, 0.0))
    depth_px[failed & (not clamp)] = np.nan
    # OpenCV axes: toward the camera is -Z.
    dz = -signs * depth_px / s
    xyz = np.full((F, M, 3), np.nan)
    root_uv = tracks.uv[:, 0]
    xyz[:, 0] = np.where(np.isfinite(root_uv).all(axis=1)[:, None], 0.0, np.nan)
    for k, p in enumerate(skeleton.parents):
        m = k + 1
        xy = (tracks.uv[:, m] - root_uv) / s
        z = xyz[:, p, 2] + dz[:, k]
        ok = np.isfinite(z) & np.isfinite(xy).all(axis=1)
        xyz[ok, m, :2] = xy[ok]
        xyz[ok, m, 2] = z[ok]
    uv_fit = root_uv[:, None, :] + s * xyz[..., :2]
    status = ["ok" if np.isfinite(xyz[i]).all() else "incomplete" for i in range(F)]
    warnings = []
    if estimate.source == "min_feasible":
        warnings.append(
            "scale is the smallest feasible one (a lower bound): give [camera] scale or a "
            "[scale] rule if it is known"
        )
    no_root = int((~tracks.observed[:, 0]).sum())
    if no_root:
        # the summary said "45 / 60 frames" and no line said why
        warnings.append(
            f"the root {skeleton.root!r} is unseen in {no_root} frame(s): left empty there "
            "(the closed form measures every depth from it)"
        )
    never = [m for j, m in enumerate(skeleton.markers) if j and not tracks.observed[:, j].any()]
    if never:
        warnings.append(
            f"marker(s) never seen: {', '.join(never)}: left empty, with the markers beyond them"
        )
    warnings += hints_without_data(config, tracks.frames)
    warnings += _flat_hint_warnings(config, tracks.frames, cos, estimate.frame)
    n_fail = int(failed.sum())
    if n_fail and not clamp:
        warnings.append(f"cos α > 1 in {n_fail} segment-frame(s): left empty (use --clamp)")
    alpha = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    alpha[failed & (not clamp)] = np.nan
    info = {
        "scale_detail": estimate.detail,
        "clamp": clamp,
        "cos_alpha": cos,
        "alpha_deg": alpha,
    }
    poses = Poses(skeleton.markers, tracks.frames, xyz)
    return Result(
        method="naive",
        poses=poses,
        uv_fit=uv_fit,
        scale=s,
        scale_source=estimate.source,
        cos_failures=failed,
        signs=signs,
        status=status,
        warnings=warnings,
        info=info,
    )


FLAT_COS = 0.99  # cos α from which a segment looks its full length (tilt under 0.14 L, 8 deg)


def _flat_hint_warnings(
    config: Config, frames: np.ndarray, cos: np.ndarray, rule_frame: int | None
) -> list[str]:
    """One line per segment for its one-frame hints where it looks its full length (cos α
    from ``FLAT_COS`` to 1; above 1 the frame is a failure of its own): its depth there is
    about 0 whichever the sign, yet the sign is carried to the next hint (a tester's truth
    hint at an exactly in-plane frame 0 mirrored an arm's first 78 frames: 200 mm, with no
    word). Not the scale rule's own segment at its frame (``rule_frame``), which the rule
    lays in the plane (the seed's formula 1.2 at frame 0)."""
    skeleton = config.skeleton
    row = {int(f): i for i, f in enumerate(frames)}
    ruled = config.scale.segment
    flat: dict[int, list[int]] = {}
    for h in config.hints:
        k = skeleton.segment_of(h.child)
        i = row.get(h.frame)
        if h.last is not None or i is None or not FLAT_COS <= cos[i, k] <= 1 + _COS_TOLERANCE:
            continue
        seg = skeleton.segments[k]
        if h.frame == rule_frame and ruled is not None and set(ruled) == {seg.parent, seg.child}:
            continue
        flat.setdefault(k, []).append(h.frame)
    out = []
    for k, at in flat.items():
        seg = skeleton.segments[k]
        where = f"hint at frame {at[0]}" if len(at) == 1 else f"hints at frames {frame_list(at)}"
        out.append(
            f"{where} ({seg.child}): {seg.parent}-{seg.child} looks its full length there "
            "(in the image plane: its depth is about 0 either way), yet the sign is carried "
            "to the next hint; give the hint where the segment is clearly tilted"
        )
    return out
