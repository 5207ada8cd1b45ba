"""Where identities swap on the CMU walk: per view, each swap episode (which marker sits on
which other marker's true spot, over which frames) and how close the two true markers were.

Run: PYTHONPATH=src /work/venv/bin/python bench/swap_diagnosis.py [--quick] [--cache DIR]
With ``--cache`` the rendered frames' detections are kept (as .npz) between runs.
"""

from __future__ import annotations

import argparse
import sys
from itertools import pairwise
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from posefit.model import Tracks
from posefit.video.detect import Detections, detect_markers
from posefit.video.render import marker_truth, render_markers
from posefit.video.track import TrackOptions, associate
from tracking import CAMERA, RADIUS, SIZE, count_swaps, on_other, walk_scene

VIEWS = ((45, 0.0, 0.0), (45, 2.0, 0.0), (45, 5.0, 1.0), (30, 2.0, 0.0), (60, 2.0, 0.0),
         (90, 2.0, 0.0), (0, 2.0, 0.0))  # fmt: skip


def detections(pts, noise, blur, cache: Path | None, key: str) -> list[Detections]:
    path = cache / f"{key}.npz" if cache else None
    if path is not None and path.exists():
        z = np.load(path)
        n = z["n"]
        cuts = np.concatenate([[0], np.cumsum(n)])
        fields = ("xy", "area", "roundness", "contrast", "quality", "spread")
        return [Detections(*(z[k][a:b] for k in fields)) for a, b in pairwise(cuts)]
    frames = render_markers(pts, CAMERA, SIZE, RADIUS, noise=noise, blur=blur, seed=1)
    dets = [detect_markers(f) for f in frames]
    if path is not None:
        np.savez(
            path,
            n=np.array([len(d) for d in dets]),
            **{k: np.concatenate([getattr(d, k) for d in dets])
               for k in ("xy", "area", "roundness", "contrast", "quality", "spread")},
        )  # fmt: skip
    return dets


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--views", default="")
    args = ap.parse_args()
    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    want = {int(v) for v in args.views.split(",") if v}
    for yaw, noise, blur in VIEWS:
        if want and yaw not in want:
            continue
        skeleton, pts, _ = walk_scene(yaw_deg=yaw)
        if args.quick:
            pts = pts[:80]
        F, M = pts.shape[:2]
        key = f"walk_{yaw}_{noise:g}_{blur:g}_{F}"
        dets = detections(pts, noise, blur, args.cache, key)
        uv, vis = marker_truth(pts, CAMERA, SIZE, RADIUS)
        labels = Tracks(skeleton.markers, np.array([0]), uv[:1], np.ones((1, M)))
        tracks, _ = associate(dets, skeleton, TrackOptions(), labels)
        ok = np.isfinite(tracks.uv[..., 0])
        swaps, episodes = count_swaps(tracks.uv, uv, vis)
        print(f"\nyaw {yaw} noise {noise:g} blur {blur:g}: swaps {swaps} ({episodes}), tracked "
              f"{int((ok & vis).sum())}/{int(vis.sum())}, not visible but tracked "
              f"{int((~vis & ok).sum())}")  # fmt: skip
        other = on_other(tracks.uv, uv)
        names = skeleton.markers
        for m in range(M):
            col = other[:, m]
            f = 0
            while f < F:
                if col[f] < 0:
                    f += 1
                    continue
                g = f
                while g + 1 < F and col[g + 1] == col[f]:
                    g += 1
                n = col[f]
                dist = np.linalg.norm(uv[max(f - 5, 0) : f + 1, m] - uv[max(f - 5, 0) : f + 1, n],
                                      axis=-1)  # fmt: skip
                print(f"  {names[m]:>10} on {names[n]:<10} frames {f}-{g} "
                      f"(true gap px before: {' '.join(f'{x:.0f}' for x in dist)})")  # fmt: skip
                f = g + 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
