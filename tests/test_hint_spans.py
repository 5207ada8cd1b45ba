"""Hints over a stretch of frames (``frames = [first, last]``): the seed's precondition 2,
the kind of motion known, for the fit as for the closed form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posefit.config import add_hints_file, hints_without_data, parse_config
from posefit.errors import ConfigError
from posefit.hint_requests import result_hint_requests
from posefit.model import Hint
from posefit.solvers.fit import solve_fit
from posefit.solvers.naive import default_signs, solve_naive
from scenes import ARM, TREE, mpjpe, scene, signs_of

DOC = {
    "root": "shoulder",
    "segments": [
        {"parent": "shoulder", "child": "elbow", "length": 0.3},
        {"parent": "elbow", "child": "wrist", "length": 0.25},
    ],
}


def reach(F: int = 240, fps: float = 30.0) -> np.ndarray:
    """(F, 2, 3) unit directions of an arm reaching from hanging in the image plane to
    pointing away from the camera and back, at rest at each end (0.5 Hz): the upper arm
    touches the image plane at frames 0, 60, 120, 180 and never crosses it; the forearm
    stays on the far side."""
    t = np.arange(F) / fps
    s = 0.5 - 0.5 * np.cos(2 * np.pi * 0.5 * t)
    up = s * 1.6
    fore = up + 1.4 * np.sin(np.pi * s) + 0.1
    u = np.stack([0.1 * np.sin(up), np.cos(up), np.sin(up)], -1)
    w = np.stack([-0.2 * np.sin(np.pi * s), np.cos(fore), np.sin(fore)], -1)
    return np.stack([u, w], 1) / np.linalg.norm(np.stack([u, w], 1), axis=-1, keepdims=True)


def test_a_stretch_hint_parses_and_is_checked():
    doc = {**DOC, "hints": [{"frames": [0, 239], "child": "elbow", "depth": "away"}]}
    (h,) = parse_config(doc).hints
    assert (h.frame, h.last, h.end, h.describe()) == (0, 239, 239, "frames 0..239")
    bad = [
        ({"frames": [5, 2], "child": "elbow", "depth": "away"}, "hints[1].frames"),
        ({"frames": [3], "child": "elbow", "depth": "away"}, "hints[1].frames"),
        ({"frames": [0, True], "child": "elbow", "depth": "away"}, "hints[1].frames"),
        ({"frames": [-1, 4], "child": "elbow", "depth": "away"}, "hints[1].frames"),
        ({"frame": 0, "frames": [0, 4], "child": "elbow", "depth": "away"}, "not both"),
    ]
    for hint, said in bad:
        with pytest.raises(ConfigError, match=said.replace("[", r"\[").replace("]", r"\]")):
            parse_config({**DOC, "hints": [hint]})


def test_a_hint_inside_a_stretch_of_the_other_depth_is_refused():
    doc = {
        **DOC,
        "hints": [
            {"frames": [10, 200], "child": "elbow", "depth": "away"},
            {"frame": 4, "child": "elbow", "depth": "toward"},  # before it: fine
            {"frames": [0, 3], "child": "wrist", "depth": "toward"},  # another segment
            {"frame": 120, "child": "elbow", "depth": "toward"},
        ],
    }
    with pytest.raises(ConfigError, match=r"hints\[4\].*contradicts hints\[1\] \(frame 120"):
        parse_config(doc)
    doc["hints"][3] = {"frames": [150, 300], "child": "elbow", "depth": "toward"}
    with pytest.raises(ConfigError, match=r"hints\[4\].*contradicts hints\[1\] \(frame 150"):
        parse_config(doc)
    doc["hints"][3] = {"frames": [50, 60], "child": "elbow", "depth": "away"}  # agrees
    assert len(parse_config(doc).hints) == 4


def test_a_hints_file_contradicting_a_stretch_of_the_config_is_refused(tmp_path):
    config = parse_config(
        {**DOC, "hints": [{"frames": [0, 99], "child": "elbow", "depth": "away"}]}, source="c"
    )
    path = tmp_path / "asked.toml"
    path.write_text('[[hints]]\nframe = 50\nchild = "elbow"\ndepth = "toward"\n')
    with pytest.raises(ConfigError, match=r"contradicts c's hint at frames 0\.\.99"):
        add_hints_file(config, path)
    path.write_text('[[hints]]\nframes = [100, 120]\nchild = "elbow"\ndepth = "toward"\n')
    assert add_hints_file(config, path).hints[-1] == Hint(100, "elbow", "toward", 120)


def test_a_stretch_without_data_is_warned_about_once_a_stretch_with_gaps_not_at_all():
    config = parse_config(
        {
            **DOC,
            "hints": [
                {"frames": [0, 99], "child": "elbow", "depth": "away"},  # gaps: fine
                {"frames": [300, 400], "child": "wrist", "depth": "away"},  # beyond the data
            ],
        }
    )
    frames = np.array([0, 1, 2, 50, 51, 52, 200])
    assert hints_without_data(config, frames) == [
        "hint at frames 300..400 (wrist): none of them a frame with data"
    ]


def test_the_closed_form_reads_a_stretch_as_hints_at_each_of_its_frames():
    config = parse_config(
        {**DOC, "hints": [{"frames": [20, 30], "child": "elbow", "depth": "away"}]}
    )
    per_frame = dataclasses.replace(
        config, hints=tuple(Hint(f, "elbow", "away") for f in range(20, 31))
    )
    frames = np.arange(60)
    assert np.array_equal(default_signs(config, frames), default_signs(per_frame, frames))


@pytest.mark.parametrize("noise", [0.0, 1.0])
def test_an_arm_touching_the_plane_is_exact_with_its_side_stated_over_the_clip(noise):
    # the seed's arm experiment: from hanging in the image plane the arm reaches away from
    # the camera and back, at rest at each touch. Near the plane the image cannot tell a
    # touch from a crossing, and the smoothness prior takes the straight crossing: with a
    # hint at frame 0 the fit mirrors the reaches (about 180 mm noise-free), while the
    # closed form, one sign throughout, is exact. The same statement as a stretch hint
    # gives the fit what the closed form assumes.
    tracks, config, xyz, _ = scene(ARM, F=240, d=reach(), noise=noise, scale=200.0)
    sk = config.skeleton
    truth = signs_of(xyz, sk)
    assert (truth[:, 0] == -1).mean() > 0.9 and (truth[:, 1] == -1).all()  # away, touching
    at0 = tuple(Hint(0, s.child, "away") for s in sk.segments)
    clip = tuple(Hint(0, s.child, "away", 239) for s in sk.segments)
    once = solve_fit(tracks, dataclasses.replace(config, hints=at0))
    stated = solve_fit(tracks, dataclasses.replace(config, hints=clip))
    naive = solve_naive(tracks, dataclasses.replace(config, hints=at0))
    assert mpjpe(once.poses.xyz, xyz) > 0.1  # the failure this exists for
    tol = 0.002 if noise == 0 else 0.015
    assert mpjpe(stated.poses.xyz, xyz) < tol
    assert mpjpe(stated.poses.xyz, xyz) <= mpjpe(naive.poses.xyz, xyz) + 0.001
    # near-plane frames inside a stretch are expected: no warning for them
    assert not any("image plane" in w for w in stated.warnings)
    # and nothing left to ask about the stated segments
    assert not result_hint_requests(stated, dataclasses.replace(config, hints=clip))


def test_hints_at_many_near_plane_frames_are_one_warning_naming_each_segment():
    tracks, config, xyz, _ = scene(ARM, F=240, d=reach(), scale=200.0)
    sk = config.skeleton
    every = tuple(Hint(f, s.child, "away") for s in sk.segments for f in range(240))
    result = solve_fit(tracks, dataclasses.replace(config, hints=every))
    near = [w for w in result.warnings if "nearly in the image plane" in w]
    assert len(near) == 1  # the upper arm's and the forearm's, each naming its frames
    assert near[0].count("frames (0..") == 2 and "shoulder-elbow" in near[0]
    assert mpjpe(result.poses.xyz, xyz) < 0.002


def test_pinhole_hints_that_cannot_choose_are_one_warning_per_segment():
    # test_fit's tree at 3 m, seed 4: at frames 0 and 1 both readings of the neck lie
    # nearer the camera than the pelvis, so hints there are not used; a hint at each of
    # frames 0..11 is one line naming those two frames; a stretch hint over the frames
    # after them, where a hint can choose, says nothing
    from test_fit import _pinhole_scene

    tracks, config, xyz = _pinhole_scene(TREE, 4, 0.0)
    sk = config.skeleton
    k = sk.segment_of("neck")
    truth = signs_of(xyz, sk)[:, k]
    assert (truth[:2] == 1).all() and (truth[2:12] == -1).all()
    others = tuple(h for h in config.hints if h.child != "neck")
    each = tuple(Hint(f, "neck", "toward" if truth[f] > 0 else "away") for f in range(12))
    result = solve_fit(tracks, dataclasses.replace(config, hints=others + each))
    vague = [w for w in result.warnings if "(neck" in w and "cannot choose" in w]
    assert len(vague) == 1 and vague[0].startswith("hints at 2 frames (neck: 0..1)")
    span = (Hint(2, "neck", "away", 11),)
    result = solve_fit(tracks, dataclasses.replace(config, hints=others + span))
    assert not any("(neck" in w for w in result.warnings)


def test_the_passings_report_the_sign_changes_the_frames_show():
    # a hint at frame 0, where the arm hangs in the image plane, holds frame 0 alone: the
    # sequence's opening stretch may cross unpaid, and here it does (the frames after take
    # the other side). The passing there was reported "not crossed" (the runs' signs, the
    # one before the stretch bookkeeping), at the stretch's start, not where the sign changes
    tracks, config, _, _ = scene(ARM, F=240, d=reach(), noise=1.0, scale=200.0)
    sk = config.skeleton
    wrong = tuple(Hint(0, s.child, "toward") for s in sk.segments)
    result = solve_fit(tracks, dataclasses.replace(config, hints=wrong))
    for seg in sk.segments:
        report = result.info["signs"][f"{seg.parent}-{seg.child}"]
        changes = {run["first"] for run in report["runs"][1:]}  # the sign stage's changes
        crossed = [p["frame"] for p in report["passings"] if p["crossed"]]
        assert set(crossed) <= changes  # each crossing is reported where its runs change
        first = report["runs"][0]
        if first["by"] == "hint" and len(report["runs"]) > 1:
            assert first["last"] + 1 in crossed  # the opening stretch's crossing


def test_a_hint_in_the_plane_where_a_scale_rule_put_it_points_at_the_rule():
    # a pendulum seen from above, 25 deg off the vertical at frame 0: segment_in_plane at
    # frame 0 takes the string for lying in the image plane there, so the hint "away" at
    # frame 0 reads as nearly in the plane; the warning must name the rule, not only the
    # hint's frame (an outside tester: "tilt about 0.00", the string 62 deg out of the plane)
    from posefit.model import ScaleSpec

    t = np.arange(120)
    theta = np.radians(25) * np.cos(2 * np.pi * t / 40)
    d = np.stack([np.sin(theta), 0.2 * np.sin(theta), np.cos(theta)], -1)[:, None, :]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    tracks, config, _, _ = scene([("anchor", "bob", 0.5)], F=120, d=d, noise=0.5)
    rule = ScaleSpec("segment_in_plane", segment=("anchor", "bob"), frame=0)
    hint = (Hint(0, "bob", "away"),)
    ruled = solve_fit(tracks, dataclasses.replace(config, scale=rule, hints=hint))
    assert any("the scale is wrong instead" in w for w in ruled.warnings)
    given = solve_fit(tracks, dataclasses.replace(config, hints=hint))
    assert not any("image plane" in w for w in given.warnings)


def test_the_closed_form_warns_of_a_hint_where_the_segment_looks_its_full_length():
    tracks, config, _, _ = scene(ARM, F=240, d=reach(), scale=200.0)
    at0 = solve_naive(tracks, dataclasses.replace(config, hints=(Hint(0, "elbow", "away"),)))
    said = [w for w in at0.warnings if "looks its full length" in w]
    assert len(said) == 1 and said[0].startswith("hint at frame 0 (elbow)")
    at30 = solve_naive(tracks, dataclasses.replace(config, hints=(Hint(30, "elbow", "away"),)))
    assert not any("looks its full length" in w for w in at30.warnings)


def test_passings_the_data_did_not_decide_are_asked_about_either_side():
    # the arm reaching from hanging, no hints: each touch is judged a crossing on a clear
    # margin, but the margin is the prior's; the cosines alone tell the two hypotheses
    # apart by almost nothing there (the report's data_margin), so the runs either side are
    # asked about, and the answers (from the truth, where the arm is clearly tilted) settle
    # the fit (answering the earlier requests left it 90 mm off)
    tracks, config, xyz, _ = scene(ARM, F=240, d=reach(), scale=200.0)
    sk = config.skeleton
    first = solve_fit(tracks, config)
    passings = first.info["signs"]["shoulder-elbow"]["passings"]
    assert passings and all("data_margin" in p for p in passings)
    assert min(p["data_margin"] for p in passings) < 1.5 < min(p["margin"] for p in passings)
    truth = signs_of(xyz, sk)
    v = xyz[:, 1:] - xyz[:, sk.parents]
    tilt = np.abs(v[..., 2]) / np.linalg.norm(v, axis=-1)
    answers = tuple(
        Hint(r.frame, r.child, "toward" if truth[r.frame, sk.segment_of(r.child)] > 0 else "away")
        for r in result_hint_requests(first, config)
        if tilt[r.frame, sk.segment_of(r.child)] >= 0.2
    )
    again = solve_fit(tracks, dataclasses.replace(config, hints=answers))
    assert mpjpe(again.poses.xyz, xyz) < 0.002


def test_hint_messages_say_what_happened_to_the_hint():
    # a hint at a frame the fit leaves empty (the root unseen there) was "no such frame
    # with data" though the frame has rows; a hint where its segment is unseen read
    # "nearly in the image plane (tilt about 0.00)", a filled-in guess's tilt
    from posefit.model import Tracks

    tracks, config, _, _ = scene(ARM, F=60, noise=0.5)
    uv = tracks.uv.copy()
    uv[:3, 0] = np.nan  # the root unseen in frames 0-2
    uv[20:30, 2] = np.nan  # the wrist unseen in frames 20-29
    gappy = Tracks(tracks.markers, tracks.frames, uv, np.isfinite(uv[..., 0]).astype(float))
    hints = (Hint(1, "elbow", "away"), Hint(25, "wrist", "away"), Hint(40, "elbow", "away"))
    result = solve_fit(gappy, dataclasses.replace(config, hints=hints))
    said = " | ".join(result.warnings)
    assert "hint at frame 1 (elbow): left empty (the root, or every marker, unseen)" in said
    assert "no such frame" not in said
    assert "hint at frame 25" not in said


def test_a_boolean_option_of_the_wrong_type_is_explained_in_toml():
    # "expected a value like False": TOML spells it false
    from posefit.config import parse_options
    from posefit.solvers.naive import NaiveOptions

    with pytest.raises(ConfigError, match=r"naive\.clamp.*true or false"):
        parse_options(NaiveOptions, {"clamp": "yes"}, name="naive")


@pytest.mark.parametrize(
    "hint, said",
    [
        ({"child": "elbow", "depth": "away"}, r"hints\[1\]\.frame: missing: give frame, or frames"),
        (
            {"frame": [0, 50], "child": "elbow", "depth": "away"},
            r"for a stretch, frames = \[0, 50\]",
        ),
        ({"frame": 0, "child": "shoulder", "depth": "away"}, r"'shoulder' is the root"),
    ],
)
def test_a_hint_table_mistake_says_what_to_write(hint, said):
    with pytest.raises(ConfigError, match=said):
        parse_config({**DOC, "hints": [hint]})


def test_a_misfit_where_a_hint_states_a_side_names_the_hint():
    # through a pinhole a stretch stating the wrong side of the upper arm misplaces the
    # elbow, and the forearm then looks longer than it can be: the warning blamed only the
    # lengths, scale or depth (a tester's arm from posefit synth, the elbow stated "away"
    # over frames 0-50 where it is 0.3-0.74 L toward the camera)
    from posefit.camera import project_pinhole
    from posefit.model import Camera, Config, ScaleSpec, Tracks
    from posefit.pipeline import solve
    from posefit.video.scenes import arm

    sk, xyz = arm(240)
    cam = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640, cy=360, root_depth=1.6)
    uv = project_pinhole(xyz, cam) + 0.3 * np.random.default_rng(0).standard_normal((240, 3, 2))
    tracks = Tracks(sk.markers, np.arange(240), uv, np.ones((240, 3)))
    assert (xyz[:51, 1, 2] < xyz[:51, 0, 2]).all()  # the elbow nearer: "toward"
    hints = (Hint(0, "elbow", "away", 50), Hint(0, "wrist", "toward"))
    result = solve(tracks, Config(sk, cam, ScaleSpec("given"), hints, {}))
    said = [w for w in result.warnings if "looking longer" in w]
    assert said and "state the wrong side (elbow, frames 0..50)" in said[0]
    right = (Hint(0, "elbow", "toward", 50), Hint(0, "wrist", "toward"))
    result = solve(tracks, Config(sk, cam, ScaleSpec("given"), right, {}))
    assert not any("looking longer" in w for w in result.warnings)
