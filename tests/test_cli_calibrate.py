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


def test_calibrate_reads_a_text_list_of_image_paths(boards, tmp_path, capsys):
    listing = tmp_path / "views.txt"
    names = sorted(p.name for p in boards.iterdir())
    # relative to the list's folder, an absolute path, a comment and a blank line
    listing.write_text(
        "# the boards\n" + "".join(f"b/{n}\n" for n in names[:-1]) + f"\n{boards / names[-1]}\n"
    )
    out = tmp_path / "camera.toml"
    assert main(["calibrate", str(listing), *CAL, "-o", str(out)]) == 0
    assert f"of {len(names)} views" in capsys.readouterr().out
    assert "[camera]" in out.read_text()


def test_a_list_naming_a_missing_image_is_one_line_naming_the_line(boards, tmp_path, capsys):
    listing = tmp_path / "views.txt"
    listing.write_text("b/board_00.png\nb/nope.png\n")
    code = main(["calibrate", str(listing), *CAL, "-o", str(tmp_path / "camera.toml")])
    assert code == 2
    assert one_error_line(capsys.readouterr().err).endswith(
        f"{listing}:line 2: no such image: b/nope.png"
    )


def test_calibrate_refuses_to_write_over_a_listed_image(boards, tmp_path, capsys):
    listing = tmp_path / "views.txt"
    listing.write_text("b/board_00.png\n")
    code = main(["calibrate", str(listing), *CAL, "-o", str(boards / "board_00.png")])
    assert code == 2
    assert "refusing to overwrite" in one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("value", ["inf", "1e300", "1e-300", "nan", "-0.04"])
def test_calibrate_refuses_a_square_no_board_has(boards, tmp_path, capsys, value):
    out = tmp_path / "camera.toml"
    code = main(["calibrate", str(boards), "--board", "9x6", "--square", value, "-o", str(out)])
    assert code == 2
    assert "--square must be a positive length in metres" in one_error_line(capsys.readouterr().err)
    assert not out.exists()


def test_calibrate_refuses_a_charuco_marker_no_board_has(boards, tmp_path, capsys):
    argv = ["calibrate", str(boards), "--board", "10x7", "--square", "0.04"]
    code = main(
        [*argv, "--charuco", "DICT_4X4_50", "--marker", "1e-300", "-o", str(tmp_path / "c.toml")]
    )
    assert code == 2
    assert "--marker must be a positive length" in one_error_line(capsys.readouterr().err)
