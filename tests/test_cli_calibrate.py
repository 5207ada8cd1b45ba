"""posefit calibrate's sources and settings: what it reads, what it refuses to write over."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from posefit.cli import main
from test_cli_outputs import one_error_line


@pytest.fixture(scope="module")
def board_images(tmp_path_factory) -> Path:
    """A folder of six synthetic 9x6 chessboards, rendered once for this module."""
    folder = tmp_path_factory.mktemp("boards")
    argv = ["synth", "arm", "-o", str(folder / "s.avi"), "--frames", "2", "--size", "640x480"]
    assert main([*argv, "--focal", "600", "--boards", "6"]) == 0
    return folder / "s_boards"


@pytest.fixture
def boards(board_images, tmp_path) -> Path:
    folder = tmp_path / "b"
    shutil.copytree(board_images, folder)
    return folder


CAL = ["--board", "9x6", "--square", "0.04"]


@pytest.mark.parametrize("form", ["folder", "glob"])
def test_calibrate_refuses_to_write_over_one_of_its_images(boards, capsys, form):
    image = boards / "board_00.png"
    before = image.read_bytes()
    source = str(boards) if form == "folder" else str(boards / "*.png")
    code = main(["calibrate", source, *CAL, "-o", str(image)])
    assert code == 2
    line = one_error_line(capsys.readouterr().err)
    assert "board_00.png" in line and "refusing to overwrite" in line
    assert image.read_bytes() == before


def test_calibrate_writes_beside_its_images(boards, capsys):
    assert main(["calibrate", str(boards), *CAL, "-o", str(boards / "camera.toml")]) == 0
    assert "[camera]" in (boards / "camera.toml").read_text()
