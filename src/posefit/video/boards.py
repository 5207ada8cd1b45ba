"""Calibration targets: which board corners an image shows, where, and where on the board.

Two kinds with one interface, ``find(gray) -> (obj (N, 3) m, img (N, 2) px) | None``:

- :class:`Chessboard`: ``inner`` = (cols, rows) **inner corners**; found only when every corner
  is seen (``cv2.findChessboardCorners``), then refined with ``cv2.cornerSubPix``.
- :class:`Charuco`: ``squares`` = (cols, rows) **squares**, an ArUco marker in each white one
  (OpenCV's objdetect ``CharucoDetector``). The markers name the corners around them, so a
  view that shows only part of the board, or has a hand over it, still gives the corners it
  shows; it counts with at least :data:`MIN_CHARUCO_CORNERS` of them, two or more off the
  line through most of the others. Board frame: OpenCV's, origin at the outer top-left corner
  of the board.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from ..errors import InputError

_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4)

#: Fewest ChArUco corners a view must give to enter the calibration.
MIN_CHARUCO_CORNERS = 6

#: OpenCV's predefined ArUco dictionaries, by the names ``cv2.aruco`` gives them (upper case
#: only: the AprilTag ones also have a lower-case alias).
DICTIONARIES = tuple(
    sorted(
        (n for n in dir(cv2.aruco) if n.startswith("DICT_") and n.isupper()),
        key=lambda n: getattr(cv2.aruco, n),
    )
)


def board_points(board: tuple[int, int], square: float) -> np.ndarray:
    """(cols*rows, 3) inner corners in the board's frame, metres, OpenCV's order (along a
    row first). ``board``: inner corners (cols, rows)."""
    cols, rows = board
    j, i = np.mgrid[0:rows, 0:cols]
    return np.stack([i.ravel() * square, j.ravel() * square, np.zeros(i.size)], axis=1)


def find_chessboard(gray: np.ndarray, inner: tuple[int, int]) -> np.ndarray | None:
    """Subpixel inner corners (cols*rows, 2) px of a chessboard in ``gray`` (H, W) uint8, in
    OpenCV's order, or None. ``inner``: inner corners (cols, rows)."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE + cv2.CALIB_CB_FAST_CHECK
    ok, corners = cv2.findChessboardCorners(gray, inner, flags=flags)
    if not ok:
        return None
    # The refinement window should stay inside one square: a fraction of the corner spacing.
    spacing = float(np.median(np.linalg.norm(np.diff(corners.reshape(-1, 2), axis=0), axis=1)))
    half = int(np.clip(spacing / 4, 2, 11))
    corners = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), _SUBPIX)
    return corners.reshape(-1, 2).astype(np.float64)


