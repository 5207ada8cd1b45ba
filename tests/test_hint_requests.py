"""Hint requests: the frames the fit asks a user to check, and the hints given back."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from posefit.cli import main
from posefit.config import add_hints_file, load_config
from posefit.errors import ConfigError
from posefit.hint_requests import hint_requests, result_hint_requests
from posefit.io import read_poses, read_tracks, write_poses, write_tracks
from posefit.io.hints import hint_requests_toml
from posefit.model import Config, Hint, Poses, Segment
from posefit.pipeline import solve
from posefit.skeleton import make_skeleton
from scenes import ARM, mpjpe, scene, signs_of


def _tilt(xyz, sk):
    v = xyz[:, 1:] - xyz[:, sk.parents]
    return np.abs(v[..., 2]) / np.linalg.norm(v, axis=-1)


def test_one_request_per_segment_and_stretch_at_its_most_tilted_frame():
    tracks, config, xyz, _ = scene(ARM, F=120)
    sk = config.skeleton
    poses = Poses(sk.markers, tracks.frames, xyz)
    requests = hint_requests(poses, sk, every=60)
    tilt, signs = _tilt(xyz, sk), signs_of(xyz, sk)
    assert len(requests) == 4  # 2 segments x 2 stretches of 60 frames
    for r in requests:
        k = sk.markers.index(r.child) - 1
        a = 0 if r.frame < 60 else 60
        assert r.frame == a + int(np.argmax(tilt[a : a + 60, k]))
        assert r.tilt == pytest.approx(tilt[r.frame, k])
        assert r.depth == ("toward" if signs[r.frame, k] > 0 else "away")
        assert r.parent == sk.segments[k].parent


def test_a_clear_hint_in_the_stretch_is_not_asked_again_an_unclear_one_is():
    tracks, config, xyz, _ = scene(ARM, F=120)
    sk = config.skeleton
    poses = Poses(sk.markers, tracks.frames, xyz)
    tilt = _tilt(xyz, sk)
    first = hint_requests(poses, sk)
    elbow = next(r for r in first if r.child == "elbow")
    near_plane = int(np.argmin(tilt[:, 0]))
    weak = (Hint(near_plane, "elbow", "toward"),)
    assert any(r.child == "elbow" for r in hint_requests(poses, sk, weak))
    clear = (elbow.hint(),)
    assert not any(r.child == "elbow" for r in hint_requests(poses, sk, clear))
    assert any(r.child == "wrist" for r in hint_requests(poses, sk, clear))


def test_a_segment_never_clearly_tilted_is_not_asked():
    F = 60
    d = np.zeros((F, 2, 3))
    d[..., 0] = 1.0  # both segments in the image plane throughout
    tracks, config, xyz, _ = scene(ARM, F=F, d=d)
    sk = config.skeleton
    assert hint_requests(Poses(sk.markers, tracks.frames, xyz), sk) == []


def test_answering_the_requests_settles_a_reflection_nothing_else_decides():
    """No hint and no joint limit: each segment's global reflection is a convention; the
    truth's answers to the fit's requests (a user looking at the video) fix it."""
    tracks, config, xyz, _ = scene(ARM, F=150, seed=3, noise=0.5)
    sk = config.skeleton
    first = solve(tracks, config, method="optimize")
    truth_signs = signs_of(xyz, sk)
    wrong = (first.signs != truth_signs).mean()
    assert wrong > 0.3  # the convention mirrors a segment here: the case to fix
    requests = hint_requests(first.poses, sk)
    answers = tuple(
        Hint(r.frame, r.child, "toward" if truth_signs[r.frame, k] > 0 else "away")
        for r in requests
        for k in [sk.markers.index(r.child) - 1]
    )
    assert any(a.depth != r.depth for a, r in zip(answers, requests, strict=True))
    again = solve(tracks, Config(sk, config.camera, config.scale, answers), method="optimize")
    assert mpjpe(again.poses.xyz, xyz) < 0.02 < mpjpe(first.poses.xyz, xyz)


def test_requests_toml_reads_back_as_the_fit_s_hints(tmp_path):
    tracks, config, xyz, _ = scene(ARM, F=120)
    sk = config.skeleton
    requests = hint_requests(Poses(sk.markers, tracks.frames, xyz), sk, every=60)
    text = hint_requests_toml(requests, "asked.toml")
    assert "--hints asked.toml" in text
    data = tomllib.loads(text)
    assert [(h["frame"], h["child"], h["depth"]) for h in data["hints"]] == [
        (r.frame, r.child, r.depth) for r in requests
    ]


ARM_TOML = """root = "shoulder"
[[segments]]
parent = "shoulder"
child = "elbow"
length = 0.30
[[segments]]
parent = "elbow"
child = "wrist"
length = 0.25
[camera]
scale = 400.0
"""


def _files(tmp_path):
    tracks, config, xyz, _ = scene(ARM, F=150, seed=3, noise=0.5)
    t, c, truth = tmp_path / "t.csv", tmp_path / "arm.toml", tmp_path / "truth.csv"
    write_tracks(t, tracks)
    c.write_text(ARM_TOML)
    write_poses(truth, Poses(config.skeleton.markers, tracks.frames, xyz))
    return t, c, xyz


def test_cli_suggest_then_corrected_hints_settle_the_fit(tmp_path, capsys):
    t, c, xyz = _files(tmp_path)
    ask, out1, out2 = tmp_path / "ask.toml", tmp_path / "o1.csv", tmp_path / "o2.csv"
    assert main(["solve", str(t), "-c", str(c), "-o", str(out1), "--suggest-hints", str(ask)]) == 0
    assert f"solve again with --hints {ask}" in capsys.readouterr().out
    asked = tomllib.loads(ask.read_text())["hints"]
    assert asked
    sk = load_config(c).skeleton
    signs = signs_of(xyz, sk)
    text = ask.read_text()
    for h in asked:  # the user's corrections, from the truth
        k = sk.markers.index(h["child"]) - 1
        truth = "toward" if signs[h["frame"], k] > 0 else "away"
        old = f'frame = {h["frame"]}\nchild = "{h["child"]}"\ndepth = "{h["depth"]}"'
        text = text.replace(old, old.replace(f'"{h["depth"]}"', f'"{truth}"'))
    ask.write_text(text)
    assert main(["solve", str(t), "-c", str(c), "-o", str(out2), "--hints", str(ask)]) == 0
    before, after = read_poses(out1).xyz, read_poses(out2).xyz
    assert mpjpe(after, xyz) < 0.02 < mpjpe(before, xyz)


def test_a_hints_file_adds_to_the_config_and_refuses_contradictions(tmp_path):
    c = tmp_path / "arm.toml"
    c.write_text(ARM_TOML + '[[hints]]\nframe = 3\nchild = "elbow"\ndepth = "toward"\n')
    config = load_config(c)
    h = tmp_path / "h.toml"
    h.write_text('[[hints]]\nframe = 9\nchild = "wrist"\ndepth = "away"\n')
    assert add_hints_file(config, h).hints == (
        Hint(3, "elbow", "toward"),
        Hint(9, "wrist", "away"),
    )
    h.write_text('[[hints]]\nframe = 3\nchild = "elbow"\ndepth = "away"\n')
    with pytest.raises(ConfigError, match=r"h\.toml:hints\[1\]: contradicts .*arm\.toml"):
        add_hints_file(config, h)


BAD_HINT_FILES = {
    "not a hint table": ('root = "shoulder"\n', "h.toml:root: unknown key"),
    "unknown child": ('[[hints]]\nframe = 1\nchild = "knee"\ndepth = "away"\n', "hints[1].child"),
    "bad depth": ('[[hints]]\nframe = 1\nchild = "wrist"\ndepth = "up"\n', "hints[1].depth"),
    "not TOML": ("[[hints]\n", "h.toml: not valid TOML"),
}


@pytest.mark.parametrize("case", BAD_HINT_FILES)
def test_cli_bad_hints_file_is_one_line_naming_it(tmp_path, capsys, case):
    t, c, _ = _files(tmp_path)
    text, expected = BAD_HINT_FILES[case]
    h = tmp_path / "h.toml"
    h.write_text(text)
    out = tmp_path / "o.csv"
    assert main(["solve", str(t), "-c", str(c), "-o", str(out), "--hints", str(h)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err
    assert not out.exists()


def test_cli_two_hints_files_that_contradict_name_each_other(tmp_path, capsys):
    # the second file's clash was blamed on the config, which had no hints at all
    t, c, _ = _files(tmp_path)
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('[[hints]]\nframes = [0, 5]\nchild = "elbow"\ndepth = "toward"\n')
    b.write_text('[[hints]]\nframe = 3\nchild = "elbow"\ndepth = "away"\n')
    args = ["solve", str(t), "-c", str(c), "-o", str(tmp_path / "o.csv")]
    assert main([*args, "--hints", str(a), "--hints", str(b)]) == 2
    err = capsys.readouterr().err.strip()
    assert "b.toml:hints[1]: contradicts" in err and f"{a}'s hint at frames 0..5" in err


def test_cli_suggest_hints_onto_an_input_is_refused(tmp_path, capsys):
    t, c, _ = _files(tmp_path)
    assert main(["solve", str(t), "-c", str(c), "--suggest-hints", str(c)]) == 2
    assert "refusing to overwrite an input file" in capsys.readouterr().err
    assert c.read_text() == ARM_TOML


def test_an_empty_request_list_does_not_say_no_segment_is_tilted():
    # the config's hints at every segment's most tilted frames empty the list too; the file
    # said "no segment is clearly out of the image plane anywhere" of a well-tilted arm
    tracks, config, xyz, _ = scene(ARM, F=60)
    sk = config.skeleton
    tilt = _tilt(xyz, sk)
    hints = tuple(
        Hint(int(tracks.frames[np.argmax(tilt[:, k])]), seg.child, "toward")
        for k, seg in enumerate(sk.segments)
    )
    assert tilt.max() > 0.5
    assert hint_requests(Poses(sk.markers, tracks.frames, xyz), sk, hints) == []
    text = hint_requests_toml([], "asked.toml")
    assert "no segment is clearly out of the image plane" not in text
    assert "already has a hint" in text


def test_cli_suggest_hints_with_nothing_to_ask_says_so(tmp_path, capsys):
    t, c, xyz = _files(tmp_path)
    sk = load_config(c).skeleton
    requests = hint_requests(Poses(sk.markers, np.arange(len(xyz)), xyz), sk)
    hinted = tmp_path / "hinted.toml"
    hinted.write_text(ARM_TOML + hint_requests_toml(requests))
    # answering the fit's own requests (the weak runs' too) until it has none left
    for _ in range(3):
        config = load_config(hinted)
        more = result_hint_requests(solve(read_tracks(t), config), config)
        if not more:
            break
        hinted.write_text(hinted.read_text() + hint_requests_toml(more))
    ask = tmp_path / "ask.toml"
    assert main(["solve", str(t), "-c", str(hinted), "-o", str(tmp_path / "o.csv"),
                 "--suggest-hints", str(ask)]) == 0  # fmt: skip
    assert "no frame to check" in capsys.readouterr().out
    assert "hints" not in tomllib.loads(ask.read_text())


def test_the_fit_s_own_readings_given_back_change_nothing():
    tracks, config, _xyz, _ = scene(ARM, F=150, seed=3, noise=0.5)
    first = solve(tracks, config, method="optimize")
    echoed = tuple(r.hint() for r in hint_requests(first.poses, config.skeleton))
    assert echoed
    again = solve(tracks, Config(config.skeleton, config.camera, config.scale, echoed))
    assert np.array_equal(again.signs, first.signs)
    assert again.poses.xyz == pytest.approx(first.poses.xyz, abs=1e-9)


def _upper_arm_crossing_at_50():
    """An arm whose upper arm is out of the image plane but for crossings at frames 50 and
    100 (150 frames; the forearm in the plane): skeleton and poses."""
    sk = make_skeleton(
        "shoulder", [Segment("shoulder", "elbow", 0.30), Segment("elbow", "wrist", 0.25)]
    )
    F = 150
    t = np.arange(F)
    z = 0.8 * np.sin(2 * np.pi * t / 100)
    xyz = np.zeros((F, 3, 3))
    xyz[:, 1] = np.stack([np.sqrt(1 - z**2), 0 * t, z], 1) * 0.30
    xyz[:, 2] = xyz[:, 1] + [0.25, 0.0, 0.0]
    return sk, Poses(sk.markers, t, xyz)


def test_a_run_carried_across_a_weakly_judged_passing_is_asked_about():
    # one segment tilted in two runs; the fit's report says the second run's sign was
    # carried across a plane passing judged on 0.5 (weak) or 10 (clear): only the weak one
    # gets a request of its own (the per-150-frame one is the first run's most tilted frame)
    sk, poses = _upper_arm_crossing_at_50()
    # exactly flip_cost (3): the data said nothing, the prior alone kept or crossed
    for evidence, asked in ((0.5, True), (3.0, True), (3.01, False), (10.0, False)):
        report = {
            "shoulder-elbow": {"runs": [
                {"first": 0, "last": 49, "by": "hint", "evidence": 0.0},
                {"first": 50, "last": 99, "by": "continuity", "evidence": evidence},
                {"first": 100, "last": 149, "by": "continuity", "evidence": 20.0},
            ]}
        }  # fmt: skip
        out = hint_requests(poses, sk, (Hint(25, "elbow", "away"),), runs=report)
        weak = [r for r in out if r.weak]
        assert [r.frame for r in weak] == ([75] if asked else [])
        assert all(r.depth == "toward" for r in weak)  # z < 0 there: nearer the camera
        assert ("weak evidence" in hint_requests_toml(out)) == asked


def test_either_side_of_a_passing_judged_unseen_is_asked_about_whatever_its_margin():
    # one segment out of the plane but for a passing at frame 50, judged on a clear margin
    # and no crossing (one run, its sign the hint's at frame 25), but where the segment was
    # unseen for 24 frames: the prior alone judged it, so the far side of it is asked about
    sk, poses = _upper_arm_crossing_at_50()
    for unseen, asked in ((24, True), (3, False)):
        report = {
            "shoulder-elbow": {
                "runs": [{"first": 0, "last": 149, "by": "hint", "evidence": 0.0}],
                "passings": [
                    {"frame": 50, "crossed": False, "margin": 10.0, "unseen": unseen},
                    {"frame": 100, "crossed": False, "margin": 20.0, "unseen": 0},
                ],
            }
        }
        out = hint_requests(poses, sk, (Hint(25, "elbow", "away"),), runs=report)
        assert [r.frame for r in out if r.weak] == ([75] if asked else [])


def test_through_a_pinhole_no_request_names_a_frame_where_a_hint_cannot_choose():
    # a forearm swinging through the image plane 0.8 m off the optical axis, 2 m away: near
    # the plane both readings along the wrist's ray lie on the camera's side of the elbow,
    # so a hint there cannot choose (the fit drops it): requests go elsewhere
    from posefit.camera import project_pinhole
    from posefit.config import parse_config
    from posefit.hint_requests import usable_frames
    from posefit.model import Tracks
    from posefit.pipeline import solve
    from posefit.solvers.hints import uninformative_hints

    F = 90
    th = np.radians(np.linspace(-50.0, 20.0, F))
    shoulder = np.tile([0.8, -0.3, 2.0], (F, 1))
    elbow = shoulder + np.array([0.0, 0.3, 0.0])
    wrist = elbow + 0.25 * np.stack([np.cos(th), 0 * th, np.sin(th)], 1)
    xyz = np.stack([shoulder, elbow, wrist], 1)
    cam = {"model": "pinhole", "fx": 1000.0, "fy": 1000.0, "cx": 640.0, "cy": 360.0,
           "root_depth": 2.0}  # fmt: skip
    config = parse_config({
        "root": "shoulder",
        "segments": [{"parent": "shoulder", "child": "elbow", "length": 0.3},
                     {"parent": "elbow", "child": "wrist", "length": 0.25}],
        "camera": cam,
    })  # fmt: skip
    uv = project_pinhole(xyz, config.camera)
    tracks = Tracks(("shoulder", "elbow", "wrist"), np.arange(F), uv, np.ones((F, 3)))
    result = solve(tracks, config)
    usable = usable_frames(result, config)
    plain = hint_requests(result.poses, config.skeleton, runs=result.info.get("signs"))
    assert any(not usable[r.frame, 1] for r in plain if r.child == "wrist")  # it would ask
    points = result.poses.xyz + xyz[:, :1]
    asked = result_hint_requests(result, config)
    assert asked
    for r in asked:
        k = config.skeleton.markers.index(r.child) - 1
        sign = 1 if r.depth == "toward" else -1
        why = uninformative_hints([(r.frame, k, sign)], result.uv_fit, np.ones((F, 3), bool),
                                  points, config.skeleton, config.camera)  # fmt: skip
        assert why == [""]
