"""Matplotlib figures of a solve, returned (never shown) and saved as PNG.

Figures are built on :class:`matplotlib.figure.Figure` with an Agg canvas, never through
pyplot: no global state, no display needed, safe in a headless CLI. Shapes: F frames,
M markers, S = M - 1 segments; lengths in metres, image points in pixels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..io.atomic import atomic_path
from ..model import Config, Poses, Result, Skeleton, Tracks
from .series import alpha_deg, method_color, reprojection_rms_px, segment_names

DPI = 110


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _rgb(method: str) -> tuple[float, float, float]:
    r, g, b = method_color(method)
    return (r / 255, g / 255, b / 255)


def _marker_colors(n: int) -> list:
    cmap = colormaps["tab20"]
    return [cmap(i % 20) for i in range(n)]


def trajectory_figure(skeleton: Skeleton, results: dict[str, Result]) -> Figure:
    """The 3D path of every marker, one panel per method (the seed paper's Fig. 8/11/14).

    Camera axes drawn upright: X right, Z (depth, away from the camera) into the page, and
    -Y up, so the body is not upside down. Frames a method did not reconstruct are gaps.
    """
    methods = list(results)
    fig = _figure(5.0 * max(len(methods), 1), 4.8)
    colors = _marker_colors(skeleton.n_markers)
    for i, m in enumerate(methods):
        ax = fig.add_subplot(1, len(methods), i + 1, projection="3d")
        xyz = np.asarray(results[m].poses.xyz, dtype=float)
        for j, name in enumerate(skeleton.markers[1:], start=1):
            ax.plot(xyz[:, j, 0], xyz[:, j, 2], -xyz[:, j, 1], color=colors[j], lw=1, label=name)
        ax.scatter([0], [0], [0], color="k", s=12, label=f"{skeleton.root} (root)")
        ax.set_xlabel("X (m)")
        ax.set_ylabel("Z depth (m)")
        ax.set_zlabel("-Y up (m)")
        ax.set_title(f"{m}: marker trajectories")
        ax.set_box_aspect(None, zoom=0.85)  # room for the axis labels
        if i == 0 and skeleton.n_markers <= 20:
            ax.legend(fontsize=6, loc="upper left")
    return fig


def alpha_figure(
    skeleton: Skeleton, results: dict[str, Result], frames: np.ndarray | None = None
) -> Figure:
    """Each segment's angle out of the image plane α (degrees) over frames, every method in
    one panel per segment; the frames where the closed form had cos α > 1 are marked with
    red ticks along the panel's bottom (the seed paper's Fig. 7 as a picture)."""
    names = segment_names(skeleton)
    S = len(names)
    ncols = min(4, S)
    nrows = -(-S // ncols)
    fig = _figure(3.6 * ncols, 2.4 * nrows + 0.4)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False, sharex=True)).ravel()
    for k, seg in enumerate(names):
        ax = axes[k]
        for m, r in results.items():
            f = np.asarray(r.poses.frames if frames is None else frames)
            alpha = alpha_deg(skeleton, r.poses.xyz)[:, k]
            ax.plot(f, alpha, color=_rgb(m), lw=1.6 if m == "optimize" else 1.0, label=m)
            if r.cos_failures is not None:
                bad = np.asarray(r.cos_failures, dtype=bool)[:, k]
                if bad.any():
                    ax.plot(
                        f[bad],
                        np.full(int(bad.sum()), 0.03),
                        "|",
                        color="red",
                        ms=8,
                        transform=ax.get_xaxis_transform(),
                        label=f"{m}: cos α > 1",
                    )
        ax.axhline(0.0, color="0.7", lw=0.6)
        if not any(np.isfinite(ln.get_ydata()).any() for ln in ax.get_lines()[:-1]):
            ax.set_ylim(-90.0, 90.0)  # nothing reconstructed: show the full range of α
        ax.set_title(seg, fontsize=8)
        ax.set_ylabel("α (deg)", fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in axes[S:]:
        ax.set_visible(False)
    # The lowest panel of each column carries the frame axis (sharex hides the others').
    for col in range(ncols):
        last = axes[:S][col::ncols][-1]
        last.xaxis.set_tick_params(labelbottom=True)
        last.xaxis.set_major_locator(MaxNLocator(integer=True))
        last.set_xlabel("frame", fontsize=7)
    handles, labels = [], []
    for ax in axes[:S]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside upper center", ncols=len(labels), fontsize=8)
    return fig


def reprojection_figure(tracks: Tracks, results: dict[str, Result]) -> Figure:
    """Per-frame RMS distance (px) between the observed markers and each method's
    reprojection; gaps where a method reconstructed nothing."""
    fig = _figure(8.0, 3.2)
    ax = fig.add_subplot()
    for m, r in results.items():
        ax.plot(tracks.frames, reprojection_rms_px(tracks, r), color=_rgb(m), lw=1.2, label=m)
    ax.set_xlabel("frame")
    ax.set_ylabel("reprojection RMS (px)")
    ax.set_title("Reprojection error per frame")
    ax.legend()
    return fig


def truth_error_figure(skeleton: Skeleton, results: dict[str, Result], truth: Poses) -> Figure:
    """Each non-root marker's 3D error against the ground truth (mm) over frames, one panel
    per method (shared y axis)."""
    from ..metrics import align, joint_errors_mm

    methods = list(results)
    fig = _figure(8.0, 2.6 * len(methods) + 0.4)
    axes = np.atleast_1d(fig.subplots(len(methods), 1, squeeze=False, sharex=True, sharey=True))
    colors = _marker_colors(skeleton.n_markers)
    for ax, m in zip(axes.ravel(), methods, strict=True):
        a = align(truth, results[m].poses)
        err = joint_errors_mm(a.truth, a.estimate)
        for j, name in enumerate(a.markers[1:], start=1):
            ax.plot(a.frames, err[:, j], color=colors[j], lw=1, label=name)
        ax.set_title(f"{m}: error against the truth", fontsize=9)
        ax.set_ylabel("error (mm)")
    axes.ravel()[-1].set_xlabel("frame")
    if skeleton.n_markers <= 20:
        axes.ravel()[0].legend(fontsize=6, ncols=4)
    return fig


FIGURE_STEMS = ("trajectories", "alpha", "reprojection")
TRUTH_FIGURE_STEMS = ("truth_error",)  # only with a ground truth


def figure_stems(truth: bool) -> tuple[str, ...]:
    """The file stems :func:`figures` returns, with or without a ground truth."""
    return FIGURE_STEMS + (TRUTH_FIGURE_STEMS if truth else ())


def figures(
    tracks: Tracks,
    config: Config,
    results: dict[str, Result],
    truth: Poses | None = None,
) -> dict[str, Figure]:
    """Every figure for these results, by file stem."""
    sk = config.skeleton
    out = {
        "trajectories": trajectory_figure(sk, results),
        "alpha": alpha_figure(sk, results, tracks.frames),
        "reprojection": reprojection_figure(tracks, results),
    }
    if truth is not None:
        out["truth_error"] = truth_error_figure(sk, results, truth)
    return out


def save_figure(path: str | Path, fig: Figure) -> Path:
    """Write ``fig`` as a PNG at ``path``, atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def save_figures(
    outdir: str | Path,
    tracks: Tracks,
    config: Config,
    results: dict[str, Result],
    truth: Poses | None = None,
) -> list[Path]:
    """Write every figure of :func:`figures` as ``OUTDIR/<stem>.png``; returns the paths.

    ``tracks``: the prepared tracks (markers in skeleton order), as for the recording.
    """
    outdir = Path(outdir)
    return [
        save_figure(outdir / f"{stem}.png", fig)
        for stem, fig in figures(tracks, config, results, truth).items()
    ]
