"""The smallest-feasible scale against the truth, without the fit (seconds).

Scenes: the CMU walks (body17, body17-rigid, the right arm; side and top orthographic views,
150 frames at 30 fps) when the mocap is present, and the synthetic scenes of
``posefit.tree_scenes`` (arm, tree, body17 lengths; 200 px/m, 150 frames). Table: median over
seeds of the scale found / the true one, for the plain max, the old smoothed-and-lowered
max, and the estimate the fit uses.

    PYTHONPATH=src python bench/scale.py --seeds 3
    PYTHONPATH=src python bench/scale.py --fit    # the fit on the synthetic scenes (minutes)

``--fit``: docs/measured.md's synthetic table instead: the default fit (first-frame hints) on the
arm and body17 scenes of ``posefit.tree_scenes`` with the scale given and ``min_feasible``; MPJPE
(mm), wrong depth signs (% of segment-frames), scale found / true, medians over seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from posefit.mocap import load_clip
from posefit.solvers.init import estimate_scale

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
from posefit.tree_scenes import ARM, BODY17, TREE, first_frame_hints, scene  # noqa: E402

CLIP_START = {"131_01": 300, "131_02": 240}


def ratios(tracks, config, true_scale):
    _est, _w, facts = estimate_scale(tracks, config, 4)
    return (
        facts["plain_max"] / true_scale,
        facts.get("lowered_max", np.nan) / true_scale,
        facts["scale"] / true_scale,
    )


def fit_table(args) -> None:
    import dataclasses

    from posefit.metrics import mpjpe_mm, wrong_sign_fraction
    from posefit.model import Camera, ScaleSpec
    from posefit.solvers.fit import solve_fit

    print("| skeleton | σ px | scale | hints | MPJPE mm | wrong signs % | scale found / true |")
    print("|---|---:|---|---|---:|---:|---:|")
    for name, segs in (("arm", ARM), ("body17", BODY17)):
        for sigma in args.sigmas:
            for rule in ("given", "min_feasible"):
                vals = []
                for seed in range(args.seeds):
                    tracks, config, xyz, _ = scene(segs, F=150, seed=seed, scale=200.0, noise=sigma)
                    config = dataclasses.replace(
                        config, hints=first_frame_hints(xyz, config.skeleton)
                    )
                    if rule == "min_feasible":
                        config = dataclasses.replace(
                            config, camera=Camera(), scale=ScaleSpec("min_feasible")
                        )
                    res = solve_fit(tracks, config)
                    wrong = wrong_sign_fraction(xyz, res.poses.xyz, config.skeleton.parents)
                    vals.append(
                        (mpjpe_mm(xyz, res.poses.xyz), 100 * wrong.fraction, res.scale / 200.0)
                    )
                m, w, r = np.median(vals, axis=0)
                print(
                    f"| {name} | {sigma:g} | {rule} | first frame | {m:.1f} | {w:.1f} | {r:.3f} |"
                )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--sigmas", nargs="+", type=float, default=[0.0, 1.0, 2.0])
    p.add_argument("--mocap", type=Path, default=REPO.parent / "shared" / "mocap")
    p.add_argument("--fit", action="store_true", help="the fit's synthetic table instead")
    args = p.parse_args()
    if args.fit:
        fit_table(args)
        return
    import dataclasses

    from posefit.model import ScaleSpec
    from posefit.synthetic import mocap_scene

    rows = []
    for name, segs in (("arm", ARM), ("tree", TREE), ("body17", BODY17)):
        for sigma in args.sigmas:
            vals = []
            for seed in range(args.seeds):
                tracks, config, _xyz, _ = scene(segs, F=150, seed=seed, scale=200.0, noise=sigma)
                config = dataclasses.replace(config, scale=ScaleSpec("min_feasible"))
                vals.append(ratios(tracks, config, 200.0))
            rows.append(("synthetic", name, "ortho 200 px/m", sigma, np.median(vals, axis=0)))
    clips = {}
    for clip in ("131_01", "131_02"):
        path = args.mocap / f"scaled_{clip}.bvh"
        if not path.exists():
            continue
        for markers in ("body17", "body17-rigid", "arm"):
            mapping = "rigid" if markers == "body17-rigid" else "h36m"
            key = (clip, mapping)
            if key not in clips:
                clips[key] = load_clip(path, mapping=mapping)
            for view in ("side_ortho", "top"):
                for sigma in args.sigmas:
                    vals = []
                    for seed in range(args.seeds if sigma > 0 else 1):
                        sc = mocap_scene(
                            clips[key], view, marker_set="arm" if markers == "arm" else None,
                            sigma=sigma, start=CLIP_START[clip], seed=seed,
                        )  # fmt: skip
                        vals.append(ratios(sc.tracks, sc.config(), sc.true_scale))
                    rows.append((clip, markers, view, sigma, np.median(vals, axis=0)))
    print("| scene | markers | view | σ px | plain max | smoothed − 2σ, max | estimate |")
    print("|---|---|---|---:|---:|---:|---:|")
    for scn, markers, view, sigma, (a, b, c) in rows:
        print(f"| {scn} | {markers} | {view} | {sigma:g} | {a:.3f} | {b:.3f} | {c:.3f} |")


if __name__ == "__main__":
    main()
