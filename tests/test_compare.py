"""posefit compare: both methods on one input, numbers equal to ``solve --report``."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
from rerun.chunk import RrdReader

from posefit import cli
from posefit.compare import compare, format_table, run_methods, write_compare
from posefit.config import load_config
from posefit.io import read_tracks, write_tracks
from posefit.model import Poses, Tracks
from posefit.pipeline import prepare_tracks
from posefit.skeleton import forward_kinematics

HAVE_FIT = importlib.util.find_spec("posefit.solvers.fit") is not None
SCALE = 400.0

ARM_TOML = f"""
root = "right_shoulder"
[[segments]]
parent = "right_shoulder"
child = "right_elbow"
length = 0.30
[[segments]]
parent = "right_elbow"
child = "right_wrist"
length = 0.25
[camera]
model = "orthographic"
scale = {SCALE}
"""


def arm_scene(tmp_path, n_frames=40):
    """Noise-free arm whose upper arm always tilts toward the camera and forearm away: the
    naive method's default signs (seed 1.5/1.6), so with the true scale it is exact."""
    cfg_path = tmp_path / "arm.toml"
    cfg_path.write_text(ARM_TOML)
    config = load_config(cfg_path)
    t = np.linspace(0, 2 * np.pi, n_frames)
    tilt = np.stack([0.5 + 0.2 * np.sin(t), 0.4 + 0.2 * np.cos(t)], axis=1)  # rad, > 0
    heading = np.stack([1.2 + 0.3 * np.sin(t), 0.4 + 0.5 * np.cos(t)], axis=1)
    sign = np.array([-1.0, 1.0])  # upper arm -Z (toward), forearm +Z (away)
    d = np.stack(
        [np.cos(tilt) * np.cos(heading), np.cos(tilt) * np.sin(heading), sign * np.sin(tilt)],
        axis=-1,
    )
    xyz = forward_kinematics(config.skeleton, d)
    root = np.stack([500.0 + t, 300.0 + 0 * t], axis=1)
    uv = root[:, None, :] + SCALE * xyz[..., :2]
    frames = np.arange(n_frames)
    tracks = Tracks(config.skeleton.markers, frames, uv, np.ones(uv.shape[:2]), time=frames / 25)
    tracks_path = tmp_path / "arm.csv"
    write_tracks(tracks_path, tracks)
    truth = Poses(config.skeleton.markers, frames, xyz)
    return tracks_path, cfg_path, truth


METHODS = [
    "naive",
    pytest.param(
        "optimize", marks=pytest.mark.skipif(not HAVE_FIT, reason="fit not on this branch")
    ),
]


