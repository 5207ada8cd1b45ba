"""Inputs of kinds the bundled examples do not have (found by red-teaming the CLI): each must
give a sane result or one clear line on stderr, never a traceback or a silent wrong number."""

from __future__ import annotations

import numpy as np
import pytest

from posefit.cli import main
from posefit.io import read_poses
from test_cli_errors import ARM


def arm_rows(n: int = 30, *, wrist_weight=lambda f: 1.0, elbow=None) -> str:
    """An arm swinging in the image (px): shoulder fixed at (400, 300), 100 px per metre
    times the lengths of ``ARM`` (0.3, 0.25 m), both segments in and out of the plane."""
    lines = ["frame,marker,x,y,weight"]
    for f in range(n):
        a, b = 0.9 * np.sin(0.2 * f), 0.7 * np.cos(0.15 * f)
        e = (400 + 30 * np.cos(a) * np.sin(0.1 * f + 1), 300 + 30 * np.cos(a) * np.cos(0.1 * f))
        if elbow is not None:
            e = elbow(f)
        w = (e[0] + 25 * np.cos(b), e[1] + 25 * np.sin(b) * np.cos(a))
        lines += [
            f"{f},s,400,300,1",
            f"{f},e,{e[0]:.3f},{e[1]:.3f},1",
            f"{f},w,{w[0]:.3f},{w[1]:.3f},{wrist_weight(f)}",
        ]
    return "\n".join(lines) + "\n"


def solve(tmp_path, capsys, tracks: str, config: str = ARM, method: str = "optimize"):
    t, c, out = tmp_path / "t.csv", tmp_path / "c.toml", tmp_path / "out.csv"
    t.write_text(tracks)
    c.write_text(config)
    code = main(["solve", str(t), "-c", str(c), "--method", method, "-o", str(out)])
    return code, capsys.readouterr().err, out


@pytest.mark.parametrize("method", ["optimize", "naive"])
def test_weight_zero_is_no_observation_for_both_methods(tmp_path, capsys, method):
    # the naive method used to reconstruct a weight-0 wrist while warning it was never seen
    code, err, out = solve(tmp_path, capsys, arm_rows(wrist_weight=lambda f: 0), method=method)
    assert code == 0, err
    assert "never seen: w" in err
    poses = read_poses(out)
    assert np.isnan(poses.xyz[:, 2]).all()
    assert np.isfinite(poses.xyz[:, 1]).all()


@pytest.mark.parametrize("method", ["optimize", "naive"])
def test_weight_zero_in_one_frame_is_left_empty_there(tmp_path, capsys, method):
    code, err, out = solve(
        tmp_path, capsys, arm_rows(wrist_weight=lambda f: 0 if f == 7 else 0.9), method=method
    )
    assert code == 0, err
    xyz = read_poses(out).xyz
    # a leaf unseen in a frame is left empty there by both methods (never invented)
    assert np.isnan(xyz[7, 2]).all()
    assert np.isfinite(np.delete(xyz[:, 2], 7, axis=0)).all()


@pytest.mark.parametrize("method", ["optimize", "naive"])
def test_segment_pointing_at_the_camera_throughout(tmp_path, capsys, method):
    # the elbow on the shoulder's pixel in every frame: the upper arm is along the line of
    # sight; the smallest feasible scale comes from the forearm. It used to be -0.07 px/m
    # (an error naming "the scale rule") with numpy's RuntimeWarnings on stderr.
    code, err, out = solve(tmp_path, capsys, arm_rows(elbow=lambda f: (400, 300)), method=method)
    assert code == 0, err
    assert "RuntimeWarning" not in err
    xyz = read_poses(out).xyz
    # the upper arm comes out (nearly) along Z, its full length
    assert np.allclose(np.abs(xyz[:, 1, 2]), 0.3, atol=0.01)


PINHOLE = 'model = "pinhole"\nfx = 1000.0\nfy = 1000.0\ncx = 400.0\ncy = 300.0\n'


@pytest.mark.parametrize(
    ("camera", "warned"),
    [
        ("scale = 100.0", False),  # the scale arm_rows draws at
        ("scale = 50000.0", True),  # 500 times too large: every segment along the sight line
        (PINHOLE + "root_depth = 10.0", False),
        (PINHOLE + "root_depth = 0.05", True),
    ],
)
@pytest.mark.parametrize("method", ["optimize", "naive"])
def test_a_given_scale_far_too_large_is_warned_about(tmp_path, capsys, camera, warned, method):
    # the data cannot refuse a scale too large (every segment tilts out of the plane to fit):
    # 50,000 px/m passed without a word
    config = ARM + f"[camera]\n{camera}\n"
    code, err, _ = solve(tmp_path, capsys, arm_rows(), config, method=method)
    assert code == 0, err
    assert ("no segment ever shows more than" in err) == warned, err


