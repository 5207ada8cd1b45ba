"""Frames per second of the solvers: naive, optimize, and a per-frame Ipopt loop.

Scenes: a body17-like tree (16 segments) and an arm (2 segments) in smooth motion crossing
the image plane, orthographic, scale given, 1 px noise, first-frame hints; 100, 1,000 and
10,000 frames. The per-frame loop solves each frame alone (the fit's own casadi problem with
one frame, no smoothness) warm-started from the previous frame: the usual baseline. Times are
medians of ``--repeats`` runs after one warm-up (the casadi problems are built once per
process; the build is timed separately). The per-frame loop is not run at 10,000 frames.

    PYTHONPATH=src python bench/speed.py [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from posefit.solvers import nlp
from posefit.solvers.fit import PRIOR, solve_fit
from scenes import ARM, BODY17, first_frame_hints, scene

HAVE_NAIVE = importlib.util.find_spec("posefit.solvers.naive") is not None


def per_frame_loop(tracks, config) -> None:
    """Each frame its own Ipopt problem, started from the previous frame's answer."""
    sk = config.skeleton
    scale = config.camera.scale
    layout = nlp.Layout(1, tuple(int(p) for p in sk.parents), False, False)
    prob = nlp.get_problem(layout, 50, 1e-8)
    K = len(sk.segments)
    v = np.tile(np.array([0.0, 1.0, 0.0]), (1, K, 1))
    root = tracks.uv[:1, 0].copy()
    w = tracks.weight
    pw = np.full(layout.nx, PRIOR)
    for i in range(tracks.n_frames):
        x0 = nlp.pack_x(
            np.where(np.isfinite(tracks.uv[i : i + 1, 0]), tracks.uv[i : i + 1, 0], root), v
        )
        p = nlp.pack_p(
            layout,
            uv=np.nan_to_num(tracks.uv[i : i + 1]),
            w=w[i : i + 1],
            L=sk.lengths,
            s=scale,
            cam=[1.0, 1.0, 0.0, 0.0],
            lam=0.0,
            coef=np.zeros(0),
            ws=np.zeros(0),
            zp=np.zeros(1),
            wp=np.zeros(1),
            xref=x0,
            pw=pw,
            delta=5.0,
        )
        x, _ = nlp.run(prob.solver, x0, p)
        if x is not None:
            r, vv = nlp.unpack_x(x, layout)
            root, v = r, vv / np.linalg.norm(vv, axis=-1, keepdims=True)


def timed(fn, repeats: int) -> float:
    fn()  # warm-up: builds and caches the casadi problems
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="100 and 1,000 frames only")
    args = ap.parse_args(argv)
    sizes = [100, 1000] if args.quick else [100, 1000, 10000]
    if HAVE_NAIVE:
        from posefit.solvers.naive import solve_naive
    rows = []
    for name, segs in (("body17", BODY17), ("arm", ARM)):
        t = time.perf_counter()
        tracks, config, xyz, _ = scene(segs, F=50, noise=1.0, scale=200.0)
        solve_fit(tracks, config)
        build = time.perf_counter() - t
        print(f"{name}: casadi problem built and first solve in {build:.1f} s", flush=True)
        for F in sizes:
            tracks, config, xyz, _ = scene(segs, F=F, noise=1.0, scale=200.0)
            config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))
            reps = args.repeats if F <= 1000 else 1
            row = {"skeleton": name, "frames": F}
            if HAVE_NAIVE:
                row["naive"] = F / timed(lambda t=tracks, c=config: solve_naive(t, c), reps)
            row["optimize"] = F / timed(lambda t=tracks, c=config: solve_fit(t, c), reps)
            if F <= 1000:
                row["per-frame"] = F / timed(lambda t=tracks, c=config: per_frame_loop(t, c), reps)
            rows.append(row)
            print(
                "  "
                + ", ".join(
                    f"{k}={v:.0f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
                ),
                flush=True,
            )
    cols = (["naive"] if HAVE_NAIVE else []) + ["optimize", "per-frame"]
    print()
    print("| skeleton | frames | " + " | ".join(f"{c} (frames/s)" for c in cols) + " |")
    print("|---|---:|" + "---:|" * len(cols))
    for r in rows:
        cells = [f"{r[c]:,.0f}" if c in r else "—" for c in cols]
        print(f"| {r['skeleton']} | {r['frames']:,} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
