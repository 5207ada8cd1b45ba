"""What the commands write, and what a failed run leaves: one line on stderr for a disk that
cannot take an output (never a traceback), and all of a run's outputs or none."""

from __future__ import annotations

from pathlib import Path

import pytest

from posefit.cli import main
from posefit.io.atomic import native_io_error
from test_cli_errors import ARM
from test_cli_unseen import arm_rows

FULL = Path("/dev/full")
needs_full = pytest.mark.skipif(not FULL.exists(), reason="no /dev/full here")


@pytest.fixture
def arm(tmp_path) -> tuple[Path, Path]:
    tracks, config = tmp_path / "t.csv", tmp_path / "c.toml"
    tracks.write_text(arm_rows(12))
    config.write_text(ARM + "[camera]\nscale = 100.0\n")
    return tracks, config


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert lines and lines[-1].startswith("posefit: error: "), err
    assert sum(line.startswith("posefit: error") for line in lines) == 1, err
    return lines[-1]


def test_a_native_writers_io_error_is_an_output_error():
    exc = RuntimeError(
        "Failed to encode LogMsg: Failed to write: No space left on device (os error 28)"
    )
    err = native_io_error(exc, "x.rrd")
    assert str(err) == "x.rrd: cannot write: No space left on device"
    # anything else from a native library is a bug: it keeps its traceback
    assert native_io_error(RuntimeError("index out of range"), "x.rrd") is None


@needs_full
def test_solve_rrd_on_a_full_disk_is_one_line(arm, tmp_path, capsys):
    tracks, config = arm
    argv = ["solve", str(tracks), "-c", str(config), "--method", "naive"]
    code = main([*argv, "-o", str(tmp_path / "z.csv"), "--rrd", str(FULL)])
    assert code == 2
    assert str(FULL) in one_error_line(capsys.readouterr().err)


@needs_full
def test_compare_rrd_on_a_full_disk_is_one_line(arm, tmp_path, capsys):
    tracks, config = arm
    out = tmp_path / "cf"
    out.mkdir()
    (out / "compare.rrd").symlink_to(FULL)
    code = main(["compare", str(tracks), "-c", str(config), "-o", str(out)])
    assert code == 2
    assert "No space left on device" in one_error_line(capsys.readouterr().err)


@needs_full
def test_track_rrd_on_a_full_disk_is_one_line(tmp_path, capsys):
    video = tmp_path / "arm.avi"
    assert main(["synth", "arm", "-o", str(video), "--frames", "8", "--size", "320x240"]) == 0
    capsys.readouterr()
    argv = ["track", str(video), "-c", str(tmp_path / "arm.toml"), "--quiet"]
    code = main([*argv, "-o", str(tmp_path / "t.csv"), "--rrd", str(FULL)])
    assert code == 2
    assert str(FULL) in one_error_line(capsys.readouterr().err)
