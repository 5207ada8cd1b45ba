"""The fit's refinement stage: the sign stage's branch solution refined jointly, in
overlapping windows of frames, each window an unconstrained sparse problem
(:mod:`posefit.solvers.nlp`) solved by the banded Newton method, retried by Ipopt, and
otherwise left at its start (the frames then say ``"fallback"``)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..model import Camera, Tracks
from . import nlp
from .limits import Distance
from .smoothing import accel_coefficients

if TYPE_CHECKING:  # fit imports this module
    from .fit import FitOptions

log = logging.getLogger("posefit")
progress = logging.getLogger("posefit.progress")

PRIOR = 1e-6  # weight of the pull toward the start (keeps unobserved unknowns well posed)
# px² per px² of a distance limit's error (its metres at the smoothness scale): the
# windows of bench/windows.py scored within 1.4 mm of each other from 0.2 to 10
DISTANCE = 1.0
# χ², in units of the pixel noise's variance: a Newton step predicted to gain less than this
# is a window's last. A gain of Δχ² = 1 is what a one-sigma change of one unknown costs, so
# 0.1 leaves each unknown well inside its own uncertainty; the tolerance alone (1e-3 px²,
# what a noise-free fit needs) spent about a sixth of the refinement's steps on gains the
# noise hides (bench/probe.py within 0.1 mm of it)
LAST_CHI2 = 0.1


def _windows(n: int, W: int, overlap: int) -> list[tuple[int, int, int, int]]:
    """(start, stop, keep_from, keep_to) per window: solve frames start..stop-1, keep
    keep_from..keep_to-1 (overlaps split at their middle)."""
    if n <= W:
        return [(0, n, 0, n)]
    stride = W - overlap
    starts = [*range(0, n - W, stride), n - W]
    out = []
    for j, a in enumerate(starts):
        b = a + W
        keep_from = 0 if j == 0 else (a + out[-1][1]) // 2
        out.append((a, b, keep_from, b))
        if j:
            prev = out[j - 1]
            out[j - 1] = (prev[0], prev[1], prev[2], keep_from)
    return out


def start_prior_weights(layout: nlp.Layout, scale: float, lengths: np.ndarray) -> np.ndarray:
    """(nx,) weights of the window problem's pull toward its start: PRIOR per px² of the root
    (orthographic, px) or of its position seen at ``scale`` px per metre (pinhole), and per
    px² of each segment's child moving (``scale * L`` px per unit of chart coordinate, which
    is a unit of direction at the chart's centre)."""
    root = PRIOR * (scale**2 if layout.pinhole else 1.0)
    seg = np.repeat(PRIOR * (scale * np.asarray(lengths)) ** 2, layout.per_segment)
    return np.concatenate([np.full(layout.W * layout.R, root), np.tile(seg, layout.W)])


