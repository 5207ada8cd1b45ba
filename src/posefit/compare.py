"""``posefit compare``: the seed's closed form and the fit on the same input, side by side.

The per-method numbers are :func:`posefit.report.build_report`'s (so they equal what
``posefit solve --report`` writes for that method), plus smoothness and a summary of the
depth-sign decisions; with a ground truth, the metrics of :mod:`posefit.metrics`.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError, PosefitError
from .frames import frame_runs
from .io.atomic import atomic_text, output_batch
from .metrics import align, mpjpe_per_marker_mm, score, smoothness
from .model import Config, Poses, Result, Tracks
from .pipeline import check_options, prepare_tracks, solve_prepared
from .report import _jsonable, build_report
from .skeleton import segment_name

log = logging.getLogger("posefit")

METHODS = ("naive", "optimize")

# What compare.json copies from each method's solve report, unchanged.
REPORT_KEYS = (
    "frames",
    "frames_reconstructed",
    "frames_incomplete",
    "cos_alpha_gt_1_total",
    "cos_alpha_gt_1",
    "scale_px_per_m",
    "scale_source",
    "root_depth_m_median",
    "reprojection_rms_px",
    "reprojection_rms_px_per_marker",
    "segment_length_error_max_m",
    "wall_time_s",
    "warnings",
)


class Comparison(dict):
    """compare.json's content (a plain JSON-able dict), carrying the prepared tracks and the
    :class:`Result` of each method as attributes for the figures and the recording."""

    tracks: Tracks
    results: dict[str, Result]


def run_methods(
    prepared: Tracks, config: Config, methods: tuple[str, ...] = METHODS
) -> tuple[dict[str, Result], dict[str, str]]:
    """Solve ``prepared`` with each method; returns (results, {method: why it did not run}).

    A method whose solver is not installed, or that cannot solve these data (a
    :class:`PosefitError`), is left out with the reason, so the other one is still shown.
    """
    results: dict[str, Result] = {}
    skipped: dict[str, str] = {}
    for m in methods:
        try:
            results[m] = solve_prepared(prepared, config, method=m)
        except ModuleNotFoundError as exc:
            if not (exc.name or "").startswith("posefit."):
                raise
            skipped[m] = f"not available in this posefit ({exc.name})"
        except PosefitError as exc:
            skipped[m] = str(exc)
    return results, skipped


def sign_summary(config: Config, result: Result) -> dict[str, Any]:
    """Counts of segment-frames taken toward (+1) / away (-1) / undecided (0) among the
    reconstructed ones, and how often each segment's sign flips between consecutive frames."""
    sk = config.skeleton
    if result.signs is None:
        return {"toward": None, "away": None, "undecided": None, "flips": None}
    signs = np.asarray(result.signs, dtype=int)
    xyz = result.poses.xyz
    have = np.isfinite(xyz[:, 1:]).all(axis=-1) & np.isfinite(xyz[:, sk.parents]).all(axis=-1)
    s = np.where(have, signs, 0)
    decided = s != 0
    flips = (s[1:] != s[:-1]) & decided[1:] & decided[:-1]
    return {
        "toward": int((s > 0).sum()),
        "away": int((s < 0).sum()),
        "undecided": int((~decided).sum()),
        "flips": int(flips.sum()),
        "flips_per_segment": {
            segment_name(seg): int(flips[:, k].sum()) for k, seg in enumerate(sk.segments)
        },
    }


def _fps(tracks: Tracks) -> float | None:
    if tracks.time is None or tracks.n_frames < 2:
        return None
    dt = np.diff(np.asarray(tracks.time, dtype=float)) / np.diff(tracks.frames)
    dt = dt[np.isfinite(dt) & (dt > 0)]
    return float(1.0 / np.median(dt)) if dt.size else None


def method_summary(
    prepared: Tracks, config: Config, result: Result, truth: Poses | None = None
) -> dict[str, Any]:
    """One method's column of the comparison (JSON-able)."""
    report = build_report(prepared, config, result)
    out: dict[str, Any] = {k: report.get(k) for k in REPORT_KEYS}
    xyz = result.poses.xyz
    out["smoothness_m2_per_frame4"] = smoothness(xyz)
    fps = _fps(prepared)
    out["smoothness_m2_per_s4"] = smoothness(xyz, fps) if fps else None
    out["sign_decisions"] = sign_summary(config, result)
    if truth is not None:
        out["truth"] = truth_summary(config, result, truth)
    return _jsonable(out)


