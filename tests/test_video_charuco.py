"""ChArUco calibration on rendered boards: whole, partial and occluded views, the CLI."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from posefit.config import load_config
from posefit.errors import InputError
from posefit.model import Camera
from posefit.video.boards import Charuco, Chessboard, largest_line
from posefit.video.calibrate import CalibrationError, calibrate_camera
from posefit.video.commands import main
from posefit.video.render import charuco_poses, pixel_rays, project, render_charuco, render_chessboard

SIZE = (960, 720)
DIST = (-0.15, 0.06, 0.0008, -0.0005, 0.0)
TRUE = Camera("pinhole", fx=864.0, fy=873.0, cx=484.5, cy=357.0, distortion=DIST)
# The 9x6 inner corners of the chessboard tests, with markers in the white squares.
BOARD = Charuco((10, 7), 0.04, 0.03, "DICT_4X4_50")
WHOLE, PARTIAL = 11, 4  # views 0-10 show the whole board (10 occluded), 11-14 part of it
OCCLUDED = 10


@pytest.fixture(scope="module")
def rays():
    return pixel_rays(TRUE, SIZE, 2)


@pytest.fixture(scope="module")
def views(rays):
    """(images, poses, occluder): the occluder (x0, y0, x1, y1) px hides view OCCLUDED's left half."""
    poses = charuco_poses(WHOLE, TRUE, SIZE, BOARD, seed=0, partial=PARTIAL)
    images = [render_charuco(TRUE, SIZE, BOARD, rv, tv, rays) for rv, tv in poses]
    uv = _truth(BOARD.cv_board.getChessboardCorners(), poses[OCCLUDED])
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    box = (int(lo[0] - 30), int(lo[1] - 30), int((lo[0] + hi[0]) / 2), int(hi[1] + 30))
    images[OCCLUDED][box[1] : box[3], box[0] : box[2]] = 90  # a hand in front of the board
    return images, poses, box


def _truth(obj: np.ndarray, pose) -> np.ndarray:
    R = cv2.Rodrigues(pose[0])[0]
    return project(np.asarray(obj, np.float64) @ R.T + pose[1], TRUE)


def test_recovers_intrinsics_from_whole_partial_and_occluded_views(views):
    images, _, _ = views
    result = calibrate_camera(images, BOARD)
    assert result.views_used == WHOLE + PARTIAL
    n_all = 9 * 6
    assert all(n == n_all for n in result.points[:OCCLUDED])
    assert all(6 <= n < n_all for n in result.points[OCCLUDED:])
    cam = result.camera
    for key in ("fx", "fy", "cx", "cy"):
        assert getattr(cam, key) == pytest.approx(getattr(TRUE, key), rel=0.005), key
    assert result.rms < 0.3
    assert cam.distortion[0] == pytest.approx(DIST[0], abs=0.02)
    print(result.points, result.rms, [getattr(cam,k)/getattr(TRUE,k)-1 for k in ("fx","fy","cx","cy")])