def refine_windows(
    sub: Tracks,
    seen: np.ndarray,
    root0: np.ndarray,
    d0: np.ndarray,
    scale: float,
    lengths: np.ndarray,
    parents: np.ndarray,
    camera: Camera,
    opts: FitOptions,
    zp: np.ndarray | None,
    wp: np.ndarray | None,
    quiet: bool = False,
    previous: tuple | None = None,
    changed: np.ndarray | None = None,
    distances: Sequence[Distance] = (),
    noise_px: float = 0.0,
    trial: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
    """Refine the branch solution (root ``root0`` (n, R), directions ``d0`` (n, K, 3)) window
    by window; returns (root, directions, per-frame status, per-window solver facts).
    ``sub``: the frames with data; ``seen`` (n, M); ``scale`` px/m (orthographic, or the
    weak-perspective f / Z of the smoothness weights); ``zp``, ``wp`` (n,): the pinhole depth
    prior and its weights (None for orthographic); ``opts``: FitOptions; ``quiet``: no
    progress or summary lines (the sign repair's trials); ``distances``: the distance limits,
    which hold the refinement too (:mod:`posefit.solvers.nlp`); ``noise_px``: the tracks'
    estimated noise per coordinate (px; 0 if unknown), which sets where Newton stops;
    ``trial``: the sign repair's trial of a flip, which needs an objective no lower than the
    optimum's, not the optimum: Newton's last iterate where it runs out of iterations, and
    no Ipopt retry from the start (on a tester's 240-frame pinhole toe touch, Ipopt redoing
    from scratch what 50 Newton steps had nearly done was 12.8 of 22.7 s).

    ``previous``: this function's result for the same frames and options from a start that
    differs only in the frames ``changed`` (n,) bool; windows holding none of them keep their
    part of it (windows are solved independently, so that is what solving them again would
    give), and only the others are solved (the sign repair's accepted flips: its cost then
    grows with the flip, not with the sequence)."""
    n = d0.shape[0]
    pinhole = camera.model == "pinhole"
    root = root0.copy()
    d = d0.copy()
    status = np.array(["ok"] * n, dtype=object)
    info = []
    w_all = np.where(seen, sub.weight, 0.0)
    uv_all = np.where(seen[..., None], sub.uv, 0.0)
    cam = [camera.fx, camera.fy, camera.cx, camera.cy] if pinhole else [1.0, 1.0, 0.0, 0.0]
    s_smooth = scale  # px per metre: orthographic scale, or weak-perspective f / Z
    windows = list(_windows(n, opts.window, opts.overlap))
    pairs = tuple((h.a, h.b) for h in distances)
    held = {"dist": [h.distance for h in distances], "dw": np.full(len(pairs), DISTANCE)}
    every = max(1, len(windows) // 10)  # progress about every tenth of the work
    if previous is not None and len(previous[3]) != len(windows):
        raise ValueError("previous: a result for other frames or window settings")
    for j, (a, b, keep_from, keep_to) in enumerate(windows):
        if previous is not None and not changed[a:b].any():
            root[keep_from:keep_to] = previous[0][keep_from:keep_to]
            d[keep_from:keep_to] = previous[1][keep_from:keep_to]
            status[keep_from:keep_to] = previous[2][keep_from:keep_to]
            info.append(previous[3][j])
            continue
        if j % every == 0 and len(windows) > 1 and not quiet:
            progress.info("fit: window %d of %d (frames %d..%d)", j + 1, len(windows), a, b - 1)
        W = b - a
        layout = nlp.Layout(
            W, tuple(int(p) for p in parents), pinhole, opts.loss == "huber", pairs=pairs
        )
        prob = nlp.get_problem(layout, opts.max_iter, opts.tol)
        x0 = nlp.pack_x(root0[a:b], np.zeros((W, len(parents), 2)))
        e1, e2 = nlp.chart_basis(d0[a:b])
        coef = accel_coefficients(sub.frames[a:b])
        pw = start_prior_weights(layout, s_smooth, lengths)
        p = nlp.pack_p(
            layout,
            uv=uv_all[a:b],
            w=w_all[a:b],
            L=lengths,
            s=s_smooth,
            cam=cam,
            lam=opts.smoothness,
            coef=coef,
            ws=np.ones(max(W - 2, 0)),
            zp=zp[a:b] if pinhole else np.zeros(W),
            wp=wp[a:b] if pinhole else np.zeros(W),
            xref=x0,
            pw=pw,
            delta=opts.huber_px,
            d0=d0[a:b],
            e1=e1,
            e2=e2,
            **held,
        )
        attempts = []
        x, facts = prob.newton(x0, p, LAST_CHI2 * noise_px**2, partial=trial)
        attempts.append(facts)
        attempt = "first"
        if x is None and not trial:
            x, facts = nlp.run(prob.retry_solver(opts.retry_max_iter), x0, p)
            attempts.append(facts)
            attempt = "retry" if x is not None else "fallback"
        elif x is None:
            attempt = "fallback"
        frames = (int(sub.frames[a]), int(sub.frames[b - 1]))
        # the window's objective at its solution (reprojection + smoothness + distances, px²): what
        # posefit.solvers.sign_repair compares
        value = None if x is None else float(prob.terms(x, p).full().sum())
        info.append(
            {"frames": frames, "attempt": attempt, "attempts": attempts, "objective_px2": value}
        )
        log.debug("window %s: %s %s", frames, attempt, attempts)
        if x is None:
            status[keep_from:keep_to] = "fallback"
            continue
        r, ab = nlp.unpack_x(x, layout)
        v = nlp.chart_directions(d0[a:b], ab)
        root[keep_from:keep_to] = r[keep_from - a : keep_to - a]
        d[keep_from:keep_to] = v[keep_from - a : keep_to - a]
        if attempt == "retry":
            status[keep_from:keep_to] = "recovered"
    if not quiet:
        log.info("fit: %d frames in %d window(s)", n, len(info))
    return root, d, status, info
