"""Calibration on rendered chessboards: intrinsics recovered, clear refusals, TOML contract."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from posefit.config import parse_config
from posefit.model import Camera
from posefit.video.calibrate import CalibrationError, calibrate_camera, camera_toml, find_board
from posefit.video.render import board_poses, pixel_rays, render_chessboard

SIZE = (640, 480)
BOARD = (9, 6)
SQUARE = 0.03
DIST = (-0.15, 0.06, 0.0008, -0.0005, 0.0)
TRUE = Camera("pinhole", fx=576.0, fy=582.0, cx=323.0, cy=238.0, distortion=DIST)


@pytest.fixture(scope="module")
def boards():
    rays = pixel_rays(TRUE, SIZE, 2)
    poses = board_poses(12, TRUE, SIZE, BOARD, SQUARE, seed=4)
    return [render_chessboard(TRUE, SIZE, BOARD, SQUARE, rv, tv, rays) for rv, tv in poses]


def test_recovers_intrinsics(boards):
    result = calibrate_camera(boards, BOARD, SQUARE)
    cam = result.camera
    assert result.views_used == 12
    # Focal lengths within 0.5 %; the principal point, less well determined by 12 small
    # views, within 1 % (the bench's 1280x720 boards meet 0.5 % for all four).
    for key, rel in (("fx", 0.005), ("fy", 0.005), ("cx", 0.01), ("cy", 0.01)):
        assert getattr(cam, key) == pytest.approx(getattr(TRUE, key), rel=rel), key
    assert result.rms < 0.3
    assert cam.distortion[0] == pytest.approx(TRUE.distortion[0], abs=0.02)


def test_too_few_boards_is_a_clear_error(boards):
    blank = [np.full_like(boards[0], 128)] * 6
    with pytest.raises(CalibrationError, match=r"found in only 2 of 8 views; need at least 5"):
        calibrate_camera(boards[:2] + blank, BOARD, SQUARE)


def test_wrong_board_size_finds_nothing(boards):
    assert find_board(boards[0], (8, 5)) is None
    with pytest.raises(CalibrationError, match="inner corners"):
        calibrate_camera(boards[:5], (8, 5), SQUARE)


def test_mixed_image_sizes_are_refused(boards):
    with pytest.raises(CalibrationError, match="one camera setting"):
        calibrate_camera([boards[0], boards[1][:200]], BOARD, SQUARE)


def test_camera_toml_is_the_contract():
    text = camera_toml(TRUE, "a comment")
    table = tomllib.loads(text)
    config = parse_config({"root": "a", **table})
    assert config.camera.model == "pinhole"
    assert config.camera.fx == TRUE.fx and config.camera.cy == TRUE.cy
    assert config.camera.distortion == TRUE.distortion
