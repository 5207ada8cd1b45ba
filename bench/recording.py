"""Time to write a rerun recording: body17 (17 markers, 16 segments), two methods.

    PYTHONPATH=src /work/venv/bin/python bench/recording.py [--frames 10000] [--repeat 3]

Prints one table row per (frames, camera): the median wall time of ``write_recording`` over
the repeats and the file size. The Result objects are built from a known synthetic motion
(tests/_vizdata.py), so no solver runs here.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import _vizdata as vd
from posefit.viz.recording import write_recording


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"| frames | camera | markers | methods | median s (of {args.repeat}) | MB |")
    print("|---:|---|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.frames:
            for camera in (vd.ORTHO, vd.PINHOLE):
                cfg = vd.config(vd.BODY17, camera)
                tracks, _, results = vd.both(cfg, n, failed=range(0, n, 7), time=True)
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
