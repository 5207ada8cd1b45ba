"""The accuracy bench runs end to end on a tiny configuration (no mocap needed)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench" / "accuracy.py"


def load_bench():
    spec = importlib.util.spec_from_file_location("bench_accuracy", BENCH)
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench  # dataclasses look their module up there
    try:
        spec.loader.exec_module(bench)
    finally:
        sys.modules.pop(spec.name, None)
    return bench


def test_bench_runs_on_the_pendulum(tmp_path, capsys):
    bench = load_bench()
    out = tmp_path / "results.md"
    args = ["--clips", "--sigmas", "0", "--frames", "20", "--methods", "naive", "--out", str(out)]
    assert bench.main(args) == 0
    text = out.read_text()
    assert text.strip() == capsys.readouterr().out.strip()
    rows = [line for line in text.splitlines() if line.startswith("| pendulum | anchor+bob")]
    assert len(rows) == 6  # 4 naive variants and 2 oracle rows
    # the true signs and the true scale recover the pendulum exactly
    oracle = next(r for r in rows if "naive+oracle | given" in r)
    assert "| 0.0 | 0.0 | 0.0 | 0.0 | 1.000 |" in oracle


def test_bench_reports_a_failing_method_per_row(capsys):
    bench = load_bench()
    args = ["--clips", "--sigmas", "0", "--frames", "20", "--methods", "bogus", "--no-facts"]
    assert bench.main(args) == 0
    rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith("| pendulum")]
    assert len(rows) == 4 and all("ValueError: unknown method 'bogus'" in r for r in rows)


def test_bench_per_frame_baseline_recovers_a_noise_free_pendulum(capsys):
    """The per-frame least-squares baseline (bench/baseline.py) with the true scale and the
    frame-0 hint: each frame alone is exact without noise (the bob never reaches the plane)."""
    bench = load_bench()
    args = ["--clips", "--sigmas", "0", "--frames", "20", "--methods", "per-frame", "--no-facts"]
    assert bench.main(args) == 0
    rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith("| pendulum")]
    assert len(rows) == 2  # scale given, without and with the frame-0 hint
    hinted = next(r for r in rows if "| per-frame | given | frame 0 |" in r)
    assert "| 0.0 | 0.0 | 0.0 | 0.0 | 1.000 |" in hinted
