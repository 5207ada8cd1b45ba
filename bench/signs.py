"""Where the wrong depth signs are: by how far the segment is out of the image plane.

The fit on the CMU windows of ``bench/windows.py`` (body17, scale given, frame-0 hints, the
limits of configs/body17.toml, two noise draws), once as is and once with every plane-passing
event of the sign stage decided by the truth (``bench/events.py``'s oracle: the run signs on
either side of an event read from the ground truth; through a pinhole, as the readings have
them, along each child's ray: ``Scene.ray_signs``). Table: segment-frames by |ΔZ| / L of
the truth (the sign metric skips |ΔZ| < 0.05 L), the share of them with the wrong sign, and
how much of the total each bin makes; then the same per segment.

    PYTHONPATH=src python bench/signs.py [--view side_ortho] [--sigma 1] [--jobs 2]
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from itertools import pairwise
from pathlib import Path

import numpy as np

import posefit
import posefit.solvers.branches as branches
from posefit.mocap import load_clip
from posefit.synthetic import mocap_scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
import events
from windows import STARTS, mocap_clips

EDGES = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0)
_CLIPS: dict[str, object] = {}


def _solve(args: tuple) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(2, F, K) wrong sign (fit, oracle events) and (F, K) |ΔZ| / L of the truth."""
    folder, clip_name, start, view, sigma, seed = args
    logging.getLogger("posefit").setLevel(logging.ERROR)
    if clip_name not in _CLIPS:
        _CLIPS[clip_name] = load_clip(Path(folder) / f"scaled_{clip_name}.bvh")
    sc = mocap_scene(
        _CLIPS[clip_name], view, sigma=sigma, start=start, seed=seed, limits=True, distances=True
    )
    config = sc.config(given=True, hints=sc.truth_hints(0))
    truth = sc.truth.xyz
    parents = sc.skeleton.parents
    child = np.arange(1, truth.shape[1])
    seg_true = truth[:, child] - truth[:, parents]
    tilt = np.abs(seg_true[..., 2]) / np.linalg.norm(seg_true, axis=-1)
    wrong = []
    for oracle in (False, True):
        # the truth in the order the readings have: along each child's ray (pinhole)
        events.STATE.update(on=oracle, truth=sc.ray_signs())
        est = posefit.solve(sc.tracks, config, method="optimize").poses.xyz
        dz = est[:, child, 2] - est[:, parents, 2]
        wrong.append(np.sign(dz) != np.sign(seg_true[..., 2]))
    return np.stack(wrong), tilt, list(sc.skeleton.markers[1:])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--view", default="side_ortho")
    p.add_argument("--sigma", type=float, default=1.0)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--jobs", type=int, default=2, help="worker processes")
    args = p.parse_args(argv)
    folder, names = mocap_clips()
    if not names:
        print(f"no CMU clips in {folder}: set POSEFIT_MOCAP", file=sys.stderr)
        return 1
    branches.all_runs = events.oracle_all_runs  # off unless STATE["on"]
    jobs = [
        (str(folder), n, st, args.view, args.sigma, seed)
        for n in names
        for st in STARTS[n]
        for seed in range(args.seeds)
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as ex:
        results = list(ex.map(_solve, jobs))
    wrong = np.concatenate([w for w, _, _ in results], axis=1)  # (2, N, K)
    tilt = np.concatenate([t for _, t, _ in results])  # (N, K)
    segments = results[0][2]
    print(
        f"\nbody17, {args.view}, σ {args.sigma:g} px, scale given, frame-0 hints; "
        f"{len(jobs)} windows x draws ({time.perf_counter() - t0:.0f} s)\n"
    )
    counted = tilt >= EDGES[0]
    total = wrong[:, counted].sum(axis=1)
    print("| truth's \\|ΔZ\\| / L | segment-frames | wrong, fit | wrong, events from the truth "
          "| share of the fit's wrong |")  # fmt: skip
    print("|---|---:|---:|---:|---:|")
    for lo, hi in pairwise(EDGES):
        m = (tilt >= lo) & (tilt < hi) if hi < 1.0 else tilt >= lo
        w = wrong[:, m].sum(axis=1)
        print(
            f"| {lo:.2f}–{hi:.2f} | {int(m.sum())} | {100 * w[0] / m.sum():.1f} % "
            f"| {100 * w[1] / m.sum():.1f} % | {100 * w[0] / total[0]:.0f} % |"
        )
    n = counted.sum()
    print(
        f"| all ≥ 0.05 | {int(n)} | {100 * total[0] / n:.1f} % | {100 * total[1] / n:.1f} % "
        "| 100 % |"
    )
    print("\n| segment (child) | frames ≥ 0.05 L | median \\|ΔZ\\| / L | wrong, fit "
          "| wrong, events from the truth |")  # fmt: skip
    print("|---|---:|---:|---:|---:|")
    for k, name in enumerate(segments):
        m = counted[:, k]
        w = wrong[:, m, k].sum(axis=1)
        print(
            f"| {name} | {int(m.sum())} | {np.median(tilt[:, k]):.2f} "
            f"| {100 * w[0] / m.sum():.1f} % | {100 * w[1] / m.sum():.1f} % |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