def truth_summary(config: Config, result: Result, truth: Poses) -> dict[str, Any]:
    """MPJPE (mm) overall and per marker, wrong-sign percentage, against ``truth``."""
    try:
        a = align(truth, result.poses)
    except ValueError as exc:
        raise PosefitError(f"the truth file cannot score this result: {exc}") from exc
    scores = score(a.truth, a.estimate, config.skeleton.parents)
    per_marker = mpjpe_per_marker_mm(a.truth, a.estimate)
    fraction = scores["wrong_sign_fraction"]
    # MPJPE is over what the result places: beside it, how much of the truth that is (a
    # track lost after frame 1 scored 0.05 mm over 1 of 60 frames, read as the better one)
    known = np.isfinite(a.truth[:, 1:, 0])
    placed = known & np.isfinite(a.estimate[:, 1:, 0])
    return {
        "placed_percent": 100.0 * float(placed.sum()) / max(int(known.sum()), 1),
        "mpjpe_mm": scores["mpjpe_mm"],
        "mpjpe_reflected_mm": scores["mpjpe_reflected_mm"],
        "mpjpe_mm_per_marker": {m: per_marker[j] for j, m in enumerate(a.markers) if j > 0},
        "wrong_sign_percent": 100.0 * fraction if np.isfinite(fraction) else None,
        "sign_segment_frames": int(scores["sign_segment_frames"]),
        "failed_fraction": scores["failed_fraction"],
        "frames_scored": len(a.frames),
    }


def check_truth(truth: Poses, config: Config, tracks: Tracks, *, path: str | None = None) -> Poses:
    """``truth`` cut to the frames of ``tracks``, checked before any solve runs.

    A marker of the skeleton the truth lacks, or no frame in common, is an
    :class:`InputError` naming ``path``; truth frames the tracks do not have are left out with a
    warning (they were not asked for, so they are not scored as failed).
    """
    missing = [m for m in config.skeleton.markers if m not in truth.markers]
    if missing:
        raise InputError(f"the truth has no marker(s) {', '.join(missing)}", path=path)
    keep = np.isin(truth.frames, tracks.frames)
    if not keep.any():
        raise InputError(
            f"no frame of the truth is in the tracks (truth {_span(truth.frames)}, "
            f"tracks {_span(tracks.frames)})",
            path=path,
        )
    if not keep.all():
        log.warning(
            "%s: %d frame(s) of the truth are not in the tracks: not scored",
            path or "truth",
            int((~keep).sum()),
        )
    # frames the truth has but cannot score are _scorable's warning, not this one's too
    covered = np.isin(tracks.frames, truth.frames[keep])
    keep &= _scorable(truth, config, keep, path)
    if not covered.all():
        # not an error (a truth of part of a take), but the scores are then over part of it
        log.warning(
            "%s: the truth covers %d of the %d frames of the tracks: only those are scored",
            path or "truth",
            int(covered.sum()),
            covered.size,
        )
    ratio = _length_ratio(truth, config)
    if ratio is not None and not 1 / TRUTH_LENGTH_TOLERANCE < ratio < TRUTH_LENGTH_TOLERANCE:
        # a truth in millimetres scored 323,000 mm MPJPE without a word
        log.warning(
            "%s: the truth's segments are %.3g times as long as the config's (median): is it "
            "in metres, and of the same subject? The scores compare unlike lengths",
            path or "truth",
            ratio,
        )
    extra = {k: v[keep] for k, v in truth.extra.items()}
    return Poses(truth.markers, truth.frames[keep], truth.xyz[keep], extra)


