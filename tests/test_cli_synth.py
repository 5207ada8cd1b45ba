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
