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
from posefit.video.render import (
    charuco_poses,
    pixel_rays,
    project,
    render_charuco,
    render_chessboard,
)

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
    """(images, poses, box): the box (x0, y0, x1, y1) px hides view OCCLUDED's left half."""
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


def test_partial_and_occluded_views_give_the_corners_they_show(views, rays):
    images, poses, (x0, y0, x1, y1) = views
    for k in range(OCCLUDED, WHOLE + PARTIAL):
        obj, uv = BOARD.find(images[k])
        assert 6 <= len(obj) < 54
        err = np.linalg.norm(uv - _truth(obj, poses[k]), axis=1)
        assert np.sqrt(np.mean(err**2)) < 0.3 and err.max() < 1.0, k
        assert ((uv >= 0) & (uv < SIZE)).all()
    obj, uv = BOARD.find(images[OCCLUDED])
    hidden = (uv[:, 0] > x0) & (uv[:, 0] < x1) & (uv[:, 1] > y0) & (uv[:, 1] < y1)
    assert not hidden.any()
    # A chessboard of the same corners, held the same way, is lost: all or nothing.
    rv, tv = poses[WHOLE]
    offset = cv2.Rodrigues(rv)[0] @ np.array([BOARD.square, BOARD.square, 0.0])
    chess = render_chessboard(TRUE, SIZE, (9, 6), BOARD.square, rv, tv + offset, rays)
    assert Chessboard((9, 6), BOARD.square).find(chess) is None


def _reveal(image: np.ndarray, pose, *rects: tuple[float, float, float, float]) -> np.ndarray:
    """``image`` with only the board's squares [x0, x1) x [y0, y1) (in squares), for each
    (x0, y0, x1, y1) of ``rects``, left in view."""
    mask = np.zeros_like(image)
    for x0, y0, x1, y1 in rects:
        rect = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]]) * BOARD.square
        cv2.fillPoly(mask, [np.rint(_truth(rect, pose)).astype(np.int32)], 255)
    return np.where(mask > 0, image, 90).astype(np.uint8)


def _count(image: np.ndarray) -> int | None:
    found = BOARD.find(image)
    return None if found is None else len(found[0])


def test_views_with_too_few_corners_or_one_line_are_skipped(views):
    img, pose = views[0][0], views[1][0]
    # A corner needs both its markers: square rows 0-1 show the nine corners between them.
    # Square (0, 0) is black, so (9, 2) holds a marker, beside corner (9, 2) only.
    band = (0, 0, 10, 2)
    assert _count(_reveal(img, pose, (0, 0, 10, 3))) == 18
    assert _count(_reveal(img, pose, band)) is None  # nine on one line
    assert _count(_reveal(img, pose, band, (9, 2, 10, 3))) is None  # and one off it
    assert _count(_reveal(img, pose, band, (7, 2, 10, 3))) == 12  # three off it: a homography
    assert _count(_reveal(img, pose, (0, 0, 4, 3))) == 6  # two rows of three: just enough
    assert _count(_reveal(img, pose, (0, 0, 3, 3))) is None  # two rows of two: too few
    # By hand: a row of corners and one more does not fix a homography; two more do.
    row = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0]])
    assert largest_line(np.vstack([row, [[1, 1]]])) == 5
    assert largest_line(np.vstack([row, [[1, 1], [3, 2]]])) == 5
    assert largest_line(np.array([[0, 0], [1, 1], [2, 2], [3, 3], [0, 1], [5, 0]])) == 4
    assert largest_line(np.array([[0, 0], [2, 1], [4, 2], [1, 0]])) == 3


def test_too_few_boards_is_a_clear_error(views):
    images, _, _ = views
    blank = [np.full_like(images[0], 128)] * 5
    with pytest.raises(
        CalibrationError, match=r"ChArUco board .* in only 3 of 8 views; need at least 5"
    ):
        calibrate_camera(images[:3] + blank, BOARD)