def _scorable(truth: Poses, config: Config, keep: np.ndarray, path: str | None) -> np.ndarray:
    """(F,) bool over the truth's frames: those that can score a result, the root and some
    marker beyond it given (the scores are relative to the root: a truth whose root rows
    were blank scored nothing while compare.json said 60 frames scored, unwarned). The
    others among ``keep`` are warned about by their frames; a truth that never gives the
    root, or nothing beyond it, is an :class:`InputError`."""
    sk = config.skeleton
    given = np.isfinite(np.asarray(truth.xyz, dtype=float)).all(axis=-1)  # (F, M_truth)
    index = [truth.markers.index(m) for m in sk.markers]
    root, beyond = given[:, index[0]], given[:, index[1:]].any(axis=1)
    name = path or "truth"
    if not (root & keep).any():
        raise InputError(
            f"the truth never gives the root {sk.root!r} (its X, Y, Z are empty in every "
            "frame the tracks have): the scores are relative to it",
            path=path,
        )
    if not (root & beyond & keep).any():
        raise InputError(
            f"the truth gives no marker but the root {sk.root!r} in any frame the tracks "
            "have: nothing to score",
            path=path,
        )
    for lost, why in (
        (keep & ~root, f"no root {sk.root!r} (the scores are relative to it)"),
        (keep & root & ~beyond, "no marker but the root"),
    ):
        if lost.any():
            log.warning(
                "%s: the truth gives %s in %d frame(s) (%s): not scored",
                name,
                why,
                int(lost.sum()),
                frame_runs(truth.frames, lost),
            )
    return root & beyond


TRUTH_LENGTH_TOLERANCE = 1.25  # truth/config segment length ratio beyond which to warn


def _length_ratio(truth: Poses, config: Config) -> float | None:
    """The median over segments of (the truth's median length / the config's length), or
    None where the truth never shows a segment."""
    index = {m: i for i, m in enumerate(truth.markers)}
    xyz = np.asarray(truth.xyz, dtype=float)
    ratios = []
    for seg in config.skeleton.segments:
        d = np.linalg.norm(xyz[:, index[seg.child]] - xyz[:, index[seg.parent]], axis=-1)
        d = d[np.isfinite(d)]
        if d.size:
            ratios.append(float(np.median(d)) / seg.length)
    return float(np.median(ratios)) if ratios else None


def _span(frames: np.ndarray) -> str:
    return f"frames {int(frames[0])}-{int(frames[-1])}" if len(frames) else "no frames"


def compare(tracks: Tracks, config: Config, truth: Poses | None = None) -> Comparison:
    """Run naive and optimize on the same ``tracks`` (as read; prepared here once) and
    summarise both. The returned dict is compare.json; ``.results`` holds the Results and
    ``.tracks`` the prepared tracks."""
    check_options(config)  # a config mistake stops here, it does not skip one method
    prepared = prepare_tracks(tracks, config)
    results, skipped = run_methods(prepared, config)
    if not results:
        # One error line: the reasons (each naming its file) once, not as warnings first.
        reasons = set(skipped.values())
        if len(reasons) == 1:
            raise PosefitError(reasons.pop())
        raise PosefitError(
            "no method could run: " + "; ".join(f"{m}: {why}" for m, why in skipped.items())
        )
    for m, why in skipped.items():
        log.warning("%s: not compared: %s", m, why)
    comparison = Comparison(
        {
            "input": tracks.source,
            "config": config.source,
            "camera_model": config.camera.model,
            "frames": prepared.n_frames,
            "markers": list(config.skeleton.markers),
            "truth": None if truth is None else "given",
            "methods": {m: method_summary(prepared, config, r, truth) for m, r in results.items()},
            "skipped": skipped,
        }
    )
    comparison.results = results
    comparison.tracks = prepared
    return comparison


