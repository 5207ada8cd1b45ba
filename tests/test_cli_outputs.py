"""What the commands write, and what a failed run leaves: one line on stderr for a disk that
cannot take an output (never a traceback), and all of a run's outputs or none."""

from __future__ import annotations

import json
import os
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


# --- a failed run leaves none of its outputs ------------------------------------------------


@needs_full
@pytest.mark.parametrize("flag", ["--report", "--rrd"])
def test_solve_that_fails_on_one_output_leaves_none(arm, tmp_path, capsys, flag):
    tracks, config = arm
    out = tmp_path / "z.csv"
    code = main(["solve", str(tracks), "-c", str(config), "-o", str(out), flag, str(FULL)])
    assert code == 2
    one_error_line(capsys.readouterr().err)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "t.csv"]


def test_compare_checks_every_output_before_solving(arm, tmp_path, capsys):
    tracks, config = arm
    out = tmp_path / "cf"
    (out / "alpha.png").mkdir(parents=True)
    code = main(["compare", str(tracks), "-c", str(config), "-o", str(out)])
    assert code == 2
    assert "alpha.png" in one_error_line(capsys.readouterr().err)
    assert [p.name for p in out.iterdir()] == ["alpha.png"]


@needs_full
def test_compare_that_fails_late_leaves_none_of_its_files(arm, tmp_path, capsys):
    tracks, config = arm
    out = tmp_path / "cf"
    out.mkdir()
    (out / "compare.rrd").symlink_to(FULL)  # the last file written
    assert main(["compare", str(tracks), "-c", str(config), "-o", str(out)]) == 2
    assert [p.name for p in out.iterdir()] == ["compare.rrd"]


def test_compare_into_a_new_folder_that_fails_leaves_no_folder(arm, tmp_path, monkeypatch):
    import posefit.viz.recording as recording
    from posefit.errors import OutputError

    def broken(path, *args, **kwargs):
        raise OutputError("cannot write: No space left on device", path=path)

    monkeypatch.setattr(recording, "write_recording", broken)
    tracks, config = arm
    out = tmp_path / "new" / "cf"
    assert main(["compare", str(tracks), "-c", str(config), "-o", str(out)]) == 2
    assert not (tmp_path / "new").exists()


def test_compare_without_truth_removes_the_earlier_runs_truth_figure(arm, tmp_path, capsys):
    tracks, config = arm
    truth = tmp_path / "truth.csv"
    assert (
        main(["solve", str(tracks), "-c", str(config), "--method", "naive", "-o", str(truth)]) == 0
    )
    out = tmp_path / "cf"
    argv = ["compare", str(tracks), "-c", str(config), "-o", str(out)]
    assert main([*argv, "--truth", str(truth)]) == 0
    assert (out / "truth_error.png").exists()
    (out / "mine.txt").write_text("not posefit's")
    assert main(argv) == 0
    assert not (out / "truth_error.png").exists()
    assert (out / "mine.txt").exists()


def test_synth_with_one_output_a_folder_writes_nothing(tmp_path, capsys):
    (tmp_path / "d.toml").mkdir()
    code = main(
        ["synth", "arm", "-o", str(tmp_path / "d.mp4"), "--frames", "6", "--size", "320x240"]
    )
    assert code == 2
    assert "d.toml" in one_error_line(capsys.readouterr().err)
    assert [p.name for p in tmp_path.iterdir()] == ["d.toml"]


def test_synth_that_fails_late_writes_nothing(tmp_path, capsys, monkeypatch):
    import posefit.video.synth as synth

    def broken(*args, **kwargs):
        raise synth.InputError("cannot encode an image", path="b.png")

    monkeypatch.setattr(synth, "camera_toml", broken)
    code = main(
        ["synth", "arm", "-o", str(tmp_path / "d.avi"), "--frames", "6", "--size", "320x240"]
    )
    assert code == 2
    assert list(tmp_path.iterdir()) == []


def test_synth_removes_the_board_images_of_an_earlier_run_with_more(tmp_path, capsys):
    argv = ["synth", "arm", "-o", str(tmp_path / "d.avi"), "--frames", "4", "--size", "640x480"]
    assert main([*argv, "--boards", "4"]) == 0
    assert main([*argv, "--boards", "2"]) == 0
    boards = sorted(p.name for p in (tmp_path / "d_boards").iterdir())
    assert boards == ["board_00.png", "board_01.png"]


