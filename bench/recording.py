"""Time to write a rerun recording: body17 (17 markers, 16 segments), two methods.

    PYTHONPATH=src /work/venv/bin/python bench/recording.py [--frames 10000] [--repeat 3]

Prints one table row per (frames, camera): the median wall time of ``write_recording`` over
the repeats and the file size. The results are both methods' solves of a synthetic body17
motion (:mod:`posefit.tree_scenes`, 1 px noise, the scale or root depth given); only the
writing is timed.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import statistics
import tempfile
import time
from pathlib import Path

import posefit
from posefit.model import Camera
from posefit.tree_scenes import BODY17, first_frame_hints, scene
from posefit.viz.recording import write_recording

CAMERAS = (
    Camera(scale=400.0),
    Camera("pinhole", fx=1400.0, fy=1400.0, cx=960.0, cy=540.0, root_depth=3.0),
)


def main() -> None:
    logging.getLogger("posefit").setLevel(logging.ERROR)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"| frames | camera | markers | methods | median s (of {args.repeat}) | MB |")
    print("|---:|---|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.frames:
            for camera in CAMERAS:
                tracks, cfg, xyz, _ = scene(BODY17, F=n, camera=camera, noise=1.0)
                cfg = dataclasses.replace(cfg, hints=first_frame_hints(xyz, cfg.skeleton))
                results = {m: posefit.solve(tracks, cfg, method=m) for m in ("optimize", "naive")}
                out = Path(tmp) / "bench.rrd"
                times = []
                for _ in range(args.repeat):
                    start = time.perf_counter()
                    write_recording(out, tracks, cfg, results)
                    times.append(time.perf_counter() - start)
                mb = out.stat().st_size / 1e6
                print(
                    f"| {n} | {camera.model} | {cfg.skeleton.n_markers} | {len(results)} "
                    f"| {statistics.median(times):.2f} | {mb:.1f} |"
                )


if __name__ == "__main__":
    main()
