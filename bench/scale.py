"""The smallest-feasible scale against the truth, without the fit (seconds).

Scenes: the CMU walks (body17, body17-rigid, the right arm; side and top orthographic views,
150 frames at 30 fps) when the mocap is present, and the synthetic scenes of
``tests/scenes.py`` (arm, tree, body17 lengths; 200 px/m, 150 frames). Table: median over
seeds of the scale found / the true one, for the plain max, the old smoothed-and-lowered
max, and the estimate the fit uses.

    PYTHONPATH=src python bench/scale.py --seeds 3
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from posefit.config import load_config
from posefit.mocap import load_clip
from posefit.solvers.init import estimate_scale

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "bench"))
from scenes import ARM, TREE, scene  # noqa: E402

CLIP_START = {"131_01": 300, "131_02": 240}


def body17_segments():
    sk = load_config(REPO / "configs" / "body17.toml").skeleton
    return [(s.parent, s.child, s.length) for s in sk.segments]


def ratios(tracks, config, true_scale):
    _est, _w, facts = estimate_scale(tracks, config, 4)
    return (
        facts["plain_max"] / true_scale,
        facts.get("lowered_max", np.nan) / true_scale,
        facts["scale"] / true_scale,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--sigmas", nargs="+", type=float, default=[0.0, 1.0, 2.0])
    p.add_argument("--mocap", type=Path, default=REPO.parent / "shared" / "mocap")
    args = p.parse_args()
    import dataclasses

    from posefit.model import ScaleSpec
    from posefit.synthetic import mocap_scene

    rows = []
    for name, segs in (("arm", ARM), ("tree", TREE), ("body17", body17_segments())):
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