@dataclass(frozen=True)
class Chessboard:
    """A chessboard of ``inner`` = (cols, rows) inner corners and ``square`` m squares."""

    inner: tuple[int, int]
    square: float

    @property
    def label(self) -> str:
        return f"{self.inner[0]}x{self.inner[1]} chessboard (inner corners)"

    @property
    def advice(self) -> str:
        return (
            "Check --board (count inner corners, not squares) and that the whole board is in view"
        )

    def find(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``obj`` (N, 3) m and ``img`` (N, 2) px of the corners in ``gray`` (H, W) uint8, or
        None unless all N = cols*rows are found."""
        corners = find_chessboard(gray, self.inner)
        if corners is None:
            return None
        return board_points(self.inner, self.square), corners


@dataclass(frozen=True)
class Charuco:
    """A ChArUco board of ``squares`` = (cols, rows) squares of side ``square`` m, with ArUco
    markers of side ``marker`` m from the predefined ``dictionary`` (e.g. ``"DICT_5X5_100"``).
    ``legacy``: the layout of OpenCV before 4.6 and of calib.io, which differs from today's
    only for an even number of rows (a mismatch finds the markers but no corners).

    Raises :class:`InputError` for an unknown dictionary, a marker not smaller than the square,
    or a board with fewer than :data:`MIN_CHARUCO_CORNERS` inner corners or more white squares
    than the dictionary has markers.
    """

    squares: tuple[int, int]
    square: float
    marker: float
    dictionary: str
    legacy: bool = False

    def __post_init__(self) -> None:
        if self.dictionary not in DICTIONARIES:
            raise InputError(
                f"unknown ArUco dictionary {self.dictionary!r}; OpenCV's predefined ones are "
                + ", ".join(DICTIONARIES),
                where="--charuco",
            )
        if not 0 < self.marker < self.square:
            raise InputError(
                f"the marker side ({self.marker:g} m) must be positive and smaller than the "
                f"square ({self.square:g} m)",
                where="--marker",
            )
        cols, rows = self.squares
        if (cols - 1) * (rows - 1) < MIN_CHARUCO_CORNERS:
            raise InputError(
                f"a {cols}x{rows} ChArUco board has too few corners; give its squares, "
                "COLSxROWS (e.g. 7x5)",
                where="--board",
            )
        available = len(self._dictionary.bytesList)
        if cols * rows // 2 > available:
            raise InputError(
                f"a {cols}x{rows} board needs {cols * rows // 2} markers, but "
                f"{self.dictionary} has {available}",
                where="--charuco",
            )

    @cached_property
    def _dictionary(self) -> cv2.aruco.Dictionary:
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    @cached_property
    def cv_board(self) -> cv2.aruco.CharucoBoard:
        """The OpenCV board (for ``generateImage``, ``matchImagePoints``)."""
        board = cv2.aruco.CharucoBoard(self.squares, self.square, self.marker, self._dictionary)
        board.setLegacyPattern(self.legacy)
        return board

    @cached_property
    def _detector(self) -> cv2.aruco.CharucoDetector:
        return cv2.aruco.CharucoDetector(self.cv_board)

    @property
    def label(self) -> str:
        cols, rows = self.squares
        layout = ", legacy layout" if self.legacy else ""
        return f"{cols}x{rows} ChArUco board (squares, {self.dictionary}{layout})"

    @property
    def advice(self) -> str:
        text = (
            "Check --board (count squares, not inner corners), --charuco (the dictionary the "
            f"board was printed with) and --marker; a view needs {MIN_CHARUCO_CORNERS} corners"
        )
        if self.squares[1] % 2 == 0 and not self.legacy:
            text += (
                "; a board with an even number of rows from OpenCV < 4.6 or calib.io needs --legacy"
            )
        return text

    def find(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``obj`` (N, 3) m and ``img`` (N, 2) px of the ChArUco corners found in ``gray``
        (H, W) uint8 (subpixel, refined by the detector), or None when fewer than
        :data:`MIN_CHARUCO_CORNERS` are found or all but one lie on one line."""
        corners, ids, _, _ = self._detector.detectBoard(gray)
        if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
            return None
        obj, img = self.cv_board.matchImagePoints(corners, ids)
        obj = obj.reshape(-1, 3).astype(np.float64)
        grid = np.rint(obj[:, :2] / self.square).astype(np.int64)
        if len(grid) - largest_line(grid) < 2:
            return None  # no four corners in general position: the view's homography is unknown
        return obj, img.reshape(-1, 2).astype(np.float64)


def largest_line(grid: np.ndarray) -> int:
    """The most points of ``grid`` (N, 2) int (distinct corner indices) on one straight line.

    A view fixes its board's homography only if four of its corners have no three on a line;
    that holds exactly when at least two corners lie off the largest line (two off it, and two
    on it but off the line through those two).
    """
    best = min(len(grid), 2)
    for p in grid:
        d = grid - p
        d = d[(d != 0).any(axis=1)]
        if len(d) == 0:
            continue
        d //= np.gcd(d[:, 0], d[:, 1])[:, None]
        d[(d[:, 0] < 0) | ((d[:, 0] == 0) & (d[:, 1] < 0))] *= -1  # one direction per line
        best = max(best, int(np.unique(d, axis=0, return_counts=True)[1].max()) + 1)
    return best


Board = Chessboard | Charuco
