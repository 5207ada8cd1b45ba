"""How many partial labels mend the swaps on the CMU walk: a user's rounds simulated.

Each round tracks with the labels so far (frame 0 places every marker), finds the earliest
swap (a track on another marker's true spot for 3 frames or more) after the last labelled
frame, as a user going through the video would, and labels the markers swapped there at
the first frame from there on where the two of that swap each have a blob of their own (a
disc 3 px or more from every other visible one): those two and any other marker of a swap
at that frame that has one, at their true spots, as a user clicking the video would; then
tracks again. The frames of a swap before its label stay swapped. Prints the swapped
marker-frames (episodes) after each round, per view.

With ``--every N`` it instead labels every marker (a restart) at the first frame from each
multiple of N frames on where every marker is in view, once.

Run: PYTHONPATH=src python bench/label_rounds.py [--rounds 8] [--every N] [--views 0,30]
     [--cache DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from posefit.model import Tracks
from posefit.video.render import marker_truth
from posefit.video.track import TrackOptions, associate
from swap_diagnosis import VIEWS, detections
from tracking import CAMERA, RADIUS, SIZE, count_swaps, isolated, on_other, walk_scene


def next_label(uv_tr, uv, own, after: int, shortest: int = 3) -> tuple[int, list[int]] | None:
    """(frame, markers) to label: for the earliest swap after frame ``after`` that lasts
    ``shortest`` frames or more (a shorter one a user would hardly see), the first frame
    from its start where its two markers each have a blob of their own; there every marker
    of a swap then (on another's spot, or whose spot another has) that has one."""
    other = on_other(uv_tr, uv)
    F, M = other.shape
    starts = []
    for m in range(M):
        f = after + 1
        while f < F:
            n = other[f, m]
            g = f
            while g < F and n >= 0 and other[g, m] == n:
                g += 1
            if n >= 0 and g - f >= shortest:
                starts.append((f, m, int(n)))
            f = max(g, f + 1)
    for f, m, n in sorted(starts):
        for g in range(f, F):
            if own[g, m] and own[g, n]:
                on = np.flatnonzero(other[g] >= 0)
                names = set(on.tolist()) | set(other[g, on].tolist()) | {m, n}
                return g, sorted(k for k in names if own[g, k])
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--views", default="0,30", help="yaw degrees, comma-separated")
    ap.add_argument("--every", type=int, default=0, help="full labels about every N frames")
    ap.add_argument("--cache", type=Path, help="keep the detections (.npz) between runs")
    args = ap.parse_args()
    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    want = {int(v) for v in args.views.split(",") if v}
    rows = []
    for yaw, noise, blur in VIEWS:
        if yaw not in want:
            continue
        skeleton, pts, _ = walk_scene(yaw_deg=yaw)
        F, M = pts.shape[:2]
        dets = detections(pts, noise, blur, args.cache, f"walk_{yaw}_{noise:g}_{blur:g}_{F}")
        uv, vis = marker_truth(pts, CAMERA, SIZE, RADIUS)
        # a hidden marker (behind another) takes no room in the image
        own = isolated(np.where(vis[..., None], uv, np.nan), CAMERA.fx * RADIUS / pts[..., 2], vis)
        frames, cells = [0], [uv[0].copy()]
        if args.every:
            for k in range(args.every, F, args.every):
                full = np.flatnonzero(vis[k:].all(axis=1))
                if full.size and k + full[0] not in frames:
                    frames.append(int(k + full[0]))
                    cells.append(uv[k + full[0]].copy())
            labels = Tracks(skeleton.markers, np.array(frames), np.array(cells),
                            np.ones((len(frames), M)))  # fmt: skip
            tracks, _ = associate(dets, skeleton, TrackOptions(), labels)
            rows.append((yaw, noise, blur, [count_swaps(tracks.uv, uv, vis)]))
            print(f"  yaw {yaw}: full labels at frames {frames}", file=sys.stderr)
            continue
        counts, after = [], 0
        for _ in range(args.rounds + 1):
            labels = Tracks(skeleton.markers, np.array(frames), np.array(cells),
                            np.ones((len(frames), M)))  # fmt: skip
            tracks, _ = associate(dets, skeleton, TrackOptions(), labels)
            counts.append(count_swaps(tracks.uv, uv, vis))
            nxt = next_label(tracks.uv, uv, own, after)
            if nxt is None or counts[-1][0] == 0:
                break
            g, names = nxt
            after = g
            print(f"  yaw {yaw} round {len(counts)}: label "
                  f"{', '.join(skeleton.markers[k] for k in names)} at frame {g}",
                  file=sys.stderr)  # fmt: skip
            if g in frames:
                row = cells[frames.index(g)]
            else:
                frames.append(g)
                cells.append(np.full((M, 2), np.nan))
                row = cells[-1]
            row[names] = uv[g, names]
            order = np.argsort(frames)
            frames, cells = [frames[i] for i in order], [cells[i] for i in order]
        rows.append((yaw, noise, blur, counts))
    what = (
        f"with full labels about every {args.every} frames"
        if args.every
        else ("after 0, 1, 2, ... partial labels")
    )
    print(f"\n| view yaw | noise | blur px | swapped marker-frames (episodes) {what} |")
    print("|---:|---:|---:|---|")
    for yaw, noise, blur, counts in rows:
        cells = ", ".join(f"{s} ({e})" for s, e in counts)
        print(f"| {yaw} | {noise:g} | {blur:g} | {cells} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
