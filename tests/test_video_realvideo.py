"""Real footage: a red ball on a string (../shared/realvideo, see its README)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from posefit.io import read_tracks
from posefit.video.commands import main

VIDEO = (
    Path(__file__).resolve().parents[1].parent / "shared" / "realvideo" / "pendulum_red_ball.mp4"
)


def fit_circle(xy: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Least-squares circle through (N, 2) points: centre (2,), radius, residuals (N,) px."""

    def residuals(p):
        return np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1]) - p[2]

    # Start far above the arc (the pivot is above the frame).
    start = [xy[:, 0].mean(), xy[:, 1].mean() - 1000.0, 1000.0]
    sol = least_squares(residuals, start)
    return sol.x[:2], float(sol.x[2]), sol.fun


@pytest.fixture(scope="module")
def ball_track(tmp_path_factory):
    if not VIDEO.exists():
        pytest.skip(f"real footage not found at {VIDEO}")
    folder = tmp_path_factory.mktemp("real")
    cfg = folder / "ball.toml"
    cfg.write_text('root = "ball"   # one marker, no segments: enough to track\n')
    out = folder / "ball.csv"
    assert main(["track", str(VIDEO), "-c", str(cfg), "-o", str(out), "--quiet"]) == 0
    return read_tracks(out)


def test_ball_is_followed_in_every_frame(ball_track):
    assert ball_track.n_frames == 305
    assert np.isfinite(ball_track.uv).all()
    assert ball_track.time[-1] == pytest.approx(304 / 29.75, rel=1e-6)
    steps = np.linalg.norm(np.diff(ball_track.uv[:, 0], axis=0), axis=1)
    assert steps.max() < 30  # never a jump to another blob (the fastest swing is ~23 px)


def test_track_lies_on_a_circle_arc_within_the_footage_noise(ball_track):
    xy = ball_track.uv[:, 0]
    centre, radius, res = fit_circle(xy)
    rms = float(np.sqrt(np.mean(res**2)))
    print(f"circle: centre {centre.round(1)}, radius {radius:.1f} px, RMS {rms:.3f} px")
    assert centre[1] < -1000  # the pivot is far above the top edge
    assert rms < 1.3  # plain thresholding: about 1.2 px
    # Frame-to-frame jitter, what the detector adds: second differences of the residual.
    jitter = np.sqrt(np.mean((res[1:-1] - 0.5 * (res[:-2] + res[2:])) ** 2) / 1.5)
    assert jitter < 0.2


def test_the_ball_named_red_is_followed_by_its_colour(tmp_path, capsys):
    # [track.colors]: the ball reads BGR about (5, 2, 98), far from a bright red in
    # lightness but not in hue; named blue it is never taken.
    if not VIDEO.exists():
        pytest.skip(f"real footage not found at {VIDEO}")
    codes = {}
    for colour in ("red", "blue"):
        cfg = tmp_path / f"{colour}.toml"
        cfg.write_text(f'root = "ball"\n[track.colors]\nball = "{colour}"\n')
        codes[colour] = main(["track", str(VIDEO), "-c", str(cfg), "-o",
                              str(tmp_path / f"{colour}.csv"), "--quiet"])  # fmt: skip
    assert codes == {"red": 0, "blue": 2}
    assert np.isfinite(read_tracks(tmp_path / "red.csv").uv).all()
    assert "ball (blue) matched no blob in any frame" in capsys.readouterr().err
    assert not (tmp_path / "blue.csv").exists()
