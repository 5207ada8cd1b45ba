"""Lens distortion: undistorting must invert the distortion, or say where it cannot."""

from __future__ import annotations

import numpy as np
import pytest

from posefit.camera import distort_points, undistort_points
from posefit.model import Camera
from test_cli_unseen import arm_rows, solve

GRID = np.stack(np.meshgrid(np.linspace(0, 1920, 25), np.linspace(0, 1080, 15)), -1)


@pytest.mark.parametrize(
    "dist",
    [
        (0.1, -0.05, 0.001, 0.001, 0.0),
        (-0.4, 0.2, 0.0, 0.0, -0.05),  # a phone's wide lens: OpenCV's 5 iterations, 2.5 px off
        (-0.2, 0.05, 0.002, -0.001, 0.0, 0.0, 0.0, 0.0),
    ],
)
def test_undistort_inverts_distort_over_a_1080p_image(dist):
    cam = Camera("pinhole", fx=1400.0, fy=1400.0, cx=960.0, cy=540.0, distortion=dist)
    back = distort_points(undistort_points(GRID, cam), cam)
    assert np.abs(back - GRID).max() < 1e-3  # px


def test_coefficients_that_cannot_be_inverted_are_warned_about(tmp_path, capsys):
    # k1 = -2 folds the image: undistortion gave points up to 1,364 px off, silently
    # the arm about (400, 300) px, 1,000 px off the principal point: r = 1 in normalised units
    pinhole = '[camera]\nmodel = "pinhole"\nfx = 1000.0\nfy = 1000.0\ncx = -600.0\ncy = 300.0\n'
    from test_cli_errors import ARM

    for dist, warned in (("[0.05, 0.0, 0.0, 0.0]", False), ("[-2.0, 0.0, 0.0, 0.0]", True)):
        config = ARM + pinhole + f"distortion = {dist}\n"
        code, err, _ = solve(tmp_path, capsys, arm_rows(), config, method="naive")
        assert code == 0, err
        assert ("undistortion does not invert" in err) == warned, err