@pytest.mark.parametrize("method", METHODS)
def test_numbers_equal_solve_report(tmp_path, method, capsys):
    tracks_path, cfg_path, _ = arm_scene(tmp_path)
    report_path = tmp_path / f"{method}.json"
    argv = ["solve", str(tracks_path), "-c", str(cfg_path), "--method", method]
    assert cli.main([*argv, "-o", str(tmp_path / "o.csv"), "--report", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    comparison = compare(read_tracks(tracks_path), load_config(cfg_path))
    column = json.loads(json.dumps(dict(comparison)))["methods"][method]
    checked = 0
    for key, value in column.items():
        if key in report and key != "wall_time_s":
            assert value == report[key], key
            checked += 1
    assert checked >= 10
    assert column["wall_time_s"] > 0


def test_against_truth(tmp_path):
    tracks_path, cfg_path, truth = arm_scene(tmp_path)
    tracks, config = read_tracks(tracks_path), load_config(cfg_path)
    naive = compare(tracks, config, truth)["methods"]["naive"]
    assert naive["frames_reconstructed"] == 40
    assert naive["cos_alpha_gt_1_total"] == 0
    assert naive["truth"]["mpjpe_mm"] < 0.01  # tracks are written to 2 decimals of a pixel
    assert naive["truth"]["wrong_sign_percent"] == 0.0
    assert naive["sign_decisions"] == {
        "toward": 40,
        "away": 40,
        "undecided": 0,
        "flips": 0,
        "flips_per_segment": {"right_shoulder-right_elbow": 0, "right_elbow-right_wrist": 0},
    }
    # Mirror the wrist's depth about the elbow in the truth: the forearm's sign is then wrong
    # in every frame and the wrist is off by twice its depth below the elbow.
    xyz = truth.xyz.copy()
    dz = xyz[:, 2, 2] - xyz[:, 1, 2]
    xyz[:, 2, 2] -= 2 * dz
    mirrored = compare(tracks, config, Poses(truth.markers, truth.frames, xyz))
    score = mirrored["methods"]["naive"]["truth"]
    assert score["wrong_sign_percent"] == pytest.approx(50.0)
    assert score["mpjpe_mm_per_marker"]["right_elbow"] < 0.01
    expected = 1000 * np.mean(2 * np.abs(dz))
    assert score["mpjpe_mm_per_marker"]["right_wrist"] == pytest.approx(expected, abs=0.02)


def test_write_compare_and_table(tmp_path):
    tracks_path, cfg_path, truth = arm_scene(tmp_path)
    tracks, config = read_tracks(tracks_path), load_config(cfg_path)
    comparison = compare(tracks, config, truth)
    out = tmp_path / "cmp"
    paths = write_compare(out, tracks, config, comparison, truth=truth)
    names = sorted(p.name for p in paths)
    assert names == sorted(
        [
            "compare.json",
            "compare.rrd",
            "alpha.png",
            "reprojection.png",
            "trajectories.png",
            "truth_error.png",
        ]
    )
    assert json.loads((out / "compare.json").read_text()) == json.loads(
        json.dumps(dict(comparison))
    )
    entities = {c.entity_path for c in RrdReader(out / "compare.rrd").stream()}
    for m in comparison.results:
        assert f"/world/{m}" in entities
    table = format_table(comparison)
    lines = table.splitlines()
    assert lines[0].split() == list(comparison["methods"])
    assert any(line.startswith("cos α > 1") for line in lines)
    assert any(line.startswith("  MPJPE right_wrist (mm)") for line in lines)
    row = next(line for line in lines if line.startswith("frames reconstructed"))
    assert "40 / 40" in row


def test_a_missing_solver_is_skipped_not_fatal(tmp_path, monkeypatch):
    tracks_path, cfg_path, _ = arm_scene(tmp_path, n_frames=10)
    config = load_config(cfg_path)
    prepared = prepare_tracks(read_tracks(tracks_path), config)
    import posefit.compare as cmp

    real = cmp.solve_prepared

    def fake(tracks, config, method="optimize", **kw):
        if method == "optimize":
            raise ModuleNotFoundError("no fit", name="posefit.solvers.fit")
        return real(tracks, config, method, **kw)

    monkeypatch.setattr(cmp, "solve_prepared", fake)
    results, skipped = run_methods(prepared, config)
    assert list(results) == ["naive"]
    assert "posefit.solvers.fit" in skipped["optimize"]
    comparison = compare(read_tracks(tracks_path), config)
    assert "optimize: not run" in format_table(comparison)


def test_cli_compare(tmp_path, capsys):
    tracks_path, cfg_path, truth = arm_scene(tmp_path, n_frames=12)
    from posefit.io import write_poses

    truth_path = tmp_path / "truth.csv"
    write_poses(truth_path, truth)
    argv = ["compare", str(tracks_path), "-c", str(cfg_path), "--truth", str(truth_path)]
    assert cli.main([*argv, "-o", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "MPJPE (mm)" in printed and "naive" in printed.splitlines()[0]
    written = json.loads((tmp_path / "out" / "compare.json").read_text())
    assert written["methods"]["naive"]["truth"]["mpjpe_mm"] < 0.01
    assert (tmp_path / "out" / "truth_error.png").exists()
    assert cli.main(["compare", str(tracks_path), "-c", str(cfg_path)]) == 0
    assert (tmp_path / "arm.compare" / "compare.rrd").exists()
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,marker,X,Y,Z\n0,nose,0,0,0\n")
    assert cli.main([*argv[:4], "--truth", str(bad), "-o", str(tmp_path / "x")]) == 2
    assert "truth" in capsys.readouterr().err


def test_cli_compare_truth_of_other_frames_and_markers(tmp_path, capsys):
    tracks_path, cfg_path, truth = arm_scene(tmp_path, n_frames=12)
    from posefit.io import write_poses

    # A truth of a longer clip (frames 6..29) with an extra marker: scored on frames 6..11,
    # the frames the tracks do not have are left out (not counted as failed), with a warning.
    frames = np.arange(6, 30)
    xyz = np.concatenate([truth.xyz[6:], np.full((18, 3, 3), 0.5)])
    hat = np.ones((24, 1, 3))
    longer = Poses((*truth.markers, "hat"), frames, np.concatenate([xyz, hat], axis=1))
    path = tmp_path / "longer.csv"
    write_poses(path, longer)
    argv = ["compare", str(tracks_path), "-c", str(cfg_path), "-o", str(tmp_path / "o")]
    assert cli.main([*argv, "--truth", str(path)]) == 0
    err = capsys.readouterr().err
    assert "18 frame(s) of the truth are not in the tracks: not scored" in err
    naive = json.loads((tmp_path / "o" / "compare.json").read_text())["methods"]["naive"]
    assert naive["truth"]["frames_scored"] == 6
    assert naive["truth"]["failed_fraction"] == 0.0
    assert naive["truth"]["mpjpe_mm"] < 0.01

    # No frame in common, or a marker of the config missing: refused before solving, naming
    # the truth file.
    write_poses(path, Poses(truth.markers, truth.frames + 100, truth.xyz))
    assert cli.main([*argv, "--truth", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: no frame of the truth is in the tracks" in err[0]
    write_poses(path, Poses(truth.markers[:2], truth.frames, truth.xyz[:, :2]))
    assert cli.main([*argv, "--truth", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: the truth has no marker(s) right_wrist" in err[0]
    assert not (tmp_path / "o2").exists()


def test_cli_compare_truth_without_its_root_is_left_out_or_refused(tmp_path, capsys):
    # a truth whose root rows were blank scored nothing (MPJPE '-') while compare.json said
    # 12 frames scored, unwarned; blank in half the frames, those were dropped unsaid
    from posefit.io import write_poses

    tracks_path, cfg_path, truth = arm_scene(tmp_path, n_frames=12)
    xyz = truth.xyz.copy()
    xyz[:5, 0] = np.nan
    path = tmp_path / "gt.csv"
    write_poses(path, Poses(truth.markers, truth.frames, xyz))
    argv = ["compare", str(tracks_path), "-c", str(cfg_path), "-o", str(tmp_path / "o")]
    assert cli.main([*argv, "--truth", str(path)]) == 0
    err = capsys.readouterr().err
    assert f"{path}: the truth gives no root 'right_shoulder'" in err
    assert "in 5 frame(s) (0..4): not scored" in err
    assert "the truth covers" not in err  # those frames said once, not twice
    naive = json.loads((tmp_path / "o" / "compare.json").read_text())["methods"]["naive"]
    assert naive["truth"]["frames_scored"] == 7

    xyz[:, 0] = np.nan
    write_poses(path, Poses(truth.markers, truth.frames, xyz))
    argv[-1] = str(tmp_path / "o2")
    assert cli.main([*argv, "--truth", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: the truth never gives the root 'right_shoulder'" in err[0]
    assert not (tmp_path / "o2").exists()


def test_cli_compare_output_folder_that_is_a_file(tmp_path, capsys):
    tracks_path, cfg_path, _ = arm_scene(tmp_path, n_frames=5)
    before = tracks_path.read_text()
    argv = ["compare", str(tracks_path), "-c", str(cfg_path), "-o"]
    assert cli.main([*argv, str(tracks_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{tracks_path}: is a file" in err[0], err
    assert tracks_path.read_text() == before


def test_cli_compare_config_mistake_is_fatal(tmp_path, capsys):
    tracks_path, cfg_path, _ = arm_scene(tmp_path, n_frames=5)
    cfg_path.write_text(ARM_TOML + "[fit]\nwindoww = 3\n")
    argv = ["compare", str(tracks_path), "-c", str(cfg_path), "-o", str(tmp_path / "o")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{cfg_path}:fit.windoww: unknown key" in err[0], err
    assert not (tmp_path / "o").exists()


def test_cli_compare_passes_on_each_methods_warnings(tmp_path, capsys):
    # compare printed none of the solvers' warnings (scale a lower bound, markers never
    # seen, cos α > 1, ...) and compare.json did not hold them either.
    tracks_path, cfg_path, _ = arm_scene(tmp_path, n_frames=12)
    cfg_path.write_text(ARM_TOML.replace(f"scale = {SCALE}", ""))
    argv = ["compare", str(tracks_path), "-c", str(cfg_path), "-o", str(tmp_path / "o")]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert "posefit: warning: naive: scale is the smallest feasible one" in err
    assert "posefit: warning: optimize: scale is a lower bound" in err
    written = json.loads((tmp_path / "o" / "compare.json").read_text())
    assert any("lower bound" in w for w in written["methods"]["optimize"]["warnings"])


@pytest.mark.parametrize(
    ("change", "warning"),
    [
        ("millimetres", "the truth's segments are 1e+03 times as long as the config's"),
        ("first half", "the truth covers 6 of the 12 frames of the tracks"),
    ],
)
def test_check_truth_warns_of_a_truth_that_cannot_score_the_whole_take(
    tmp_path, caplog, change, warning
):
    from posefit.compare import check_truth

    tracks_path, cfg_path, truth = arm_scene(tmp_path, n_frames=12)
    if change == "millimetres":  # 323,000 mm MPJPE without a word
        truth = Poses(truth.markers, truth.frames, 1000 * truth.xyz)
    else:
        truth = Poses(truth.markers, truth.frames[:6], truth.xyz[:6])
    config = load_config(cfg_path)
    with caplog.at_level("WARNING", logger="posefit"):
        check_truth(truth, config, read_tracks(tracks_path), path="gt.csv")
    assert [r.getMessage() for r in caplog.records if warning in r.getMessage()]
    caplog.clear()
    _, _, whole = arm_scene(tmp_path, n_frames=12)
    with caplog.at_level("WARNING", logger="posefit"):
        check_truth(whole, config, read_tracks(tracks_path), path="gt.csv")
    assert not caplog.records


def test_compare_says_how_much_of_the_truth_the_scores_cover():
    # the MPJPE is over the marker-frames a result places: a result placing few of them
    # must not read as the better one
    from posefit import solve
    from posefit.compare import truth_summary
    from scenes import ARM, scene

    tracks, config, xyz, _ = scene(ARM, F=20, noise=0.3)
    result = solve(tracks, config)
    truth = Poses(config.skeleton.markers, tracks.frames, xyz)
    assert truth_summary(config, result, truth)["placed_percent"] == pytest.approx(100.0)
    result.poses.xyz[5:, 2] = np.nan
    assert truth_summary(config, result, truth)["placed_percent"] == pytest.approx(62.5)
