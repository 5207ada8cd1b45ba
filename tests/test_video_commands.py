"""The track / calibrate / synth commands, and synth -> calibrate -> track -> solve."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from posefit.config import load_config
from posefit.io import read_poses, read_tracks
from posefit.metrics import mpjpe_mm
from posefit.video.commands import main


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def arm_scene(tmp_path_factory) -> Path:
    """A small synthetic arm video with chessboards, rendered once for this module."""
    folder = tmp_path_factory.mktemp("arm")
    video = folder / "arm.avi"
    code = main(
        ["synth", "arm", "-o", str(video), "--frames", "60", "--size", "640x480",
         "--focal", "600", "--noise", "2", "--occlude", "--boards", "12"]
    )  # fmt: skip
    assert code == 0
    return video


def test_synth_writes_video_truth_tracks_config_boards(arm_scene):
    stem = arm_scene.with_suffix("")
    config = load_config(f"{stem}.toml")
    assert config.skeleton.markers == ("shoulder", "elbow", "wrist")
    assert config.camera.model == "pinhole" and len(config.camera.distortion) == 5
    truth = read_poses(f"{stem}.truth.csv")
    assert np.allclose(truth.xyz[:, 0], 0.0)  # root-relative
    lengths = np.linalg.norm(truth.xyz[:, 1] - truth.xyz[:, 0], axis=1)
    assert np.allclose(lengths, 0.30, atol=1e-6)
    true_tracks = read_tracks(f"{stem}.true_tracks.csv")
    assert true_tracks.n_frames == 60
    assert len(list(Path(f"{stem}_boards").glob("board_*.png"))) == 12


def test_track_follows_rendered_markers_and_reports_gaps(arm_scene, tmp_path, capsys):
    stem = arm_scene.with_suffix("")
    out = tmp_path / "tracks.csv"
    code, text, _ = _run(capsys, "track", arm_scene, "-c", f"{stem}.toml", "-o", out, "--quiet")
    assert code == 0
    assert "wrist: seen in" in text and "lost 1 times, found again 1 times" in text
    tracks = read_tracks(out)
    truth = read_tracks(f"{stem}.true_tracks.csv").select(tracks.markers)
    assert tracks.time is not None and tracks.time[1] == pytest.approx(1 / 30, abs=1e-6)
    both = np.isfinite(tracks.uv[..., 0]) & np.isfinite(truth.uv[..., 0])
    err = np.linalg.norm(tracks.uv - truth.uv, axis=-1)[both]
    assert both.sum() > 0.8 * np.isfinite(truth.uv[..., 0]).sum()
    assert np.sqrt(np.mean(err**2)) < 0.3  # no swaps, no jumps: every match is accurate
    # The occluded wrist is absent, not invented.
    assert not np.isfinite(tracks.uv[26:34, 2, 0]).any()


def test_track_with_labels_and_rrd(arm_scene, tmp_path, capsys):
    stem = arm_scene.with_suffix("")
    truth = read_tracks(f"{stem}.true_tracks.csv")
    labels = tmp_path / "labels.csv"
    rows = ["frame,marker,x,y"]
    for m, name in enumerate(truth.markers):
        x, y = truth.uv[10, m] + 4.0  # approximate clicks
        rows.append(f"10,{name},{x:.1f},{y:.1f}")
    labels.write_text("\n".join(rows) + "\n")
    out, rrd = tmp_path / "t.csv", tmp_path / "t.rrd"
    code, text, _ = _run(
        capsys, "track", arm_scene, "-c", f"{stem}.toml", "-o", out, "--labels", labels,
        "--rrd", rrd, "--quiet",
    )  # fmt: skip
    assert code == 0 and "the labels file at frame 10" in text
    assert rrd.stat().st_size > 10_000
    tracks = read_tracks(out).select(truth.markers)
    both = np.isfinite(tracks.uv[..., 0]) & np.isfinite(truth.uv[..., 0])
    assert np.nanmax(np.linalg.norm(tracks.uv - truth.uv, axis=-1)[both]) < 0.5


def test_track_with_a_marker_labelled_in_a_later_frame_only(arm_scene, tmp_path, capsys):
    # The wrist is left out of the labelled frame 10 (an empty cell) and placed at frame 20:
    # it is tracked from there on, and not before.
    stem = arm_scene.with_suffix("")
    truth = read_tracks(f"{stem}.true_tracks.csv")
    w = truth.markers.index("wrist")
    rows = ["frame,marker,x,y"]
    for m, name in enumerate(truth.markers):
        x, y = truth.uv[10, m] + 3.0
        rows.append(f"10,{name},{x:.1f},{y:.1f}" if m != w else f"10,{name},,")
    rows.append(f"20,wrist,{truth.uv[20, w, 0] - 2:.1f},{truth.uv[20, w, 1]:.1f}")
    labels = tmp_path / "labels.csv"
    labels.write_text("\n".join(rows) + "\n")
    out = tmp_path / "t.csv"
    code, text, _ = _run(
        capsys, "track", arm_scene, "-c", f"{stem}.toml", "-o", out, "--labels", labels, "--quiet"
    )
    assert code == 0, text
    tracks = read_tracks(out).select(truth.markers)
    assert not np.isfinite(tracks.uv[:20, w, 0]).any()
    later = np.isfinite(truth.uv[20:, w, 0])
    assert np.isfinite(tracks.uv[20:, w, 0])[later].mean() > 0.9
    both = np.isfinite(tracks.uv[..., 0]) & np.isfinite(truth.uv[..., 0])
    assert np.nanmax(np.linalg.norm(tracks.uv - truth.uv, axis=-1)[both]) < 0.5


def test_calibrate_command_writes_a_camera_table(arm_scene, tmp_path, capsys):
    stem = arm_scene.with_suffix("")
    out = tmp_path / "camera.toml"
    code, text, _ = _run(
        capsys, "calibrate", f"{stem}_boards", "--board", "9x6", "--square", "0.04", "-o", out
    )
    assert code == 0 and "from 12 of 12 views" in text and "RMS" in text
    cam = load_config_with_root(out).camera
    assert cam.fx == pytest.approx(600.0, rel=0.005)


def load_config_with_root(camera_toml: Path):
    path = camera_toml.with_name("with_root.toml")
    path.write_text('root = "a"\n' + camera_toml.read_text())
    return load_config(path)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["track", "{bad}", "-c", "{cfg}", "-o", "{out}"], "cannot decode as a video"),
        (["track", "{missing}", "-c", "{cfg}", "-o", "{out}"], "no such video file"),
        (["track", "{blank}", "-c", "{cfg}", "-o", "{out}"], "no markers found"),
        (["calibrate", "{blank}", "--board", "9x6", "--square", "0.04", "-o", "{out}"],
         "found in only 0 of"),
        (["calibrate", "{tmp}/none/*.png", "--board", "9x6", "--square", "0.04", "-o", "{out}"],
         "no images found"),
        (["calibrate", "{blank}", "--board", "9by6", "--square", "0.04", "-o", "{out}"],
         "COLSxROWS"),
        (["synth", "arm", "-o", "{tmp}/x.mov"], "must end in .avi"),
        # --min-views 0 reached cv2.calibrateCamera with no view (a cv2.error traceback),
        # --max-views 0 a division by zero.
        (["calibrate", "{blank}", "--board", "9x6", "--square", "0.04", "--min-views", "0",
          "-o", "{out}"], "--min-views must be at least 1"),
        (["calibrate", "{blank}", "--board", "9x6", "--square", "0.04", "--max-views", "0",
          "-o", "{out}"], "--max-views must be at least 1"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    from posefit.video.render import write_video

    cfg = tmp_path / "one.toml"
    cfg.write_text('root = "ball"\n')
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all" * 50)
    blank = tmp_path / "blank.avi"
    write_video(blank, (np.full((48, 64), 200, np.uint8) for _ in range(5)), 25.0)
    names = {
        "bad": bad, "missing": tmp_path / "nope.mp4", "blank": blank, "cfg": cfg,
        "out": tmp_path / "out.csv", "tmp": tmp_path,
    }  # fmt: skip
    code, _, err = _run(capsys, *[a.format(**names) for a in argv])
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("posefit: error: ") and message in lines[0]
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.parametrize("method", ["naive", "optimize"])
def test_end_to_end_video_to_3d_matches_tracks_from_truth(arm_scene, tmp_path, capsys, method):
    """synth -> calibrate -> track -> solve, against the same solve on the true 2D tracks:
    the video path must not add more than 10 % (or 2 mm) to the 3D error."""
    from posefit.pipeline import solve

    stem = arm_scene.with_suffix("")
    cam_toml, out = tmp_path / "camera.toml", tmp_path / "tracks.csv"
    assert main(["calibrate", f"{stem}_boards", "--board", "9x6", "--square", "0.04",
                 "-o", str(cam_toml)]) == 0  # fmt: skip
    assert main(["track", str(arm_scene), "-c", f"{stem}.toml", "-o", str(out), "--quiet"]) == 0
    capsys.readouterr()
    config = load_config(f"{stem}.toml")
    calibrated = load_config_with_root(cam_toml).camera
    config = dataclasses.replace(
        config, camera=dataclasses.replace(calibrated, root_depth=config.camera.root_depth)
    )
    truth = read_poses(f"{stem}.truth.csv").xyz
    from_video = solve(read_tracks(out), config, method=method).poses.xyz
    true_tracks = read_tracks(f"{stem}.true_tracks.csv")
    from_truth = solve(true_tracks, load_config(f"{stem}.toml"), method=method).poses.xyz
    both = np.isfinite(from_video).all(axis=-1).all(axis=1) & np.isfinite(from_truth).all(
        axis=-1
    ).all(axis=1)
    assert both.sum() > 30
    e_video = mpjpe_mm(truth[both], from_video[both])
    e_truth = mpjpe_mm(truth[both], from_truth[both])
    print(f"MPJPE video {e_video:.2f} mm, true tracks {e_truth:.2f} mm")
    assert e_video <= max(1.1 * e_truth, e_truth + 2.0), (e_video, e_truth)


def test_bad_track_table_and_overwrite_are_refused(tmp_path, capsys):
    cfg = tmp_path / "one.toml"
    cfg.write_text('root = "ball"\n[track]\npolarity = "darkish"\n')
    code, _, err = _run(capsys, "track", cfg, "-c", cfg, "-o", tmp_path / "o.csv")
    assert code == 2 and "track.polarity" in err
    cfg.write_text('root = "ball"\n[track]\ngate = "wide"\n')
    code, _, err = _run(capsys, "track", cfg, "-c", cfg, "-o", tmp_path / "o.csv")
    assert code == 2 and "track.gate" in err
    # values out of range were taken as they came (a negative gate lost every marker)
    for table, key in (
        ("gate = -5.0", "track.gate: must be > 0 px, got -5.0"),
        ("min_gate = 50.0", "track.min_gate: must be at most gate (30 px)"),
        ("threshold = 300", "track.threshold: must be between 0 and 255"),
        ("merge_ratio = 0.5", "track.merge_ratio: must be > 1"),
        ("window = -1", "track.window: must be >= 0"),
    ):
        cfg.write_text(f'root = "ball"\n[track]\n{table}\n')
        code, _, err = _run(
            capsys, "track", tmp_path / "v.mp4", "-c", cfg, "-o", tmp_path / "o.csv"
        )
        assert code == 2 and f"{cfg}:{key}" in err, err
    code, _, err = _run(capsys, "track", tmp_path / "v.mp4", "-c", cfg, "-o", cfg)
    assert code == 2 and "refusing to overwrite" in err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--focal", "-1"], "--focal must be a positive number of pixels"),
        (["--radius", "0"], "--radius must be a positive length in metres"),
        (["--blur", "-2"], "--blur must be >= 0"),
        (["--noise", "-2"], "--noise must be >= 0"),
        (["--boards", "-1"], "--boards must be >= 0"),
        (["--fps", "nan"], "--frames and --fps must be positive"),
        (["--boards", "2", "--square", "0"], "--square must be a positive length"),
        # Boards that cannot be placed used to fail after the video and truth were written.
        (["--boards", "2", "--board", "3x80"], "could not place 2 boards"),
    ],
)
def test_synth_refuses_bad_settings_before_writing(tmp_path, capsys, args, message):
    video = tmp_path / "v.avi"
    code, _, err = _run(capsys, "synth", "pendulum", "-o", video, "--frames", "2", *args)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and message in lines[0], lines
    assert list(tmp_path.iterdir()) == []


def test_video_command_outputs_that_are_folders(tmp_path, capsys):
    (tmp_path / "o.csv").mkdir()
    cfg = tmp_path / "one.toml"
    cfg.write_text('root = "ball"\n')
    code, _, err = _run(capsys, "track", tmp_path / "v.mp4", "-c", cfg, "-o", tmp_path / "o.csv")
    assert code == 2 and "o.csv: is a directory" in err
    code, _, err = _run(
        capsys, "synth", "pendulum", "-o", tmp_path / "o.csv" / "v.avi", "--frames", "2"
    )
    assert code == 0, err  # a video inside an existing folder is fine
    code, _, err = _run(capsys, "synth", "pendulum", "-o", tmp_path / "o.csv", "--frames", "2")
    assert code == 2 and "o.csv: is a directory" in err

    code, _, err = _run(
        capsys,
        "track",
        tmp_path / "v.mp4",
        "-c",
        cfg,
        "-o",
        tmp_path / "t.csv",
        "--rrd",
        tmp_path / "t.csv",
    )
    assert code == 2 and "t.csv: given for two outputs" in err


def test_an_undecodable_video_is_one_line_on_the_real_stderr(tmp_path):
    # FFmpeg writes to file descriptor 2 itself ("[mov,mp4,...] moov atom not found", beside
    # posefit's line); a fresh process, since FFmpeg reads its log level once
    import os
    import subprocess
    import sys

    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all" * 50)
    cfg = tmp_path / "one.toml"
    cfg.write_text('root = "ball"\n')
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_FFMPEG_LOGLEVEL"}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1] / "src")
    argv = ["track", str(bad), "-c", str(cfg), "-o", str(tmp_path / "t.csv")]
    proc = subprocess.run(
        [sys.executable, "-m", "posefit", *argv], env=env, capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"posefit: error: {bad}: cannot decode as a video (unknown format or corrupt)"
    ]


def test_a_filmed_pendulum_without_its_pivot_depth_gets_it_from_the_scale_rule(tmp_path, capsys):
    # A user with a calibrated camera who does not know how far the pivot is: the pendulum's
    # widest frame fixes the depth, and the pivot, which keeps its place in the image, keeps
    # it. With the session-8 code the depth followed the swing: 52.9 mm from this video,
    # 1.5 now.
    from posefit.cli import main as posefit_main

    video = tmp_path / "pend.avi"
    assert main(["synth", "pendulum", "-o", str(video), "--frames", "60", "--size", "640x480",
                 "--focal", "600", "--noise", "2"]) == 0  # fmt: skip
    tracks = tmp_path / "pend.tracks.csv"
    assert main(["track", str(video), "-c", str(tmp_path / "pend.toml"), "-o", str(tracks),
                 "--quiet"]) == 0  # fmt: skip
    text = (tmp_path / "pend.toml").read_text()
    true_depth = float(text.split("root_depth = ")[1].split()[0])
    config = tmp_path / "widest.toml"
    config.write_text(
        text.replace(f"root_depth = {text.split('root_depth = ')[1].split()[0]}\n", "")
        + '\n[scale]\nsource = "widest_segment"\nsegment = ["pivot", "bob"]\n'
    )
    out = tmp_path / "pend.posefit.csv"
    capsys.readouterr()
    assert posefit_main(["solve", str(tracks), "-c", str(config), "-o", str(out)]) == 0
    summary = capsys.readouterr().out
    assert "[one depth in every frame (the root keeps its place)]" in summary
    depth = float(summary.split("root depth (m, median)")[1].split()[0])
    assert depth == pytest.approx(true_depth, rel=0.01)
    truth = read_poses(tmp_path / "pend.truth.csv").xyz
    assert mpjpe_mm(truth, read_poses(out).xyz) < 5.0