@needs_full
def test_track_that_fails_on_the_recording_leaves_no_tracks(tmp_path, capsys):
    video = tmp_path / "arm.avi"
    assert main(["synth", "arm", "-o", str(video), "--frames", "8", "--size", "320x240"]) == 0
    argv = ["track", str(video), "-c", str(tmp_path / "arm.toml"), "--quiet"]
    assert main([*argv, "-o", str(tmp_path / "t.csv"), "--rrd", str(FULL)]) == 2
    assert not (tmp_path / "t.csv").exists()


# --- a result on standard output -------------------------------------------------------------


def run_posefit(*argv: str) -> tuple[int, str, str]:
    """posefit in its own process, standard output a pipe (as in ``posefit ... | other``)."""
    import subprocess
    import sys

    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src)}
    proc = subprocess.run(
        [sys.executable, "-m", "posefit", *argv], capture_output=True, text=True, env=env
    )
    return proc.returncode, proc.stdout, proc.stderr


def test_solve_to_stdout_keeps_the_summary_out_of_the_csv(arm):
    tracks, config = arm
    argv = ["solve", str(tracks), "-c", str(config), "--method", "naive"]
    code, out, err = run_posefit(*argv, "-o", "/dev/stdout")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0] == "frame,marker,X,Y,Z"
    assert all(line.count(",") == 4 for line in lines), out
    assert "wrote /dev/stdout" in err and "frames reconstructed" in err


def test_a_report_to_stdout_keeps_the_summary_out_of_it(arm, tmp_path):
    # the summary went to standard output after the report, spoiling its JSON
    tracks, config = arm
    argv = ["solve", str(tracks), "-c", str(config), "--method", "naive"]
    code, out, err = run_posefit(*argv, "-o", str(tmp_path / "z.csv"), "--report", "/dev/stdout")
    assert code == 0, err
    assert json.loads(out)["method"] == "naive"
    assert "frames reconstructed" in err and "wrote" in err


def test_compare_to_stdout_says_its_output_is_a_folder(arm):
    tracks, config = arm
    code, out, err = run_posefit("compare", str(tracks), "-c", str(config), "-o", "/dev/stdout")
    assert code == 2 and not out
    assert err.strip() == (
        "posefit: error: /dev/stdout: is not a folder: compare's -o names the folder it "
        "writes into (compare.json, the figures, a recording)"
    )


def test_solve_to_a_file_prints_the_summary_on_stdout(arm, tmp_path):
    tracks, config = arm
    argv = ["solve", str(tracks), "-c", str(config), "--method", "naive"]
    code, out, err = run_posefit(*argv, "-o", str(tmp_path / "z.csv"))
    assert code == 0, err
    assert "wrote" in out and "wrote" not in err


def test_track_to_stdout_keeps_the_summary_out_of_the_csv(tmp_path):
    video = tmp_path / "arm.avi"
    assert main(["synth", "arm", "-o", str(video), "--frames", "6", "--size", "320x240"]) == 0
    argv = ["track", str(video), "-c", str(tmp_path / "arm.toml"), "--quiet"]
    code, out, err = run_posefit(*argv, "-o", "/dev/stdout")
    assert code == 0, err
    assert out.splitlines()[0].startswith("frame,marker,x,y")
    assert "tracked" not in out and "tracked" in err


# --- compare's messages -----------------------------------------------------------------------


def test_a_compare_neither_method_can_run_is_one_line(tmp_path, capsys):
    tracks, config = tmp_path / "t.csv", tmp_path / "c.toml"
    tracks.write_text("frame,marker,x,y\n0,s,,\n0,e,1,1\n0,w,2,2\n1,s,,\n1,e,1,1\n1,w,3,3\n")
    config.write_text(ARM)
    code = main(["compare", str(tracks), "-c", str(config), "-o", str(tmp_path / "cf")])
    assert code == 2
    err = capsys.readouterr().err
    line = one_error_line(err)
    assert len(err.strip().splitlines()) == 1, err
    assert line.count("is never seen") == 1 and line.count(str(tracks)) == 1, line
    assert not (tmp_path / "cf").exists()


def test_a_compare_with_one_method_left_out_warns_and_goes_on(arm, tmp_path, capsys, monkeypatch):
    import posefit.compare as cmp
    from posefit.errors import SolveError

    real = cmp.solve_prepared

    def fake(prepared, config, method="optimize", **kw):
        if method == "optimize":
            raise SolveError("cannot")
        return real(prepared, config, method, **kw)

    monkeypatch.setattr(cmp, "solve_prepared", fake)
    tracks, config = arm
    assert main(["compare", str(tracks), "-c", str(config), "-o", str(tmp_path / "cf")]) == 0
    assert "posefit: warning: optimize: not compared: cannot" in capsys.readouterr().err
