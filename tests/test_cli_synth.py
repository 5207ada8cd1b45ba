"""posefit synth's settings and what it says about the motion it renders."""

from __future__ import annotations

import pytest

from posefit.cli import main
from test_cli_outputs import one_error_line


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seed", "-1"], "--seed must be a whole number >= 0"),
        (["--boards", "2", "--square", "1e300"], "--square must be a positive length"),
        (["--blur", "1e6"], "--blur must be at most 100"),
        (["--noise", "1e300"], "--noise must be at most 255"),
        (["--distortion", "nan,0,0,0"], "--distortion: not finite numbers"),
    ],
)
def test_synth_refuses_settings_that_crashed_or_hung(tmp_path, capsys, args, message):
    video = tmp_path / "x.mp4"
    code = main(["synth", "arm", "-o", str(video), "--frames", "4", "--size", "320x240", *args])
    assert code == 2
    assert message in one_error_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_synth_warns_of_markers_that_leave_the_image(tmp_path, capsys):
    argv = ["synth", "arm", "-o", str(tmp_path / "x.avi"), "--frames", "30"]
    # the default focal length of 1000 px in a 640x360 image: the wrist leaves it half the time
    assert main([*argv, "--size", "640x360"]) == 0
    err = capsys.readouterr().err
    assert "posefit: warning: arm: markers leave the image" in err
    assert "of the 30 frames: wrist in 15;" in err
    assert main([*argv, "--size", "1280x720"]) == 0
    assert "leave the image" not in capsys.readouterr().err


def test_the_occlude_help_says_what_the_bar_hides():
    from posefit.cli import build_parser

    parser = build_parser()
    synth = parser._subparsers._group_actions[0].choices["synth"]
    (occlude,) = [a for a in synth._actions if "--occlude" in a.option_strings]
    assert "every marker behind it" in occlude.help
    assert "middle fifth" in occlude.help


def test_synth_warns_of_a_lens_model_that_folds_inside_the_image(tmp_path, capsys):
    # k1 = -0.3 at f 1000: r (1 + k1 r^2) peaks 703 px out, inside a 1920x1080 image
    argv = ["synth", "arm", "-o", str(tmp_path / "x.avi"), "--frames", "2", "--size", "1920x1080"]
    assert main([*argv, "--distortion=-0.3,0,0,0,0"]) == 0
    assert "folds back 703 px from the image centre" in capsys.readouterr().err
    assert main([*argv, "--distortion=-0.3,0,0,0,0", "--focal", "2000"]) == 0
    assert "folds back" not in capsys.readouterr().err
