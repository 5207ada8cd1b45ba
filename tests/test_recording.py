"""The .rrd read back with rerun's own reader: entities, archetype columns, rows, gaps."""

from __future__ import annotations

import dataclasses
import logging
import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

import _vizdata as vd
from posefit.model import Tracks
from posefit.viz.recording import write_recording

# The viewer/CLI that the rerun-sdk wheel installs beside this interpreter.
RERUN = Path(sys.executable).with_name("rerun")
REPO = Path(__file__).resolve().parents[1]


class Entity:
    """Everything logged to one entity path, merged over chunks."""

    def __init__(self):
        self.static: dict[str, list] = {}
        self.rows: dict[str, dict[int, list]] = defaultdict(dict)  # component -> frame -> value
        self.timelines: set[str] = set()


def read(path: Path) -> dict[str, Entity]:
    out: dict[str, Entity] = defaultdict(Entity)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        ent = out[chunk.entity_path]
        ent.timelines.update(chunk.timeline_names)
        comps = [n for n in batch.schema.names if ":" in n]
        if chunk.is_static:
            for n in comps:
                ent.static[n] = batch.column(n).to_pylist()[0]
            continue
        frames = batch.column("frame").to_pylist()
        for n in comps:
            for f, v in zip(frames, batch.column(n).to_pylist(), strict=True):
                ent.rows[n][f] = v
    return dict(out)


def write(tmp_path, camera, **kw):
    cfg = vd.config(camera=camera)
    tracks, xyz, results = vd.both(cfg, **kw)
    path = tmp_path / "out.rrd"
    write_recording(path, tracks, cfg, results)
    return path, cfg, tracks, xyz, results


@pytest.mark.parametrize("camera", [vd.ORTHO, vd.PINHOLE], ids=["orthographic", "pinhole"])
def test_entities_columns_and_rows(tmp_path, camera):
    path, cfg, _tracks, xyz, _results = write(tmp_path, camera, n_frames=30, time=True)
    ents = read(path)
    F, _M = xyz.shape[:2]
    image = "/world/camera/image" if camera.model == "pinhole" else "/image"
    for m in ("optimize", "naive"):
        world = ents[f"/world/{m}"]
        assert len(world.rows["Points3D:positions"]) == F
        assert {"Points3D:keypoint_ids", "Points3D:class_ids"} <= set(world.rows)
        assert world.timelines == {"frame", "time"}
        assert len(ents[f"{image}/{m}"].rows["Points2D:positions"]) == F
        for seg in ("right_shoulder-right_elbow", "right_elbow-right_wrist"):
            assert "Scalars:scalars" in ents[f"/plots/alpha/{m}/{seg}"].rows
        assert "Scalars:scalars" in ents[f"/plots/reprojection_rms/{m}"].rows
        depth = "root_depth" if camera.model == "pinhole" else "scale"
        assert len(ents[f"/plots/{depth}/{m}"].rows["Scalars:scalars"]) == F
    assert len(ents[f"{image}/observed"].rows["Points2D:positions"]) == F
    cos = ents["/plots/cos_failures/naive/right_elbow-right_wrist"].rows["Scalars:scalars"]
    assert [f for f, v in cos.items() if v == [1.0]] == [3, 4, 5]
    assert not any(p.startswith("/plots/cos_failures/optimize") for p in ents)
    assert "/plots/uncertainty/optimize/sigma_Z/right_wrist" in ents
    # The 3D pose as logged is the result (float32 in the file).
    logged = np.array(ents["/world/optimize"].rows["Points3D:positions"][10])
    np.testing.assert_allclose(logged, xyz[10], atol=1e-6)
    labels = ents["/world/naive"].rows["Points3D:labels"]
    assert labels[10] == list(cfg.skeleton.markers) and labels[4] == []
    if camera.model == "pinhole":
        pin = ents[image].static
        K = np.array(pin["Pinhole:image_from_camera"][0]).reshape(3, 3).T  # column-major
        np.testing.assert_allclose(K, camera.matrix)
        assert pin["Pinhole:resolution"][0] == [1920.0, 1080.0]
        moves = ents["/world/camera"].rows["Transform3D:translation"]
        assert len(moves) == F
        # Camera seen from the root: minus the root's camera-frame position (x, y, depth).
        np.testing.assert_allclose(moves[0][0], [-0.1, 0.2, -camera.root_depth], atol=1e-5)
    else:
        stand_in = ents["/world/camera"].static
        assert "orthographic" in stand_in["Arrows3D:labels"][0]
        assert "LineStrips3D:strips" in stand_in


def test_skeleton_connections_declared_once(tmp_path):
    path, _cfg, *_ = write(tmp_path, vd.ORTHO)
    ents = read(path)
    context = ents["/"].static["AnnotationContext:context"][0]
    labels = {c["class_description"]["info"]["label"]: c for c in context}
    assert set(labels) == {"observed", "optimize", "naive"}
    for c in context:
        links = [
            (k["keypoint0"], k["keypoint1"]) for k in c["class_description"]["keypoint_connections"]
        ]
        assert links == [(0, 1), (1, 2)]
    assert not ents["/"].rows  # static only: never re-sent per frame
    assert ents["/world"].static["ViewCoordinates:xyz"]  # RDF: OpenCV axes


