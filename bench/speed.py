"""Frames per second of the solvers: naive, optimize, and a per-frame Ipopt loop.

Scenes: a body17-like tree (16 segments) and an arm (2 segments) in smooth motion crossing
the image plane, orthographic, scale given, 1 px noise, first-frame hints; 100, 1,000 and
10,000 frames. The per-frame loop (``bench/baseline.py``) solves each frame alone (the fit's
own casadi problem with one frame, no smoothness) warm-started from the previous frame: the
usual baseline, the same one ``bench/accuracy.py`` scores. Times are
medians of ``--repeats`` runs after one warm-up (the casadi problems are built once per
process; the build is timed separately). The per-frame loop is not run at 10,000 frames.
``--pinhole``: the same scenes through a pinhole camera 3 m away (root depth given), the fit
with and without its sign repair (stage 5, pinhole only; its cost grows with the flips it
makes) instead of the naive method.

    PYTHONPATH=src python bench/speed.py [--repeats 3] [--quick] [--pinhole]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline import per_frame_fit
from posefit.model import Camera
from posefit.solvers.fit import solve_fit
from posefit.tree_scenes import ARM, BODY17, first_frame_hints, scene

HAVE_NAIVE = importlib.util.find_spec("posefit.solvers.naive") is not None
PINHOLE = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, root_depth=3.0)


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
    ap.add_argument("--pinhole", action="store_true", help="through a pinhole 3 m away")
    args = ap.parse_args(argv)
    sizes = [100, 1000] if args.quick else [100, 1000, 10000]
    naive = HAVE_NAIVE and not args.pinhole
    if naive:
        from posefit.solvers.naive import solve_naive
    camera = PINHOLE if args.pinhole else None
    rows = []
    for name, segs in (("body17", BODY17), ("arm", ARM)):
        t = time.perf_counter()
        tracks, config, xyz, _ = scene(segs, F=50, noise=1.0, scale=200.0, camera=camera)
        solve_fit(tracks, config)
        build = time.perf_counter() - t
        print(f"{name}: casadi problem built and first solve in {build:.1f} s", flush=True)
        for F in sizes:
            tracks, config, xyz, _ = scene(segs, F=F, noise=1.0, scale=200.0, camera=camera)
            config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))
            reps = args.repeats if F <= 1000 else 1
            row = {"skeleton": name, "frames": F}
            if naive:
                row["naive"] = F / timed(lambda t=tracks, c=config: solve_naive(t, c), reps)
            last = []  # the timed fits' results: the flips are read off the last one

            def fit(t=tracks, c=config, out=last):
                out[:] = [solve_fit(t, c)]

            row["optimize"] = F / timed(fit, reps)
            if args.pinhole:
                row["no sign repair"] = F / timed(
                    lambda t=tracks, c=config: solve_fit(t, c, sign_repair=False), reps
                )
                row["flips"] = len(last[0].info.get("sign_repair", []))
            if F <= 1000:
                row["per-frame"] = F / timed(lambda t=tracks, c=config: per_frame_fit(t, c), reps)
            rows.append(row)
            print(
                "  "
                + ", ".join(
                    f"{k}={v:.0f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
                ),
                flush=True,
            )
    cols = (["naive"] if naive else []) + ["optimize"]
    cols += (["no sign repair"] if args.pinhole else []) + ["per-frame"]
    print()
    print("| skeleton | frames | " + " | ".join(f"{c} (frames/s)" for c in cols) + " |")
    print("|---|---:|" + "---:|" * len(cols))
    for r in rows:
        cells = [f"{r[c]:,.0f}" if c in r else "—" for c in cols]
        flips = f" ({r['flips']} flips)" if "flips" in r else ""
        print(f"| {r['skeleton']} | {r['frames']:,}{flips} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
