"""Metrics of one solve, for ``--report`` JSON and the CLI's summary table."""

from __future__ import annotations

from typing import Any

import numpy as np

from .hint_requests import HintRequest, result_hint_requests
from .model import Config, Result, Tracks
from .pipeline import reprojection_errors
from .skeleton import segment_name, segment_vectors


def _rms(values: np.ndarray) -> float | None:
    v = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(v**2))) if v.size else None


def _jsonable(value: Any) -> Any:
    """Numpy scalars and arrays -> plain JSON values (NaN -> None)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating | float):
        return float(value) if np.isfinite(value) else None
    return value


def build_report(
    tracks: Tracks, config: Config, result: Result, requests: list[HintRequest] | None = None
) -> dict[str, Any]:
    """A JSON-able summary of ``result`` on prepared ``tracks``.

    Reprojection RMS in px over observed, reconstructed points; segment-length error in m
    (max |length - L| over reconstructed segment-frames); counts of cos α > 1 per segment;
    ``hint_requests``: the frames where a hint would help most (``requests``, else
    :func:`posefit.hint_requests.hint_requests` of the result).
    """
    skeleton = config.skeleton
    xyz = result.poses.xyz
    err = reprojection_errors(tracks, result)  # (F, M) px
    seg_len = np.linalg.norm(segment_vectors(skeleton, xyz), axis=-1)  # (F, M-1) m
    len_err = np.abs(seg_len - skeleton.lengths)
    names = [segment_name(s) for s in skeleton.segments]
    reconstructed = np.isfinite(xyz).all(axis=(1, 2))
    # the root is (0, 0, 0) in every frame that has a pose at all
    partial = ~reconstructed & np.isfinite(xyz[:, 1:]).all(axis=2).any(axis=1)
    cos_fail = result.cos_failures
    report: dict[str, Any] = {
        "method": result.method,
        "input": tracks.source,
        "config": config.source,
        "frames": tracks.n_frames,
        "frames_reconstructed": int(reconstructed.sum()),
        "frames_incomplete": int((~reconstructed).sum()),
        "frames_in_part": int(partial.sum()),
        "frames_with_missing_markers": int((~tracks.observed).any(axis=1).sum()),
        "markers": list(skeleton.markers),
        "camera_model": config.camera.model,
        "scale_px_per_m": result.scale,
        "scale_source": result.scale_source,
        "scale_detail": result.info.get("scale_detail"),
        "root_depth_m_median": (
            float(np.nanmedian(result.root_depth)) if result.root_depth is not None else None
        ),
        "reprojection_rms_px": _rms(err),
        "reprojection_rms_px_per_marker": {
            m: _rms(err[:, j]) for j, m in enumerate(skeleton.markers)
        },
        "segment_length_error_max_m": (
            float(np.nanmax(len_err)) if np.isfinite(len_err).any() else None
        ),
        "cos_alpha_gt_1": {
            n: int(cos_fail[:, k].sum()) if cos_fail is not None else 0 for k, n in enumerate(names)
        },
        "cos_alpha_gt_1_total": int(cos_fail.sum()) if cos_fail is not None else 0,
        "status_per_frame": list(result.status),
        "warnings": list(result.warnings),
        "wall_time_s": result.wall_time_s,
    }
    report["hint_requests"] = [
        {
            "frame": r.frame,
            "parent": r.parent,
            "child": r.child,
            "fit_reads": r.depth,
            "tilt": r.tilt,
        }
        for r in (result_hint_requests(result, config) if requests is None else requests)
    ]
    if result.signs is not None:
        report["signs_per_frame"] = {n: result.signs[:, k] for k, n in enumerate(names)}
    extra = {k: v for k, v in result.info.items() if k not in ("cos_alpha", "alpha_deg")}
    report["info"] = extra
    return _jsonable(report)


def _frames_line(report: dict[str, Any]) -> str:
    """ "N / F", and how many more frames have a pose with some markers empty."""
    line = f"{report['frames_reconstructed']} / {report['frames']}"
    if report.get("frames_in_part"):
        line += f"  (and {report['frames_in_part']} in part: some markers empty)"
    return line


def format_summary(report: dict[str, Any]) -> str:
    """A short human-readable table of a report, for the terminal."""

    def fmt(value: Any, spec: str) -> str:
        return "-" if value is None else format(value, spec)

    rows = [
        ("method", report["method"]),
        ("frames reconstructed", _frames_line(report)),
        ("camera", report["camera_model"]),
        ("scale (px/m)", f"{fmt(report['scale_px_per_m'], '.2f')}  [{report['scale_source']}]"),
    ]
    if report.get("root_depth_m_median") is not None:
        depth = fmt(report["root_depth_m_median"], ".3f")
        mode = (report.get("info") or {}).get("scale", {}).get("depth")
        rows.append(("root depth (m, median)", f"{depth}  [{mode}]" if mode else depth))
    flips = (report.get("info") or {}).get("sign_repair") or []
    if flips:
        where = ", ".join(f"{f['segment']} {f['first']}..{f['last']}" for f in flips[:3])
        more = f" and {len(flips) - 3} more" if len(flips) > 3 else ""
        rows.append(("signs flipped (the images)", f"{len(flips)}: {where}{more}"))
    rows += [
        ("reprojection RMS (px)", fmt(report["reprojection_rms_px"], ".3f")),
        ("max length error (m)", fmt(report["segment_length_error_max_m"], ".2e")),
        ("cos α > 1 (segment-frames)", str(report["cos_alpha_gt_1_total"])),
        ("frames to check for hints", f"{len(report['hint_requests'])}  [--suggest-hints]"),
        ("wall time (s)", fmt(report["wall_time_s"], ".3f")),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
