"""How much of the fit's error comes from the sign stage's event decisions (diagnostic).

The default fit on the synthetic scenes of ``posefit.tree_scenes`` (scale given, first-frame
hints, orthographic 200 px/m, 150 frames, median of seeds), once as is and once with every
plane-passing event decided by the truth (the run signs on either side of the event read
from the ground truth at the run's most tilted frame; everything else unchanged). Table:
MPJPE (mm) and wrong depth signs (%) of the branch solution and of the refined fit.

    PYTHONPATH=src python bench/events.py --seeds 3
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import posefit.solvers.branches as branches
from posefit.metrics import mpjpe_mm, wrong_sign_fraction
from posefit.solvers.fit import solve_fit
from posefit.tree_scenes import ARM, BODY17, first_frame_hints, scene, signs_of

ALL_RUNS = branches.all_runs
STATE: dict = {}


def oracle_all_runs(mag, *args, **kwargs):
    """all_runs, then each event's (keep, flip) costs replaced by the truth's decision."""
    out = ALL_RUNS(mag, *args, **kwargs)
    if not STATE.get("on"):
        return out
    for k, runs in enumerate(out):
        truth = STATE["truth"][:, k]
        run_sign = []
        for a, b in runs.spans:
            idx = np.arange(a, b + 1)
            i = idx[np.argmax(mag[idx, k])] if idx.size else min(max(a, 0), mag.shape[0] - 1)
            run_sign.append(truth[i])
        ev = runs.events.copy()
        for r in range(len(run_sign) - 1):
            ev[r] = [0.0, 1e6] if run_sign[r] == run_sign[r + 1] else [1e6, 0.0]
        runs.events = ev
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--sigmas", nargs="+", type=float, default=[1.0, 2.0])
    args = p.parse_args()
    branches.all_runs = oracle_all_runs
    print(
        "| skeleton | σ px | events | branch MPJPE mm | branch wrong % | fit MPJPE mm "
        "| fit wrong % |"
    )
    print("|---|---:|---|---:|---:|---:|---:|")
    for name, segs in (("arm", ARM), ("body17", BODY17)):
        for sigma in args.sigmas:
            for on in (False, True):
                vals = []
                for seed in range(args.seeds):
                    tracks, config, xyz, _ = scene(segs, F=150, seed=seed, scale=200.0, noise=sigma)
                    sk = config.skeleton
                    config = dataclasses.replace(config, hints=first_frame_hints(xyz, sk))
                    STATE.update(on=on, truth=signs_of(xyz, sk))
                    row = []
                    for refine in (False, True):
                        est = solve_fit(tracks, config, refine=refine).poses.xyz
                        wrong = wrong_sign_fraction(xyz, est, sk.parents).fraction
                        row += [mpjpe_mm(xyz, est), 100 * wrong]
                    vals.append(row)
                m = np.median(vals, axis=0)
                label = "truth" if on else "fit"
                print(
                    f"| {name} | {sigma:g} | {label} | {m[0]:.1f} | {m[1]:.1f} | {m[2]:.1f} "
                    f"| {m[3]:.1f} |"
                )


if __name__ == "__main__":
    main()
