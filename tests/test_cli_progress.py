"""Long solves report progress on standard error when asked (-v) or on a terminal."""

from __future__ import annotations

from posefit.cli import main
from posefit.io import write_tracks
from scenes import ARM, scene

ARM_TOML = """root = "{root}"
[[segments]]
parent = "{root}"
child = "{mid}"
length = {l1}
[[segments]]
parent = "{mid}"
child = "{tip}"
length = {l2}
"""


def _files(tmp_path, frames):
    tracks, config, _, _ = scene(ARM, F=frames)
    sk = config.skeleton
    t = tmp_path / "t.csv"
    write_tracks(t, tracks)
    c = tmp_path / "c.toml"
    c.write_text(
        ARM_TOML.format(
            root=sk.root,
            mid=sk.markers[1],
            tip=sk.markers[2],
            l1=sk.segments[0].length,
            l2=sk.segments[1].length,
        )
    )
    return t, c


def test_verbose_solve_reports_progress_over_windows(tmp_path, capsys):
    t, c = _files(tmp_path, 300)
    assert main(["-v", "solve", str(t), "-c", str(c), "-o", str(tmp_path / "o.csv")]) == 0
    err = capsys.readouterr().err
    assert "fit: window 1 of " in err and "(frames 0..39)" in err


def test_quiet_solve_in_a_pipe_prints_no_progress(tmp_path, capsys):
    t, c = _files(tmp_path, 300)
    assert main(["solve", str(t), "-c", str(c), "-o", str(tmp_path / "o.csv")]) == 0
    assert "fit: window" not in capsys.readouterr().err