def test_legacy_layout_is_found_only_when_asked_for(rays):
    legacy = Charuco((7, 6), 0.04, 0.03, "DICT_5X5_100", legacy=True)
    today = Charuco((7, 6), 0.04, 0.03, "DICT_5X5_100")
    pose = charuco_poses(1, TRUE, SIZE, legacy, seed=2)[0]
    image = render_charuco(TRUE, SIZE, legacy, *pose, rays)
    found = legacy.find(image)
    assert found is not None and len(found[0]) == 30
    assert today.find(image) is None  # the markers are there, the corners are not
    with pytest.raises(CalibrationError, match="needs --legacy"):
        calibrate_camera([image] * 5, today)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dictionary": "DICT_5X5_99"}, "unknown ArUco dictionary 'DICT_5X5_99'.*DICT_5X5_100"),
        ({"marker": 0.04}, "--marker: .* smaller than the square"),
        ({"marker": -0.01}, "--marker: .* positive"),
        ({"squares": (3, 3)}, "--board: a 3x3 ChArUco board has too few corners"),
        (
            {"squares": (12, 10), "dictionary": "DICT_4X4_50"},
            "needs 60 markers, but DICT_4X4_50 has 50",
        ),
    ],
)
def test_board_mistakes_are_named(kwargs, message):
    args = {"squares": (7, 5), "square": 0.04, "marker": 0.03, "dictionary": "DICT_5X5_100"}
    with pytest.raises(InputError, match=message):
        Charuco(**{**args, **kwargs})


# --- the command ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def board_folder(rays, tmp_path_factory) -> Path:
    """Seven views of a 7x5-square DICT_5X5_100 board, two of them partial, as PNG files."""
    board = Charuco((7, 5), 0.04, 0.03, "DICT_5X5_100")
    folder = tmp_path_factory.mktemp("charuco")
    for i, (rv, tv) in enumerate(charuco_poses(5, TRUE, SIZE, board, seed=1, partial=2)):
        cv2.imwrite(str(folder / f"view_{i}.png"), render_charuco(TRUE, SIZE, board, rv, tv, rays))
    return folder


def test_command_writes_a_camera_table(board_folder, tmp_path, capsys):
    out = tmp_path / "cam.toml"
    argv = ["calibrate", str(board_folder), "--board", "7x5", "--square", "0.04", "--charuco",
            "DICT_5X5_100", "-o", str(out)]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "from 7 of 7 views" in text and "RMS" in text
    with_root = tmp_path / "with_root.toml"
    with_root.write_text('root = "a"\n' + out.read_text())
    cam = load_config(with_root).camera
    assert cam.model == "pinhole" and len(cam.distortion) == 5
    assert cam.fx == pytest.approx(TRUE.fx, rel=0.01) and cam.fy == pytest.approx(TRUE.fy, rel=0.01)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--charuco", "DICT_5X5_99"], "--charuco: unknown ArUco dictionary 'DICT_5X5_99'"),
        (["--charuco", "DICT_5X5_100", "--marker", "0.05"], "--marker: the marker side"),
        (["--marker", "0.03"], "--marker is for a ChArUco board: give --charuco DICT too"),
        (["--legacy"], "--legacy is for a ChArUco board"),
        (["--charuco", "DICT_6X6_250"], "found in only 0 of 7 views"),
    ],
)
def test_command_mistakes_are_one_line_and_exit_2(board_folder, tmp_path, capsys, extra, message):
    out = tmp_path / "cam.toml"
    argv = ["calibrate", str(board_folder), "--board", "7x5", "--square", "0.04", "-o", str(out)]
    assert main(argv + extra) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("posefit: error: ") and message in lines[0]
    assert not out.exists()


def test_synth_renders_charuco_boards(tmp_path, capsys):
    video = tmp_path / "arm.avi"
    argv = ["synth", "arm", "-o", str(video), "--frames", "3", "--size", "640x480", "--focal",
            "600", "--boards", "3", "--board", "7x5", "--charuco", "DICT_5X5_100"]  # fmt: skip
    assert main(argv) == 0
    assert "3 ChArUco boards 7x5 squares (1 partial)" in capsys.readouterr().out
    board = Charuco((7, 5), 0.04, 0.03, "DICT_5X5_100")
    counts = [
        len(board.find(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE))[0])
        for p in sorted((tmp_path / "arm_boards").glob("board_*.png"))
    ]
    assert min(counts) >= 6 and counts[2] < 24  # the last third is partial
    # A mistake in the board is caught before any video is written.
    assert main([*argv[:-1], "DICT_5X5_99", "-o", str(tmp_path / "b.avi")]) == 2
    assert not (tmp_path / "b.avi").exists()