def _fmt(value: Any, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_table(comparison: dict[str, Any]) -> str:
    """The side-by-side table the CLI prints: one row per quantity, one column per method."""
    methods = list(comparison["methods"])
    cols = [comparison["methods"][m] for m in methods]
    rows: list[tuple[str, list[str]]] = [
        ("frames reconstructed", [f"{c['frames_reconstructed']} / {c['frames']}" for c in cols]),
        ("cos α > 1 (segment-frames)", [str(c["cos_alpha_gt_1_total"]) for c in cols]),
        ("scale (px/m)", [_fmt(c["scale_px_per_m"], ".2f") for c in cols]),
    ]
    if any(c["root_depth_m_median"] is not None for c in cols):
        rows.append(
            ("root depth (m, median)", [_fmt(c["root_depth_m_median"], ".3f") for c in cols])
        )
    rows += [
        ("reprojection RMS (px)", [_fmt(c["reprojection_rms_px"], ".3f") for c in cols]),
        ("max length error (m)", [_fmt(c["segment_length_error_max_m"], ".2e") for c in cols]),
        ("smoothness (m²/frame⁴)", [_fmt(c["smoothness_m2_per_frame4"], ".3e") for c in cols]),
        (
            "signs toward/away/undecided",
            [
                "/".join(_fmt(c["sign_decisions"][k], "d") for k in ("toward", "away", "undecided"))
                for c in cols
            ],
        ),
        ("sign flips", [_fmt(c["sign_decisions"]["flips"], "d") for c in cols]),
        ("wall time (s)", [_fmt(c["wall_time_s"], ".3f") for c in cols]),
    ]
    if all("truth" in c for c in cols) and cols:
        rows += [
            (
                "placed (% of the truth's)",
                [_fmt(c["truth"]["placed_percent"], ".1f") for c in cols],
            ),
            ("MPJPE (mm)", [_fmt(c["truth"]["mpjpe_mm"], ".1f") for c in cols]),
            (
                "MPJPE, one Z mirror (mm)",
                [_fmt(c["truth"]["mpjpe_reflected_mm"], ".1f") for c in cols],
            ),
            ("wrong sign (%)", [_fmt(c["truth"]["wrong_sign_percent"], ".1f") for c in cols]),
        ]
        for marker in cols[0]["truth"]["mpjpe_mm_per_marker"]:
            rows.append(
                (
                    f"  MPJPE {marker} (mm)",
                    [_fmt(c["truth"]["mpjpe_mm_per_marker"].get(marker), ".1f") for c in cols],
                )
            )
    head = ["", *methods]
    table = [head] + [[name, *vals] for name, vals in rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(head))]
    lines = [
        "  ".join(
            cell.ljust(w) if i == 0 else cell.rjust(w)
            for i, (cell, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in table
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    for m, why in comparison.get("skipped", {}).items():
        lines.append(f"{m}: not run: {why}")
    return "\n".join(lines)


def write_compare(
    outdir: str | Path,
    tracks: Tracks,
    config: Config,
    comparison: dict[str, Any],
    results: dict[str, Result] | None = None,
    truth: Poses | None = None,
) -> list[Path]:
    """Write ``compare.json``, the figures (PNG) and ``compare.rrd`` (both methods) into
    ``outdir``; returns the paths written.

    ``tracks``: the tracks as given to :func:`compare` (prepared here); when ``comparison``
    came from :func:`compare` its already prepared ``comparison.tracks`` are used instead.
    ``results`` default to ``comparison.results``.
    """
    from .viz.plots import save_figures
    from .viz.recording import write_recording

    outdir = Path(outdir)
    results = results if results is not None else comparison.results
    prepared = getattr(comparison, "tracks", None)
    tracks = prepared if prepared is not None else prepare_tracks(tracks, config)
    json_path = outdir / "compare.json"
    # All files land together or none does; a file of an earlier run into this folder that
    # this one does not write (truth_error.png after a run with --truth) is removed, so that
    # the folder never mixes two runs.
    with output_batch() as batch:
        with atomic_text(json_path) as fh:
            json.dump(dict(comparison), fh, indent=2, ensure_ascii=False)
            fh.write("\n")
        paths = [json_path, *save_figures(outdir, tracks, config, results, truth)]
        rrd = outdir / "compare.rrd"
        write_recording(rrd, tracks, config, results)
        written = {*paths, rrd}
        for stale in compare_outputs(outdir, truth=True):
            if stale not in written:
                batch.remove_stale(stale)
    return [*paths, rrd]


def compare_outputs(outdir: str | Path, truth: bool) -> list[Path]:
    """The files :func:`write_compare` writes into ``outdir``, with or without a truth."""
    from .viz.plots import figure_stems

    outdir = Path(outdir)
    figures = [outdir / f"{stem}.png" for stem in figure_stems(truth)]
    return [outdir / "compare.json", *figures, outdir / "compare.rrd"]