def test_failed_frames_are_gaps_not_zeros(tmp_path):
    path, _cfg, _tracks, _xyz, _ = write(tmp_path, vd.ORTHO, n_frames=20, failed=(3, 4, 5))
    ents = read(path)
    naive = ents["/world/naive"].rows["Points3D:positions"]
    assert [f for f, pts in naive.items() if not pts] == [3, 4, 5]
    assert all(len(naive[f]) == 3 for f in (2, 6))
    alpha = ents["/plots/alpha/naive/right_elbow-right_wrist"].rows
    assert set(alpha["Scalars:scalars"]) == set(range(20)) - {3, 4, 5}
    assert set(alpha["Clear:is_recursive"]) == {3}  # the line breaks where the run starts
    assert "Clear:is_recursive" not in ents["/plots/alpha/optimize/right_elbow-right_wrist"].rows


def test_missing_observation_is_a_gap_in_the_image(tmp_path):
    cfg = vd.config()
    tracks, _xyz, results = vd.both(cfg, n_frames=12)
    uv, w = tracks.uv.copy(), tracks.weight.copy()
    uv[7, 2] = np.nan
    w[7, 2] = 0.0
    tracks = Tracks(tracks.markers, tracks.frames, uv, w)
    path = tmp_path / "gap.rrd"
    write_recording(path, tracks, cfg, results)
    observed = read(path)["/image/observed"].rows
    assert observed["Points2D:keypoint_ids"][7] == [0, 1]
    assert observed["Points2D:keypoint_ids"][6] == [0, 1, 2]
    assert "time" not in read(path)["/image/observed"].timelines


def test_real_naive_solve_recorded(tmp_path, seed_dir):
    """The seed's jump with the first-frame scale (formula 1.2): the paper's Fig. 7 failures
    reach the recording as flags, cos α > 1 values and gaps."""
    from posefit import load_config, prepare_tracks, read_tracks
    from posefit.pipeline import solve_prepared

    config = load_config(REPO / "configs" / "tour_jump_fig7.toml")
    tracks = prepare_tracks(read_tracks(seed_dir / "tour_jump_tracks.csv"), config)
    result = solve_prepared(tracks, config, method="naive")
    path = tmp_path / "seed.rrd"
    write_recording(path, tracks, config, {"naive": result})
    ents = read(path)
    seg = "right_elbow-right_wrist"  # the forearm fails in all 20 frames
    assert all(
        v == [1.0]
        for v in ents[f"/plots/cos_failures/naive/{seg}"].rows["Scalars:scalars"].values()
    )
    cos = ents[f"/plots/cos_alpha/naive/{seg}"].rows["Scalars:scalars"]
    assert len(cos) == 20 and min(v[0] for v in cos.values()) > 1.0
    assert "Scalars:scalars" not in ents[f"/plots/alpha/naive/{seg}"].rows
    kp = ents["/world/naive"].rows["Points3D:keypoint_ids"]
    wrist = config.skeleton.index("right_wrist")
    assert len(kp) == 20 and all(wrist not in ids for ids in kp.values())  # never zero-filled


def test_rrd_verify_and_blueprint(tmp_path):
    path, *_ = write(tmp_path, vd.PINHOLE)
    env = {**os.environ, "CI": "1"}  # the rerun CLI sends no usage analytics on CI
    done = subprocess.run(
        [str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, env=env
    )
    assert done.returncode == 0, done.stderr
    assert RrdReader(path).blueprints()


def test_single_method_and_atomic_failure(tmp_path):
    cfg = vd.config()
    tracks, xyz, results = vd.both(cfg, n_frames=10)
    path = tmp_path / "one.rrd"
    write_recording(path, tracks, cfg, {"naive": results["naive"]})
    ents = read(path)
    assert "/world/naive" in ents and "/world/optimize" not in ents
    before = path.read_bytes()
    good = results["optimize"]
    short = dataclasses.replace(good, poses=dataclasses.replace(good.poses, xyz=xyz[:5]))
    with pytest.raises(ValueError, match=r"optimize: poses\.xyz has shape"):
        write_recording(path, tracks, cfg, {"optimize": short})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.rrd"]


def test_spawn_without_display_warns(tmp_path, monkeypatch, caplog):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    cfg = vd.config()
    tracks, _, results = vd.both(cfg, n_frames=8)
    path = tmp_path / "s.rrd"
    with caplog.at_level(logging.WARNING, logger="posefit"):
        write_recording(path, tracks, cfg, results, spawn=True)
    assert path.exists()
    assert f"rerun {path}" in caplog.text


def test_spawn_without_a_path_uses_a_temporary_file(monkeypatch, caplog):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    cfg = vd.config()
    tracks, _, results = vd.both(cfg, n_frames=8)
    with caplog.at_level(logging.WARNING, logger="posefit"):
        write_recording(None, tracks, cfg, results, spawn=True)
    written = Path(caplog.text.split("rerun ")[-1].strip())
    assert written.suffix == ".rrd" and "/world/naive" in read(written)
    written.unlink()
    with pytest.raises(ValueError, match="spawn"):
        write_recording(None, tracks, cfg, results)


def test_hint_requests_are_text_at_their_frames(tmp_path):
    from posefit.hint_requests import hint_requests

    path, cfg, _tracks, _xyz, results = write(tmp_path, vd.ORTHO, n_frames=30)
    requests = hint_requests(results["optimize"].poses, cfg.skeleton, cfg.hints)
    assert requests  # the arm leaves the image plane in this scene
    logged = read(path)["/hints/requests"].rows["TextLog:text"]
    assert sorted(logged) == sorted({r.frame for r in requests})
    for r in requests:
        assert any(f"is {r.child} nearer the camera than {r.parent}?" in t for t in logged[r.frame])
