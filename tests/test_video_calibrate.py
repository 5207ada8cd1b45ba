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


def test_every_view_found_but_too_few_says_so(boards):
    # "found in only 4 of 4 views ... check --board" sent a user to the board's size
    with pytest.raises(CalibrationError, match=r"found in all 4 views.*more positions"):
        calibrate_camera(boards[:4], BOARD, SQUARE)


def test_the_image_size_goes_with_the_intrinsics(boards):
    result = calibrate_camera(boards, BOARD, SQUARE)
    assert result.camera.image_size == SIZE
    config = parse_config({"root": "a", **tomllib.loads(camera_toml(result.camera))})
    assert config.camera.image_size == SIZE


def test_a_video_of_another_size_than_the_calibration_is_warned_about():
    from posefit.video.track import camera_size_mismatch

    cam = Camera("pinhole", fx=900.0, fy=900.0, cx=640.0, cy=360.0, image_size=(1280, 720))
    text = camera_size_mismatch(cam, (640, 360))
    assert "1280x720" in text and "640x360" in text and "multiply fx, fy, cx, cy by 0.5" in text
    assert camera_size_mismatch(cam, (1280, 720)) is None
    # no size recorded (an older calibration): a principal point outside the frame
    old = Camera("pinhole", fx=900.0, fy=900.0, cx=643.9, cy=360.0)
    assert "outside this 640x360 px video" in camera_size_mismatch(old, (640, 360))
    assert camera_size_mismatch(old, (1280, 720)) is None


def test_intrinsics_no_camera_has_are_warned_about(caplog):
    mm = {"model": "pinhole", "fx": 4.25, "fy": 4.25, "cx": 639.5, "cy": 359.5}
    parse_config({"root": "a", "camera": mm})
    assert "field of view of about 179 deg" in caplog.text
    caplog.clear()
    order = {**mm, "fx": 1000.0, "fy": 1000.0, "distortion": [0.001, 0.001, -0.3, 0.1, 0.0]}
    parse_config({"root": "a", "camera": order})
    assert "p1, p2 = -0.3, 0.1" in caplog.text
    caplog.clear()
    parse_config({"root": "a", "camera": {**order, "distortion": [-0.3, 0.1, 0.001, 0.001]}})
    assert not caplog.text


def test_a_high_reprojection_rms_is_warned_about(boards, caplog):
    # blurred boards (a tester's: RMS 1.33 px) or views a stabilised video shifted (0.83
    # px, cx 3 % off) were calibrated without a word
    import cv2

    blurred = [cv2.GaussianBlur(b, (0, 0), 5) for b in boards]
    result = calibrate_camera(blurred, BOARD, SQUARE)
    assert result.rms > 0.5
    assert "reprojection RMS" in caplog.text and "worst views" in caplog.text
    caplog.clear()
    calibrate_camera(boards, BOARD, SQUARE)
    assert "reprojection RMS" not in caplog.text


def test_a_principal_point_far_from_the_centre_is_warned_about():
    from posefit.video.track import camera_size_mismatch

    swapped = Camera("pinhole", fx=1000.0, fy=1000.0, cx=359.5, cy=639.5)
    assert "far from the centre" in camera_size_mismatch(swapped, (1280, 720))
    assert camera_size_mismatch(Camera("pinhole", fx=1000.0, fy=1000.0, cx=639.5, cy=359.5),
                                (1280, 720)) is None  # fmt: skip