def test_naive_says_why_frames_without_the_root_are_empty(tmp_path, capsys):
    rows = arm_rows().splitlines()
    rows = [r for r in rows if not (r.startswith(("3,s,", "4,s,")))]
    code, err, out = solve(tmp_path, capsys, "\n".join(rows) + "\n", method="naive")
    assert code == 0, err
    assert "the root 's' is unseen in 2 frame(s): left empty there" in err
    xyz = read_poses(out).xyz
    assert np.isnan(xyz[3:5]).all() and np.isfinite(xyz[5]).all()


@pytest.mark.parametrize(("jump", "loss"), [(0, "l2"), (1000, "l2"), (1000, "huber")])
def test_a_far_off_detection_is_left_out_and_named(tmp_path, capsys, jump, loss):
    # one wrist 1,000 px off pulled the whole window of an l2 fit, without a word
    rows = arm_rows(60).splitlines()
    for j, r in enumerate(rows):
        if r.startswith("15,w,"):
            f, m, x, y, w = r.split(",")
            rows[j] = f"{f},{m},{float(x) + jump:.3f},{y},{w}"
    config = ARM + f'[camera]\nscale = 100.0\n[fit]\nloss = "{loss}"\n'
    code, err, out = solve(tmp_path, capsys, "\n".join(rows) + "\n", config)
    assert code == 0, err
    assert ("1 detection(s) left out as missing (w at frame 15)" in err) == bool(jump), err
    assert "lie far from the fit" not in err
    # the wrist is then a missing observation: empty in that frame, the rest there
    xyz = read_poses(out).xyz[15]
    assert np.isfinite(xyz[:2]).all() and np.isnan(xyz[2]).all() == bool(jump)


@pytest.mark.parametrize("method", ["optimize", "naive"])
def test_a_config_marker_the_tracks_never_name_is_left_empty(tmp_path, capsys, method):
    # a wrist the tracker never found has no rows at all: the rest is solved, the wrist's
    # rows written empty (it used to be refused as bad input)
    rows = [r for r in arm_rows(30).splitlines() if ",w," not in r]
    config = ARM + "[camera]\nscale = 100.0\n"
    code, err, out = solve(tmp_path, capsys, "\n".join(rows) + "\n", config, method=method)
    assert code == 0, err
    assert "never seen: w" in err
    xyz = read_poses(out).xyz
    assert np.isnan(xyz[:, 2]).all()
    # the elbow everywhere (the closed form: where its cos α <= 1)
    assert np.isfinite(xyz[:, 1]).all(axis=1).mean() > (0.99 if method == "optimize" else 0.7)


def test_the_summary_counts_frames_with_a_marker_left_empty(tmp_path, capsys):
    rows = [r for r in arm_rows(30).splitlines() if ",w," not in r]
    t, c = tmp_path / "t.csv", tmp_path / "c.toml"
    t.write_text("\n".join(rows) + "\n")
    c.write_text(ARM + "[camera]\nscale = 100.0\n")
    assert main(["solve", str(t), "-c", str(c), "-o", str(tmp_path / "o.csv")]) == 0
    assert "0 / 30  (and 30 in part: some markers empty)" in capsys.readouterr().out


def test_an_interior_marker_placed_unseen_is_named_with_its_frames(tmp_path, capsys):
    # the elbow seen at frame 10 only, shoulder and wrist throughout: the fit placed it in
    # every frame (on the circle the two lengths leave), 120 mm off, without a word
    rows = [r for r in arm_rows().splitlines() if ",e," not in r or r.startswith("10,")]
    code, err, out = solve(tmp_path, capsys, "\n".join(rows) + "\n")
    assert code == 0, err
    assert (
        "placed where unseen while a marker beyond is seen: e 29 of 30 frame(s) (0..9, 11..29)"
        in err
    )
    assert np.isfinite(read_poses(out).xyz[:, 1]).all()  # placed, as the README says


def test_a_root_unseen_between_its_sightings_is_named_with_its_frames(tmp_path, capsys):
    rows = [
        r for r in arm_rows().splitlines() if ",s," not in r or not 12 <= int(r.split(",")[0]) <= 16
    ]
    code, err, _ = solve(tmp_path, capsys, "\n".join(rows) + "\n")
    assert code == 0, err
    assert "the root 's' unseen in 5 of 30 frame(s) between its sightings (12..16)" in err


def test_markers_placed_unseen_are_named_in_one_line():
    # a video's scattered dropouts: one warning for all the interior markers placed, the
    # longest gaps first (eight markers' lines buried the rest)
    from posefit.model import Segment
    from posefit.skeleton import make_skeleton
    from posefit.solvers.fit import _placed_unseen_warnings

    sk = make_skeleton(
        "a", [Segment("a", "b", 1.0), Segment("b", "c", 1.0), Segment("c", "d", 1.0)]
    )
    placed = np.ones((10, 4), dtype=bool)
    placed[3, 1] = False  # b once
    placed[4:9, 2] = False  # c for five frames
    warnings = _placed_unseen_warnings(placed, np.zeros_like(placed), sk, np.arange(10))
    assert len(warnings) == 1
    assert "seen: c 5 of 10 frame(s) (4..8); b 1 of 10 frame(s) (3)." in warnings[0]
