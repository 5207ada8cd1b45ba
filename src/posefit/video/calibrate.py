"""Pinhole intrinsics and distortion from views of a board (Zhang's method, OpenCV).

The board (a chessboard or a ChArUco board, :mod:`posefit.video.boards`) gives each view's
corners, subpixel, with their positions on the board; ``cv2.calibrateCamera`` then fits fx,
fy, cx, cy and five distortion coefficients (k1, k2, p1, p2, k3: OpenCV's order) to all
views at once.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..io.atomic import atomic_text
from ..model import Camera
from .boards import Board, Chessboard, find_chessboard

log = logging.getLogger("posefit")

HIGH_RMS_PX = 0.5  # a calibration's reprojection RMS beyond this is warned about


class CalibrationError(InputError):
    """The views cannot calibrate the camera (too few boards found, all the same size...)."""


@dataclass
class CalibrationResult:
    """``camera``: pinhole with distortion; ``rms``: reprojection RMS over all corners, px;
    ``views_used``/``names``: the views whose board was found; ``per_view_rms``: px each;
    ``points``: corners used in each view (fewer than the board has for a partial ChArUco
    view); ``image_size``: (width, height) px; ``rvecs``/``tvecs``: each board's pose (board
    → camera, metres)."""

    camera: Camera
    rms: float
    views_used: int
    image_size: tuple[int, int]
    names: list[str] = field(default_factory=list)
    per_view_rms: list[float] = field(default_factory=list)
    rvecs: list[np.ndarray] = field(default_factory=list)
    tvecs: list[np.ndarray] = field(default_factory=list)
    points: list[int] = field(default_factory=list)


def find_board(gray: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """Subpixel inner corners (cols*rows, 2) px of a chessboard in ``gray`` (H, W) uint8, in
    OpenCV's order, or None. ``board``: inner corners (cols, rows)."""
    return find_chessboard(gray, board)


def calibrate_camera(
    images: Sequence[np.ndarray],
    board: Board | tuple[int, int],
    square: float | None = None,
    names: Sequence[str] | None = None,
    min_views: int = 5,
) -> CalibrationResult:
    """Calibrate from grayscale ``images`` (each (H, W) uint8, all one size) of one ``board``:
    a :class:`Chessboard` or :class:`Charuco`, or (cols, rows) inner corners of a chessboard
    with squares ``square`` metres.

    A view enters when its board is found (a chessboard whole; a ChArUco board by at least six
    corners, two of them off the line through the rest). Raises :class:`CalibrationError` if
    fewer than ``min_views`` views enter.
    """
    if isinstance(board, tuple):
        if square is None:
            raise TypeError("a chessboard given as (cols, rows) needs square")
        board = Chessboard(board, square)
    names = list(names) if names is not None else [f"image {i}" for i in range(len(images))]
    if not images:
        raise CalibrationError("no images to calibrate from")
    size = (images[0].shape[1], images[0].shape[0])
    found_obj, found_img, used = [], [], []
    for img, name in zip(images, names, strict=True):
        if (img.shape[1], img.shape[0]) != size:
            raise CalibrationError(
                f"{name}: {img.shape[1]}x{img.shape[0]} px, but the first view is "
                f"{size[0]}x{size[1]}: all views must come from one camera setting"
            )
        found = board.find(img)
        if found is None:
            log.info("%s: no %s found", name, board.label)
            continue
        found_obj.append(found[0].astype(np.float32).reshape(-1, 1, 3))
        found_img.append(found[1].astype(np.float32).reshape(-1, 1, 2))
        used.append(name)
    if len(used) == len(images) < min_views:
        raise CalibrationError(
            f"the {board.label} was found in all {len(images)} views, but a calibration needs "
            f"at least {min_views}: film or photograph it in more positions (tilted, near "
            "the image's corners), or lower --min-views (less reliable)"
        )
    if len(used) < max(min_views, 1):
        raise CalibrationError(
            f"a {board.label} was found in only {len(used)} of {len(images)} views; need at "
            f"least {min_views}. {board.advice}"
        )
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(found_obj, found_img, size, None, None)
    per_view = []
    for o, i, rv, tv in zip(found_obj, found_img, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(o, rv, tv, K, dist)
        per_view.append(float(np.sqrt(np.mean(np.sum((proj - i) ** 2, axis=-1)))))
    if rms > HIGH_RMS_PX:
        worst = sorted(zip(per_view, used, strict=True), reverse=True)[:3]
        log.warning(
            "reprojection RMS %.2f px is high (sharp boards give under 0.3): the views may be "
            "blurred, cropped or stabilised (a phone's video stabilisation moves the image "
            "centre), or --board names the wrong corner count; worst views: %s",
            rms,
            ", ".join(f"{name} {err:.2f} px" for err, name in worst),
        )
    camera = Camera(
        model="pinhole",
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
        distortion=tuple(float(d) for d in np.ravel(dist)),
        image_size=(int(size[0]), int(size[1])),
    )
    return CalibrationResult(
        camera,
        float(rms),
        len(used),
        size,
        used,
        per_view,
        [np.ravel(r) for r in rvecs],
        [np.ravel(t) for t in tvecs],
        [len(o) for o in found_obj],
    )


def camera_toml(camera: Camera, comment: str = "") -> str:
    """The ``[camera]`` table of the contract for a pinhole camera (distortion in OpenCV's
    order), with an optional leading comment."""
    lines = [f"# {c}" for c in comment.splitlines()] if comment else []
    lines += [
        "[camera]",
        'model = "pinhole"',
        f"fx = {camera.fx:.6f}",
        f"fy = {camera.fy:.6f}",
        f"cx = {camera.cx:.6f}",
        f"cy = {camera.cy:.6f}",
    ]
    if camera.root_depth is not None:
        lines.append(f"root_depth = {camera.root_depth:.6f}")
    if camera.distortion:
        lines.append(
            "distortion = [" + ", ".join(f"{d:.9g}" for d in camera.distortion) + "]"
            "  # OpenCV order: k1, k2, p1, p2, k3"
        )
    if camera.image_size is not None:
        w, h = camera.image_size
        lines.append(f"image_size = [{w}, {h}]  # px: the images these intrinsics are for")
    return "\n".join(lines) + "\n"


def write_camera_toml(path: str | Path, result: CalibrationResult) -> None:
    """Write the calibration as a TOML ``[camera]`` table, atomically (copy it into a config,
    or add ``root`` and ``[[segments]]`` to this file)."""
    w, h = result.image_size
    comment = (
        f"posefit calibrate: {result.views_used} views of {w}x{h} px, "
        f"reprojection RMS {result.rms:.4f} px"
    )
    with atomic_text(path) as fh:
        fh.write(camera_toml(result.camera, comment))
