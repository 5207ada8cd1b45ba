"""Depth signs over time: plane crossings, hints, joint limits."""

from __future__ import annotations

import dataclasses
import itertools
import json
import re

import numpy as np
import pytest

from posefit.errors import ConfigError
from posefit.model import Hint
from posefit.skeleton import segment_vectors
from posefit.solvers.fit import solve_fit
from posefit.solvers.limits import parse_limits
from scenes import ARM, BODY17, TREE, first_frame_hints, mpjpe, scene, signs_of, skeleton_of


def test_signs_are_tracked_through_image_plane_crossings():
    tracks, config, xyz, _ = scene(TREE, F=300, scale=300.0, noise=0.5, seed=2)
    truth = signs_of(xyz, config.skeleton)
    crossings = int((np.diff(truth, axis=0) != 0).sum())
    assert crossings >= 20  # the scene really crosses the plane, often
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))
    result = solve_fit(tracks, config)
    assert (result.signs != truth).mean() < 0.03
    assert mpjpe(result.poses.xyz, xyz) < 0.02
    report = result.info["signs"]
    assert all(r["decided_by"] == "hint" for r in report.values())
    bys = {run["by"] for r in report.values() for run in r["runs"]}
    assert bys == {"hint", "continuity"}
    json.dumps(result.info)  # the report must be JSON-able


def test_a_hint_forces_the_branch_and_its_mirror():
    tracks, config, xyz, _ = scene(ARM, F=150)
    hints = first_frame_hints(xyz, config.skeleton)
    flipped = tuple(
        Hint(h.frame, h.child, "away" if h.depth == "toward" else "toward") for h in hints
    )
    a = solve_fit(tracks, dataclasses.replace(config, hints=hints))
    b = solve_fit(tracks, dataclasses.replace(config, hints=flipped))
    truth = signs_of(xyz, config.skeleton)
    assert (a.signs == truth).mean() > 0.99
    assert (b.signs == -truth).mean() > 0.99
    mirror = xyz * np.array([1, 1, -1])
    assert mpjpe(b.poses.xyz, mirror) < 1e-3


def test_a_hint_late_in_the_sequence_is_carried_backwards():
    tracks, config, xyz, _ = scene(ARM, F=150)
    late = first_frame_hints(xyz, config.skeleton, frame=120)
    result = solve_fit(tracks, dataclasses.replace(config, hints=late))
    assert (result.signs == signs_of(xyz, config.skeleton)).mean() > 0.99


def test_without_hints_or_limits_the_signs_are_reported_unresolved():
    tracks, config, _xyz, _ = scene(ARM, F=100)
    result = solve_fit(tracks, config)
    assert {r["decided_by"] for r in result.info["signs"].values()} == {"unresolved"}


def hinge_scene(F=160, noise=0.0, tilt=0.3):
    """An arm bending like an elbow: both segments in a plane with normal ``n`` (tilted from
    the camera's X axis), the forearm always bent the same way about ``n``."""
    sk = skeleton_of(ARM)
    t = np.arange(F)
    a = 1.2 * np.sin(0.05 * t) + 1.6  # upper arm swings through the image plane
    bend = 0.9 + 0.5 * np.sin(0.07 * t)  # elbow flexion, always > 0
    c, s = np.cos(tilt), np.sin(tilt)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # about the camera's Y axis
    d1 = np.stack([np.zeros(F), np.cos(a), np.sin(a)], axis=1)
    d2 = np.stack([np.zeros(F), np.cos(a + bend), np.sin(a + bend)], axis=1)
    d = np.stack([d1 @ R.T, d2 @ R.T], axis=1)
    axis = R @ np.array([1.0, 0.0, 0.0])  # (d1 x d2) . axis = sin(bend) > 0
    return (*scene(ARM, F=F, d=d, noise=noise), axis, sk)


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_a_joint_limit_decides_the_signs_without_hints(noise):
    tracks, config, xyz, _, axis, sk = hinge_scene(noise=noise)
    limits = [{"joint": "elbow", "axis": [float(v) for v in axis], "sign": "positive"}]
    config = dataclasses.replace(config, options={"limits": limits})
    result = solve_fit(tracks, config)
    truth = signs_of(xyz, sk)
    # (at 0.5 px one plane passing of the forearm can go wrong: ~5 % of its frames)
    assert (result.signs == truth).mean() > 0.93
    assert {r["decided_by"] for r in result.info["signs"].values()} == {"joint_limit"}
    # the opposite limit picks the mirror image
    limits[0]["sign"] = "negative"
    mirror = solve_fit(tracks, dataclasses.replace(config, options={"limits": limits}))
    assert (mirror.signs == -truth).mean() > 0.93


def test_limits_with_marker_axes_and_errors_naming_the_key():
    sk = skeleton_of(TREE)
    ok = parse_limits(
        [{"joint": "knee_r", "axis": ["hip_l", "hip_r"], "sign": "negative", "weight": 3}], sk
    )
    assert ok[0].name == "knee_r->ankle_r" and ok[0].sign == -1 and ok[0].weight == 3.0
    assert ok[0].cone == 90.0
    cone = parse_limits(
        [{"joint": "knee_r", "axis": ["hip_l", "hip_r"], "sign": "negative", "cone": 45}], sk
    )
    assert cone[0].cone == 45.0
    bad = [
        ({"joint": "pelvis", "axis": [1, 0, 0], "sign": "positive"}, "limits[1].joint"),
        ({"joint": "knee_r", "axis": ["hip_l", "nose"], "sign": "positive"}, "limits[1].axis"),
        ({"joint": "knee_r", "axis": [0, 0, 0], "sign": "positive"}, "limits[1].axis"),
        ({"joint": "knee_r", "axis": [1, 0, 0], "sign": "up"}, "limits[1].sign"),
        ({"joint": "knee_r", "axis": [1, 0, 0], "sign": "positive", "bend": 1}, "limits[1].bend"),
        (
            {"joint": "knee_r", "child": "hip_l", "axis": [1, 0, 0], "sign": "positive"},
            "limits[1].child",
        ),
    ]
    cones = [{"joint": "knee_r", "axis": [1, 0, 0], "sign": "negative", "cone": c} for c in
             (0, 95, "45", True)]  # fmt: skip
    bad += [(item, "limits[1].cone") for item in cones]
    for item, where in bad:
        with pytest.raises(ConfigError, match=re.escape(f"skel.toml:{where}")):
            parse_limits([item], sk, source="skel.toml")


def test_distance_limits_parse_and_errors_name_the_key():
    sk = skeleton_of(TREE)
    ok = parse_limits([{"type": "distance", "between": ["hip_l", "hip_r"], "distance": 0.2}], sk)
    assert ok[0].name == "hip_l<->hip_r" and ok[0].distance == 0.2 and ok[0].weight == 10.0
    bad = [
        ({"type": "distance", "between": ["hip_l"], "distance": 0.2}, "between"),
        ({"type": "distance", "between": ["hip_l", "nose"], "distance": 0.2}, "between"),
        ({"type": "distance", "between": ["hip_l", "hip_l"], "distance": 0.2}, "between"),
        # the ends of one segment: its length already fixes their distance
        ({"type": "distance", "between": ["pelvis", "hip_l"], "distance": 0.1}, "between"),
        ({"type": "distance", "between": ["hip_l", "hip_r"], "distance": -1}, "distance"),
        ({"type": "distance", "between": ["hip_l", "hip_r"]}, "distance"),
        # two 0.12 m segments cannot put their ends 0.3 m apart
        ({"type": "distance", "between": ["hip_l", "hip_r"], "distance": 0.3}, "distance"),
        ({"type": "distance", "between": ["hip_l", "hip_r"], "distance": 0.2, "sign": 1}, "sign"),
        (
            {"type": "distance", "between": ["hip_l", "hip_r"], "distance": 0.2, "weight": 0},
            "weight",
        ),
        ({"type": "elastic", "between": ["hip_l", "hip_r"], "distance": 0.2}, "type"),
    ]
    for item, key in bad:
        with pytest.raises(ConfigError, match=re.escape(f"skel.toml:limits[1].{key}")):
            parse_limits([item], sk, source="skel.toml")


def test_a_distance_ties_a_hip_to_its_clearly_seen_sibling_on_a_real_walk():
    """131_01 from the side (the subject turning at the start): with the plain knee and elbow
    hinges alone, the right hip's plane passing is misjudged and it points the wrong way for
    about 38 frames; the fixed hip distance of configs/body17.toml lets the left hip, seen
    clearly, decide it. (The knees' cones, which tie the hips' line to the legs, decide it
    too.)"""
    from posefit.synthetic import mocap_scene

    clip = _cmu_clip("131_01")
    wrong = {}
    for distances, cones in ((False, False), (True, False), (False, True)):
        sc = mocap_scene(clip, "side_ortho", sigma=1.0, start=300, seed=0, distances=distances)
        limits = [
            {k: v for k, v in x.items() if cones or k != "cone"}
            for x in sc.limits
            if x.get("type") != "perpendicular"  # which tie the hips to the trunk: here too
        ]
        config = sc.config(given=True, hints=sc.truth_hints(0), options={"limits": limits})
        result = solve_fit(sc.tracks, config)
        k = sc.skeleton.markers.index("right_hip") - 1
        v = segment_vectors(sc.skeleton, sc.truth.xyz)[:, k]
        tilted = np.abs(v[:, 2]) > 0.1 * np.linalg.norm(v, axis=-1)
        signs = result.signs[tilted, k] != sc.true_signs()[tilted, k]
        wrong[distances, cones] = int(signs.sum())
    assert wrong[False, False] > 20  # the case this limit is for
    assert wrong[True, False] < 0.25 * wrong[False, False]
    assert wrong[False, True] < 0.25 * wrong[False, False]


def test_crossings_just_before_the_sequence_ends_are_taken():
    # segments crossing the image plane in the last 15 frames and clearly out of it at the
    # end: with the event's context cut by the end, these were judged touches (the flip
    # prior alone, or a spline paying for its window's padding), the last frames mirrored
    tracks, config, xyz, _ = scene(BODY17, F=150, seed=2, scale=200.0, noise=1.0)
    sk = config.skeleton
    v = segment_vectors(sk, xyz)
    z = v[..., 2] / np.linalg.norm(v, axis=-1)
    truth = signs_of(xyz, sk)
    late = [
        k
        for k in range(truth.shape[1])
        if (np.diff(truth[-15:, k]) != 0).any()
        and abs(z[-1, k]) > 0.2
        and (np.diff(truth[-35:-15, k]) == 0).all()
    ]
    assert len(late) == 5  # the scene has such crossings
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, sk))
    result = solve_fit(tracks, config)
    assert [int(result.signs[-1, k]) for k in late] == [int(truth[-1, k]) for k in late]


def test_perpendicular_limits_parse_and_errors_name_the_key():
    from posefit.solvers.limits import Perpendicular

    sk = skeleton_of(TREE)
    item = {"type": "perpendicular", "child": "knee_r", "axis": ["hip_l", "hip_r"]}
    (ok,) = parse_limits([{**item, "tolerance": 15}], sk)
    assert isinstance(ok, Perpendicular) and ok.tolerance == 15.0 and ok.weight == 10.0
    assert ok.seg == sk.segment_of("knee_r")
    bad = [
        ({**item, "tolerance": 0}, "tolerance"),
        ({**item, "tolerance": 90}, "tolerance"),
        ({**item, "tolerance": "15"}, "tolerance"),
        (item, "tolerance"),  # no default: how far a body leans is the user's to say
        ({**item, "tolerance": 15, "child": "pelvis"}, "child"),
        ({**item, "tolerance": 15, "child": "nose"}, "child"),
        ({**item, "tolerance": 15, "child": "hip_l"}, "axis"),  # the axis holds the segment
        ({**item, "tolerance": 15, "axis": [0, 0, 0]}, "axis"),
        ({**item, "tolerance": 15, "sign": "positive"}, "sign"),
        ({**item, "tolerance": 15, "weight": -1}, "weight"),
    ]
    for table, key in bad:
        with pytest.raises(ConfigError, match=re.escape(f"skel.toml:limits[1].{key}")):
            parse_limits([table], sk, source="skel.toml")


def test_a_perpendicular_costs_beyond_its_tolerance_and_breaks_for_a_mirrored_segment():
    """A segment 10 deg from perpendicular to the axis costs nothing at a 15 deg tolerance,
    one 30 deg off costs weight * (sin 30 - sin 15)^2; mirroring the segment in depth where
    segment and axis are both tilted out of the image plane takes it far off."""
    from posefit.solvers.limits import Perpendicular, limit_cost

    sk = skeleton_of(TREE)
    axis = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5)])  # 45 deg out of the image plane
    limit = Perpendicular("p", 0, 15.0, 10.0, axis_vector=tuple(axis))
    across = np.array([1.0, 0.0, 0.0])  # perpendicular to the axis
    toward = np.cross(axis, across)  # perpendicular too, tilted out of the image plane
    d = np.zeros((3, sk.n_markers - 1, 3))
    for f, off in enumerate((10.0, 30.0)):
        r = np.radians(off)
        d[f, 0] = np.cos(r) * across + np.sin(r) * axis
    d[2, 0] = toward
    got = limit_cost(limit, sk, d)
    assert got[0] == 0.0 and got[2] == pytest.approx(0.0, abs=1e-24)
    assert got[1] == pytest.approx(10.0 * (np.sin(np.radians(30)) - np.sin(np.radians(15))) ** 2)
    mirrored = d * np.array([1.0, 1.0, -1.0])
    assert limit_cost(limit, sk, mirrored)[2] == pytest.approx(
        10.0 * (1.0 - np.sin(np.radians(15))) ** 2
    )


def test_the_trunk_perpendicular_decides_the_lower_back_on_a_walk_seen_at_60_degrees():
    """No hints, the CMU walk from 60 deg off side-on: with the hinges and distances alone
    the segment from the pelvis to the lower back has no limit and its reflection is a
    convention (wrong in 105 of its 130 clearly tilted frames); perpendicular to the hips'
    line within 15 deg (configs/body17.toml) ties it to the hips the knees decide."""
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_02"), "side_ortho", sigma=1.0, start=160, seed=0, yaw=60)
    assert any(x.get("type") == "perpendicular" for x in sc.limits)
    k = sc.skeleton.markers.index("spine") - 1
    v = segment_vectors(sc.skeleton, sc.truth.xyz)[:, k]
    tilted = np.abs(v[:, 2]) > 0.1 * np.linalg.norm(v, axis=-1)
    wrong, decided = {}, {}
    for perp in (True, False):
        limits = [dict(x) for x in sc.limits if perp or x.get("type") != "perpendicular"]
        result = solve_fit(sc.tracks, sc.config(given=True, options={"limits": limits}))
        wrong[perp] = int((result.signs[tilted, k] != sc.true_signs()[tilted, k]).sum())
        decided[perp] = result.info["signs"]["pelvis-spine"]["decided_by"]
    assert tilted.sum() > 100
    assert wrong[False] > 0.6 * tilted.sum() and decided[False] == "unresolved"
    assert wrong[True] < 0.3 * tilted.sum() and decided[True] == "perpendicular_limit"


def test_parallel_limits_parse_cost_and_errors_name_the_key():
    from posefit.solvers.limits import Parallel, limit_cost

    sk = skeleton_of(BODY17)
    item = {
        "type": "parallel",
        "axes": [["hip_l", "hip_r"], ["shoulder_l", "shoulder_r"]],
        "tolerance": 45,
    }
    (ok,) = parse_limits([item], sk)
    assert isinstance(ok, Parallel) and ok.tolerance == 45.0 and ok.weight == 10.0
    ix = sk.markers.index
    assert ok.a == (ix("hip_l"), ix("hip_r")) and ok.b == (ix("shoulder_l"), ix("shoulder_r"))
    bad = [
        ({**item, "axes": [["hip_l", "hip_r"]]}, "axes"),
        ({**item, "axes": [["hip_l", "hip_r"], [1, 0, 0]]}, "axes"),
        ({**item, "axes": [["hip_l", "hip_r"], ["shoulder_l", "nose"]]}, "axes"),
        ({**item, "tolerance": 90}, "tolerance"),
        ({**item, "tolerance": None}, "tolerance"),
        ({**item, "child": "shoulder_l"}, "child"),
    ]
    for table, key in bad:
        with pytest.raises(ConfigError, match=re.escape(f"skel.toml:limits[1].{key}")):
            parse_limits([table], sk, source="skel.toml")
    # the shoulders' line 30 deg from the hips' costs nothing, 60 deg off and turned against
    # them cost weight * (cos 45 - cos angle)^2
    d = np.zeros((3, sk.n_markers - 1, 3))
    d[:, :] = [0.0, 1.0, 0.0]
    for f, angle in enumerate((30.0, 60.0, 180.0)):
        r = np.radians(angle)
        for m, side in (("hip_l", -1), ("hip_r", 1)):
            d[f, ix(m) - 1] = [side, 0.0, 0.0]
        for m, side in (("shoulder_l", -1), ("shoulder_r", 1)):
            d[f, ix(m) - 1] = side * np.array([np.cos(r), 0.0, np.sin(r)])
    got = limit_cost(ok, sk, d)
    c45 = np.cos(np.radians(45))
    assert got[0] == 0.0
    assert got[1] == pytest.approx(10.0 * (c45 - 0.5) ** 2)
    assert got[2] == pytest.approx(10.0 * (c45 + 1.0) ** 2)


def test_the_trunk_twist_limit_ties_the_shoulders_to_the_hips_on_a_walk_seen_at_60_degrees():
    """No hints, the CMU walk from 60 deg: with the shoulders' line held within 45 deg of
    the hips' (configs/body17.toml) the shoulders' segments are wrong in 32 frames, without
    it in 49 (131_01 from BVH frame 395, orthographic, 1 px; 24 and 53 before the shoulders'
    distance held the refinement too, session 14)."""
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_01"), "side_ortho", sigma=1.0, start=395, seed=0, yaw=60)
    assert any(x.get("type") == "parallel" for x in sc.limits)
    ks = [sc.skeleton.markers.index(m) - 1 for m in ("left_shoulder", "right_shoulder")]
    wrong = {}
    for parallel in (True, False):
        limits = [dict(x) for x in sc.limits if parallel or x.get("type") != "parallel"]
        result = solve_fit(sc.tracks, sc.config(given=True, options={"limits": limits}))
        wrong[parallel] = int((result.signs[:, ks] != sc.true_signs()[:, ks]).sum())
    assert wrong[False] > 40
    assert wrong[True] < 0.7 * wrong[False]


def test_a_hinge_cone_refuses_a_sideways_bend_the_plain_hinge_allows():
    """Thigh straight down, the shank bent by 40 deg: about the hinge's axis (x), about an
    axis 30 deg from it, and sideways (about the line of sight, z). The plain hinge only
    asks the side of the axis, so the sideways bend (triple product 0) passes it; a 45 deg
    cone refuses that bend at weight * (sin 40 cos 45)^2 and passes the other two."""
    from posefit.solvers.limits import Hinge, hinge_cost

    sk = skeleton_of(TREE)
    s, c = np.sin(np.radians(40)), np.cos(np.radians(40))
    thigh = np.array([0.0, 1.0, 0.0])
    about_x = np.array([0.0, c, s])  # (0, 1, 0) x this = (s, 0, 0)
    tilted = np.array([s * np.sin(np.radians(30)), c, s * np.cos(np.radians(30))])
    sideways = np.array([s, c, 0.0])  # bend normal (0, 0, -s)
    d = np.zeros((3, sk.n_markers - 1, 3))
    d[:, 0] = thigh
    d[:, 1] = [about_x, tilted, sideways]
    plain = Hinge("h", 0, 1, sign=1, weight=10.0, axis_vector=(1.0, 0.0, 0.0))
    cone = dataclasses.replace(plain, cone=45.0)
    np.testing.assert_allclose(hinge_cost(plain, sk, d), 0.0, atol=1e-12)
    got = hinge_cost(cone, sk, d)
    np.testing.assert_allclose(got[:2], 0.0, atol=1e-12)
    assert got[2] == pytest.approx(10.0 * (s * np.cos(np.radians(45))) ** 2)
    # the mirror image (depth reflected) of the good bend breaks both
    mirrored = d * np.array([1.0, 1.0, -1.0])
    assert hinge_cost(plain, sk, mirrored)[0] > 0 and hinge_cost(cone, sk, mirrored)[0] > 0


def test_knee_cones_keep_the_thighs_from_mirroring_on_a_walk_seen_at_60_degrees():
    """The CMU walk from 60 deg off side-on (orthographic, 1 px, frame-0 hints): without the
    knees' cones a swinging thigh is mirrored alone for tens of frames, the knee bent
    sideways (44 mm); with configs/body17.toml's cone = 45 it is not (21 mm)."""
    from posefit.metrics import mpjpe_mm
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_02"), "side_ortho", sigma=1.0, start=300, seed=0, yaw=60)
    assert any(x.get("cone") == 45 for x in sc.limits)
    errors = {}
    for cone in (True, False):
        limits = [{k: v for k, v in x.items() if cone or k != "cone"} for x in sc.limits]
        config = sc.config(given=True, hints=sc.truth_hints(0), options={"limits": limits})
        errors[cone] = mpjpe_mm(sc.truth.xyz, solve_fit(sc.tracks, config).poses.xyz)
    assert errors[True] < 30.0
    assert errors[True] < 0.6 * errors[False]


def test_body17_hinges_resolve_the_reflection_on_a_real_walk():
    """No hints: the knee and elbow limits of configs/body17.toml decide the hips' and
    shoulders' signs (the hinge axes) and halve the error on the CMU walk."""
    from posefit.metrics import mpjpe_mm
    from posefit.synthetic import mocap_scene

    clip = _cmu_clip("131_02")
    errors = {}
    for limits in (False, True):
        sc = mocap_scene(
            clip, "side_ortho", sigma=1.0, start=240, seed=0, limits=limits, distances=False
        )
        result = solve_fit(sc.tracks, sc.config(given=True))
        errors[limits] = mpjpe_mm(sc.truth.xyz, result.poses.xyz)
        decided = {k: v["decided_by"] for k, v in result.info["signs"].items()}
        if limits:
            assert decided["pelvis-left_hip"] == decided["pelvis-right_hip"] == "joint_limit"
            # the legs bend in the image plane side-on: their hinges hold either way, and
            # the warning says so (a tester read "not fixed by [[limits]]" as limits ignored)
            legs = [k for k, v in decided.items() if "knee" in k and v == "unresolved"]
            line = next(w for w in result.warnings if "not fixed by [[hints]]" in w)
            assert legs and "hold on either side here" in line
        else:
            assert set(decided.values()) == {"unresolved"}
    assert errors[True] < 0.5 * errors[False]


def test_a_hint_inside_a_plane_passing_holds_whatever_the_passing_is_judged(monkeypatch):
    """131_01 from the side, from BVH frame 130: the right thigh's frame-0 hint (0.14 L from
    the plane, toward) falls inside a near-plane stretch, and the thigh crosses 4 frames
    later. With every plane passing decided from the truth, the hint must still put the
    thigh on its side: read on the side where the event's spline happened to cross (before
    frame 0), it mirrored the thigh for 110 frames (297 mm at the knee)."""
    import posefit.solvers.branches as branches
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_01"), "side_ortho", sigma=1.0, start=130, seed=1)
    truth = sc.true_signs()
    all_runs = branches.all_runs

    def decided_by_truth(mag, *args, **kwargs):
        out = all_runs(mag, *args, **kwargs)
        for k, runs in enumerate(out):
            sign = [truth[a + int(np.argmax(mag[a : b + 1, k])), k] for a, b in runs.spans]
            for r in range(len(sign) - 1):
                runs.events[r] = [0.0, 1e6] if sign[r] == sign[r + 1] else [1e6, 0.0]
        return out

    monkeypatch.setattr(branches, "all_runs", decided_by_truth)
    result = solve_fit(sc.tracks, sc.config(given=True, hints=sc.truth_hints(0)))
    k = sc.skeleton.markers.index("right_knee") - 1
    v = segment_vectors(sc.skeleton, sc.truth.xyz)[:, k]
    tilted = np.abs(v[:, 2]) > 0.3 * np.linalg.norm(v, axis=-1)
    assert tilted.sum() > 50  # the thigh is clearly out of the plane for most of the window
    assert (result.signs[tilted, k] != truth[tilted, k]).sum() <= 2


def _cmu_clip(name: str):
    """A CMU walk from ../shared/mocap (or $POSEFIT_MOCAP); the test skips without it."""
    import os
    from pathlib import Path

    from posefit.mocap import load_clip

    repo = Path(__file__).resolve().parents[1]
    folder = Path(os.environ.get("POSEFIT_MOCAP", repo.parent / "shared" / "mocap"))
    path = folder / f"scaled_{name}.bvh"
    if not path.exists():
        pytest.skip(f"{path} not present")
    return load_clip(path)


def test_a_sign_a_distance_decides_is_reported_as_such():
    # a rigid pelvis (the hips opposite each other about it): hinting the right hip alone,
    # the hip distance decides the left one, and the report says it was the distance
    from scenes import directions

    d = directions(150, len(TREE), seed=3)
    d[:, 1] = -d[:, 0]
    tracks, config, xyz, _ = scene(TREE, F=150, d=d, noise=0.5)
    sk = config.skeleton
    hints = tuple(h for h in first_frame_hints(xyz, sk) if h.child == "hip_r")
    limits = [{"type": "distance", "between": ["hip_l", "hip_r"], "distance": 0.24}]
    result = solve_fit(tracks, dataclasses.replace(config, hints=hints, options={"limits": limits}))
    decided = {k: v["decided_by"] for k, v in result.info["signs"].items()}
    assert decided["pelvis-hip_r"] == "hint"
    assert decided["pelvis-hip_l"] == "distance_limit"
    k = sk.markers.index("hip_l") - 1
    assert (result.signs[:, k] == signs_of(xyz, sk)[:, k]).mean() > 0.97


def test_a_hint_where_the_segment_lies_in_the_image_plane_is_warned_about():
    from scenes import directions

    d = directions(120, 2, seed=1, in_plane_at_0=True)  # both segments in the plane at 0
    tracks, config, xyz, _ = scene(ARM, F=120, d=d, noise=0.5)
    sk = config.skeleton
    at0 = first_frame_hints(xyz, sk)
    result = solve_fit(tracks, dataclasses.replace(config, hints=at0))
    near = [w for w in result.warnings if "nearly in the image plane" in w]
    assert len(near) == 1  # one line, both segments in it
    assert "frame 0 shoulder-elbow" in near[0] and "frame 0 elbow-wrist" in near[0]
    # the band it is within, the noise's, is named: a tilt of 0.35 "nearly in the plane"
    # read wrong beside the README's 0.25 for "clearly tilted"
    assert near[0].count("within its band of") == 2
    # where the segments are clearly tilted, no such warning
    v = segment_vectors(sk, xyz)
    tilt = np.abs(v[..., 2]) / np.linalg.norm(v, axis=-1)
    f = int(np.argmax(tilt.min(axis=1)))
    assert tilt[f].min() > 0.4
    result = solve_fit(tracks, dataclasses.replace(config, hints=first_frame_hints(xyz, sk, f)))
    assert not any("nearly in the image plane" in w for w in result.warnings)


@pytest.mark.parametrize("speed", [3.0, 4.0])
def test_a_passing_faster_than_the_segment_moves_elsewhere_is_judged_a_crossing(speed):
    # a segment held at 0.6 of its length out of the plane, crossing to -0.6 once within
    # about 2 x speed frames: its acceleration prior, measured on the slow frames, is too
    # stiff for that turn, so both hypotheses misfit and the straighter "touch" won (none
    # of these 5 draws was judged a crossing); solved again with the prior widened by the
    # misfit, every one is
    from posefit.solvers.branches import find_runs

    t = np.arange(120)
    z = 0.6 * np.tanh(-(t - 60) / speed) + 0.03 * np.sin(t / 9)
    for seed in range(5):
        noise = 0.005 * np.random.default_rng(seed).standard_normal(t.size)
        cos = np.sqrt(1 - z**2) + noise  # a 200 px segment's length at about 1 px
        mag = np.sqrt(1 - np.clip(cos, None, 1.0) ** 2)
        runs = find_runs(mag, t, 0.15, cos, np.full(t.size, 1 / 0.005**2), 15)
        assert runs.events.shape == (1, 2)
        keep, flip = runs.events[0]
        assert flip < keep, seed


@pytest.mark.parametrize(
    "hints", [[(57, 1), (63, -1)], [(57, -1), (63, 1)], [(63, -1)], [(57, 1)], [(57, -1)]]
)
def test_hints_inside_a_near_plane_stretch_hold_at_their_frames_and_fix_the_reflection(hints):
    # a segment turning slowly through the image plane at frame 60 (band 0.15: frames
    # 50-70 are near it), hinted inside that stretch only: every hinted frame gets its
    # hinted side, and the rest of the sequence the reflection those hints imply
    from posefit.solvers.branches import chain, find_runs, hinted_events

    t = np.arange(120)
    z = np.clip((60 - t) / 40 * 0.6, -0.6, 0.6)
    truth = np.where(z < 0, -1, 1)
    w = np.full(t.size, 1e4)
    cos = np.sqrt(1 - z**2) + 0.01 * np.random.default_rng(1).standard_normal(t.size)
    mag = np.sqrt(1 - np.clip(cos, None, 1.0) ** 2)
    runs = find_runs(mag, t, 0.15, cos, w, 15)
    assert runs.events.shape[0] == 1 and all(runs.in_band[i] == 0 for i, _ in hints)
    runs.hinted = hinted_events(runs, hints, t, cos, w, mag)
    signs = runs.frame_signs(chain(runs, np.zeros((runs.spans.shape[0], 2))))
    assert all(signs[i] == sign for i, sign in hints)
    # the hints agree with the truth, or with its mirror image
    reflection = hints[0][1] * truth[hints[0][0]]
    assert (signs == reflection * truth).mean() > 0.95


def test_every_hint_holds_at_its_frame_in_the_sign_stage(monkeypatch):
    # hints (true) at random frames, in runs and inside near-plane stretches alike: the
    # sign stage must give each hinted frame its hinted sign
    import posefit.solvers.branches as branches
    import posefit.solvers.fit as fit

    seen = []

    def spy(*args, **kwargs):
        out = branches.choose_branches(*args, **kwargs)
        seen.append([out.signs[i, k] == sign for i, k, sign in args[4]])
        return out

    monkeypatch.setattr(fit, "choose_branches", spy)
    for segs in (ARM, TREE):
        for seed in range(3):
            tracks, config, xyz, _ = scene(segs, F=120, seed=seed, noise=1.0, scale=200.0)
            sk = config.skeleton
            truth = signs_of(xyz, sk)
            rng = np.random.default_rng(seed)
            hints = [
                Hint(int(tracks.frames[f]), seg.child, "toward" if truth[f, k] > 0 else "away")
                for k, seg in enumerate(sk.segments)
                for f in rng.choice(120, size=3, replace=False)
            ]
            solve_fit(tracks, dataclasses.replace(config, hints=tuple(hints)))
    assert sum(len(s) for s in seen) > 30
    assert all(all(s) for s in seen)


@pytest.mark.parametrize("noise", [0.0, 1.0])
def test_a_segment_spinning_through_the_line_of_sight_keeps_its_crossings(noise):
    # one segment turning half a turn a second about the vertical, seen from the side at
    # 30 fps: each half turn it points within 8 degrees of the line of sight for about 3
    # frames (cosines below the splines' |z| clip), next to its clean plane crossings. Those
    # frames could not be fitted at all, both hypotheses took the same huge cost, and every
    # crossing was judged a touch: 196 mm noise-free, 198 mm at 1 px
    F = 150
    ang = np.pi * (np.arange(F) + 0.3) / 30
    d = np.stack([np.cos(ang), np.zeros(F), np.sin(ang)], axis=-1)[:, None, :]
    segs = [("a", "b", 0.38)]
    tracks, config, xyz, _ = scene(segs, F=F, noise=noise, scale=466.7, d=d)
    k = int(np.argmax(np.abs(d[:, 0, 2])))
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton, k))
    result = solve_fit(tracks, config)
    assert mpjpe(result.poses.xyz, xyz) < 0.005 + 0.005 * noise
    clear = np.abs(d[:, 0, 2]) > 0.1
    assert (result.signs[clear] == signs_of(xyz, config.skeleton)[clear]).all()


def test_the_tabled_global_flips_pick_what_trying_every_flip_picks(mocap_dir, monkeypatch):
    # a walk without hints, all of body17's limits: each limit's cost is tabled over the
    # flips of its own segments; the pick must be the one that evaluating every limit on
    # every frame for each of the 2^n flips gives
    import posefit.solvers.branches as branches
    from posefit.mocap import load_clip
    from posefit.synthetic import mocap_scene

    calls = []
    tabled = branches._all_global_flips

    def both(g, free, runs, limits, skeleton, D):
        out = tabled(g, free, runs, limits, skeleton, D)

        def total(gs):
            s = np.stack([runs[k].frame_signs(gs[k]) for k in range(len(gs))], axis=1)
            d = np.where((s > 0)[..., None], D[:, :, 0], D[:, :, 1])
            return sum(float(branches.limit_cost(h, skeleton, d).sum()) for h in limits)

        ref, best = g, total(g)
        for bits in itertools.product((False, True), repeat=len(free)):
            trial = [-x if k in free and bits[free.index(k)] else x for k, x in enumerate(g)]
            if any(bits) and total(trial) < best - 1e-12:
                ref, best = trial, total(trial)
        calls.append(len(free))
        assert all(np.array_equal(a, b) for a, b in zip(out, ref, strict=True))
        return out

    monkeypatch.setattr(branches, "_all_global_flips", both)
    clip = load_clip(mocap_dir / "scaled_131_02.bvh", "body17")
    sc = mocap_scene(clip, "side_ortho", sigma=1.0, start=160, seed=0)
    # without the trunk's perpendiculars: with them 14 segments are free, beyond
    # EXHAUSTIVE_MAX, and the greedy flips run instead
    limits = [dict(x) for x in sc.limits if x.get("type") != "perpendicular"]
    sc_result = solve_fit(sc.tracks, sc.config(given=True, options={"limits": limits}))
    assert calls and max(calls) >= 8 and sc_result.poses.xyz.shape[0] == 150


def test_a_forearm_that_skims_the_plane_and_goes_back_is_not_mirrored():
    # posefit.synthetic.arm_motion seen from the side at 30 fps, 1 px: the forearm passes
    # the image plane, stays within a few degrees of it on the far side and comes back
    # (two crossings in one near-plane stretch, the sign kept). Judged as one crossing
    # or none, the frames before were mirrored (seeds 0 and 5: 67 and 63 mm); the third
    # hypothesis, a visit to the far side, explains it
    from posefit.model import Camera, Config, ScaleSpec, Tracks
    from posefit.synthetic import arm_motion

    world, sk = arm_motion((0.30, 0.25), n_frames=150, fps=30.0, depth=3.0)
    rel = world - world[:, :1]
    dz = rel[:, 1:, 2] - rel[:, sk.parents, 2]
    hints = []
    for k, seg in enumerate(sk.segments):
        f = int(np.argmax(np.abs(dz[:, k])))
        hints.append(Hint(f, seg.child, "toward" if dz[f, k] < 0 else "away"))
    config = Config(sk, Camera(scale=466.6667), ScaleSpec("given"), tuple(hints))
    for seed in (0, 5):
        uv = np.array([960.0, 540.0]) + 466.6667 * world[..., :2]
        uv = uv + np.random.default_rng(seed).normal(0, 1.0, uv.shape)
        tracks = Tracks(sk.markers, np.arange(150), uv, np.ones((150, 3)))
        result = solve_fit(tracks, config)
        assert mpjpe(result.poses.xyz, rel) < 0.015, seed


def test_a_segment_that_never_leaves_the_band_floor_keeps_its_crossings():
    # noise-free, a segment within 0.12 L of the image plane all along, crossing it twice
    # (a shoulder line seen from above): under the band's floor (0.15 L) it had no run, so
    # one sign for the whole sequence, half of it mirrored (31 mm); under a lower band its
    # passings are judged like any other
    F = 150
    t = np.arange(F)
    z = 0.12 * np.sin(2 * np.pi * t / 150 + 0.3)
    phi = 0.4 + 0.5 * np.sin(t / 23)
    r = np.sqrt(1 - z**2)
    d = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)[:, None, :]
    tracks, config, xyz, _ = scene([("a", "b", 0.4)], F=F, scale=466.7, d=d)
    k = int(np.argmax(np.abs(z)))
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton, k))
    result = solve_fit(tracks, config)
    assert mpjpe(result.poses.xyz, xyz) < 0.001
    assert (result.signs == signs_of(xyz, config.skeleton)).all()


def test_runs_the_limits_turn_are_reported_by_the_limit_not_by_continuity():
    """131_02 side-on from frame 0, frame-0 hints on every segment: the knee hinge turns
    runs of the right leg against the chain of plane passings. Those runs used to be
    reported as carried from the hint by "continuity"; they say "joint_limit", and the
    limits did change most of their frames' signs (the same fit without limits)."""
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_02"), "side_ortho", sigma=1.0, start=0, seed=0)
    limits = [dict(x) for x in sc.limits]
    fit = solve_fit(sc.tracks, sc.config(given=True, hints=sc.truth_hints(0),
                                         options={"limits": limits}), refine=False)  # fmt: skip
    bare = solve_fit(sc.tracks, sc.config(given=True, hints=sc.truth_hints(0),
                                          options={"limits": []}), refine=False)  # fmt: skip
    changed = total = 0
    for k, seg in enumerate(sc.skeleton.segments):
        info = fit.info["signs"][f"{seg.parent}-{seg.child}"]
        assert info["decided_by"] == "hint"
        for run in info["runs"]:
            if run["by"] == "joint_limit":
                a, b = run["first"], run["last"] + 1
                changed += int((fit.signs[a:b, k] != bare.signs[a:b, k]).sum())
                total += b - a
    assert total > 100  # right knee and ankle: 138 and 139 frames
    assert changed > 0.6 * total


def test_the_pinhole_passes_solve_again_only_the_segments_whose_evidence_changed(monkeypatch):
    # Each pass reads the segments at their parents' depths from the signs of the pass
    # before; a segment whose evidence did not change keeps its runs from the cache. The
    # result is the one solving every segment in every pass gives, to the last bit.
    from posefit.model import Camera
    from posefit.solvers import branches

    camera = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, root_depth=3.0)
    tracks, config, xyz, _ = scene(BODY17, F=150, noise=1.0, camera=camera)
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))
    solved, passes = [], []
    all_runs, choose = branches.all_runs, branches.choose_branches

    def counting(mag, *args, **kwargs):
        solved.append(mag.shape[1])
        return all_runs(mag, *args, **kwargs)

    def no_cache(*args, **kwargs):
        passes.append(1)
        return choose(*args[:11], None)

    monkeypatch.setattr(branches, "all_runs", counting)
    cached = solve_fit(tracks, config)
    K = len(config.skeleton.segments)
    with_cache = sum(solved)
    solved.clear()
    from posefit.solvers import fit

    monkeypatch.setattr(fit, "choose_branches", no_cache)
    plain = solve_fit(tracks, config)
    assert len(passes) >= 3 and sum(solved) == len(passes) * K
    assert with_cache < 0.8 * sum(solved)
    assert np.array_equal(cached.poses.xyz, plain.poses.xyz, equal_nan=True)
    assert np.array_equal(cached.signs, plain.signs)


def test_a_passing_judged_where_the_segment_is_unseen_is_warned_about_and_asked():
    # An arm seen orthographically; its forearm turns back at 0.37 of its length out of the
    # image plane while the wrist is hidden (frames 44-67): no frame shows whether it turned
    # or crossed, so whatever the fit judges there, it says so and asks for the far side.
    from posefit.config import parse_config
    from posefit.hint_requests import result_hint_requests
    from posefit.model import Tracks

    F, s = 120, 500.0
    t = np.arange(F)
    phi = 0.38 + 0.6 * ((t - 55) / 55.0) ** 2  # forearm's angle out of the plane, rad
    shoulder = np.zeros((F, 3))
    elbow = shoulder + 0.30 * np.array([0.0, 1.0, 0.0])
    wrist = elbow + 0.25 * np.stack([np.cos(phi), 0 * t, -np.sin(phi)], 1)
    xyz = np.stack([shoulder, elbow, wrist], 1)
    uv = xyz[..., :2] * s + 300.0
    uv[44:68, 2] = np.nan
    config = parse_config({
        "root": "shoulder",
        "segments": [{"parent": "shoulder", "child": "elbow", "length": 0.30},
                     {"parent": "elbow", "child": "wrist", "length": 0.25}],
        "camera": {"model": "orthographic", "scale": s},
        "hints": [{"frame": 0, "child": "wrist", "depth": "toward"}],
    })  # fmt: skip
    tracks = Tracks(("shoulder", "elbow", "wrist"), t, uv, np.isfinite(uv[..., 0]).astype(float))
    result = solve_fit(tracks, config)
    unseen = [p for p in result.info["signs"]["elbow-wrist"]["passings"] if p["unseen"] >= 10]
    assert len(unseen) == 1 and 44 <= unseen[0]["frame"] <= 68
    assert any("elbow-wrist: a plane passing at frame" in w for w in result.warnings)
    asked = [r for r in result_hint_requests(result, config) if r.child == "wrist"]
    assert any(r.frame > 67 and r.weak for r in asked)  # the side the frame-0 hint leaves


def test_a_pendulum_filmed_at_15_fps_keeps_both_crossings_of_its_near_side_swing():
    # Swinging in a plane 35 degrees from the image plane, 2 m from the camera: read on its
    # pixel's ray, the bob's near-side half swing stays within the plane band (tilt 0.15),
    # and at 15 fps the stretch's second dip is sampled at 0.08, not near 0: both crossings
    # must be kept (judged as one, the bob was mirrored for half the clip, 125 mm)
    from posefit.camera import project_pinhole
    from posefit.config import parse_config
    from posefit.model import Tracks
    from posefit.video.scenes import pendulum

    skeleton, xyz = pendulum(n_frames=60, fps=15.0)
    cam = {"model": "pinhole", "fx": 1000.0, "fy": 1000.0, "cx": 643.5, "cy": 357.5,
           "root_depth": 2.0}  # fmt: skip
    config = parse_config({
        "root": "pivot",
        "segments": [{"parent": "pivot", "child": "bob", "length": 0.5}],
        "camera": cam,
        "hints": [{"frame": 0, "child": "bob", "depth": "away"}],
    })  # fmt: skip
    uv = project_pinhole(xyz, config.camera)
    tracks = Tracks(skeleton.markers, np.arange(60), uv, np.ones((60, 2)))
    result = solve_fit(tracks, config)
    truth = xyz - xyz[:, :1]
    assert mpjpe(result.poses.xyz, truth) < 0.02


def test_a_passing_counts_the_unseen_frames_at_it_not_all_of_its_band():
    # a side-on pendulum lies in the plane band the whole clip: its passing at frame 75
    # was said to be judged across all 57 unseen frames of the clip (four gaps), not its own 20
    from posefit.solvers.fit import _gap_at

    unseen = np.zeros(200, bool)
    for a, b in ((10, 30), (59, 79), (120, 136), (180, 183)):
        unseen[a:b] = True
    band = np.arange(200)
    assert _gap_at(band, unseen, 75) == 20
    assert _gap_at(band, unseen, 79) == 20  # the frame after the gap: the passing ends it
    assert _gap_at(band, unseen, 100) == 0
    assert _gap_at(np.arange(65, 200), unseen, 70) == 14  # the band's part of the gap


def test_hints_that_bend_the_joints_against_their_hinges_are_warned_about():
    # every frame-0 hint inverted (a user's mistake): 153 mm, the knees bent forward in
    # 46 % of the frames and the elbows backward, nothing said
    from posefit.model import Hint
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_02"), "side_ortho", sigma=1.0, start=240, seed=0)
    truth = sc.truth_hints(0)
    flipped = tuple(
        Hint(h.frame, h.child, "away" if h.depth == "toward" else "toward") for h in truth
    )
    right = solve_fit(sc.tracks, sc.config(given=True, hints=truth))
    assert not any("against their [[limits]] hinges" in w for w in right.warnings)
    wrong = solve_fit(sc.tracks, sc.config(given=True, hints=flipped))
    line = next(w for w in wrong.warnings if "against their [[limits]] hinges" in w)
    assert "elbow" in line and "may state the wrong side" in line


def _turning_walk(seed: int):
    """The whole 131_01 clip (248 frames at 30 fps, the walker turning round near frame 100)
    seen side-on, orthographic, σ 1 px drawn in a tester's marker order (depth first from
    the pelvis), where the body came out mirrored after the turn for seeds 0 and 1."""
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_01"), "side_ortho", n_frames=248)
    order = ["pelvis", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee"]
    order += ["right_ankle", "spine", "thorax", "neck", "head", "left_shoulder"]
    order += ["left_elbow", "left_wrist", "right_shoulder", "right_elbow", "right_wrist"]
    noise = np.random.default_rng(seed).normal(0.0, 1.0, sc.tracks.uv.shape)
    noise = noise[:, [order.index(m) for m in sc.tracks.markers]]
    tracks = dataclasses.replace(sc.tracks, uv=sc.tracks.uv + noise)
    return sc, tracks, sc.config(given=True, hints=sc.truth_hints(0))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_body_mirrored_after_a_turn_is_mirrored_back(seed, monkeypatch):
    from posefit.solvers import branches

    sc, tracks, config = _turning_walk(seed)
    result = solve_fit(tracks, config)
    assert mpjpe(result.poses.xyz, sc.truth.xyz) < 0.06  # 48 and 42 mm
    # without the move: each segment's chain and sweep held the mirrored side (127, 136 mm)
    monkeypatch.setattr(branches, "MIRROR_ROUNDS", 0)
    before = solve_fit(tracks, config)
    assert mpjpe(before.poses.xyz, sc.truth.xyz) > 0.1


def test_a_whole_body_mirror_is_scored_as_a_full_evaluation_scores_it(monkeypatch):
    """The mirror's gain is summed from cached tails and the frames between; it must equal
    events + hints + limits evaluated on every frame before and after."""
    from posefit.solvers import branches

    gains = []
    plain = branches._tail_mirrors

    def checked(g, runs, base_unary, signs_of, rows_cost):
        out = plain(g, runs, base_unary, signs_of, rows_cost)
        every = np.arange(runs[0].owner.size)

        def total(gs):
            own = sum(
                branches._chain_cost(runs[k], gs[k])
                + float(base_unary[k][np.arange(gs[k].size), (gs[k] < 0).astype(int)].sum())
                for k in range(len(gs))
            )
            return own + float(rows_cost(signs_of(gs), every).sum())

        if out is not None:
            gains.append((out[1], total(g) - total(out[0]), total(g)))
        return out

    monkeypatch.setattr(branches, "_tail_mirrors", checked)
    _, tracks, config = _turning_walk(0)
    solve_fit(tracks, config)
    assert gains  # the scene takes a mirror
    for gain, full, before in gains:
        assert gain == pytest.approx(full, rel=1e-9)
        assert gain > 0.1 * before  # 2,704 of 6,977


def _leg(hips_axis: np.ndarray, camera=None):
    """A leg walking (thigh and shank swinging, the knee bending one way) below hips whose
    left-to-right line is ``hips_axis``, a knee hinge against it true in every frame, and
    the hips hinted: (tracks, config)."""
    from posefit.solvers.limits import limit_cost

    F = 150
    t = np.arange(F)
    a = 0.5 * np.sin(2 * np.pi * t / 50)  # thigh swing, rad
    b = a - 0.3 - 0.3 * (1 + np.sin(2 * np.pi * t / 50 + 1.0))  # shank: bent back 0.3-0.9
    side = hips_axis / np.linalg.norm(hips_axis)
    down, fwd = np.array([0.0, 1.0, 0.0]), np.cross(side, [0.0, 1.0, 0.0])
    thigh = np.cos(a)[:, None] * down + np.sin(a)[:, None] * fwd
    shank = np.cos(b)[:, None] * down + np.sin(b)[:, None] * fwd
    d = np.stack([np.tile(-side, (F, 1)), np.tile(side, (F, 1)), thigh, shank], axis=1)
    legs = [("pelvis", "hip_l", 0.12), ("pelvis", "hip_r", 0.12)]
    legs += [("hip_l", "knee_l", 0.4), ("knee_l", "ankle_l", 0.4)]
    tracks, config, xyz, extra = scene(legs, F=F, d=d, noise=0.5, scale=300.0, camera=camera)
    if camera is not None:
        depth = float(np.median(extra["root"][:, 2]))
        config = dataclasses.replace(config, camera=dataclasses.replace(camera, root_depth=depth))
    sk = config.skeleton
    hinge = {"joint": "knee_l", "child": "ankle_l", "axis": ["hip_l", "hip_r"]}
    for sign in ("positive", "negative"):
        (h,) = parse_limits([{**hinge, "sign": sign}], sk)
        if limit_cost(h, sk, d).max() == 0.0:
            break
    hints = tuple(h for h in first_frame_hints(xyz, sk) if h.child.startswith("hip"))
    options = {"limits": [{**hinge, "sign": sign}]}
    return tracks, dataclasses.replace(config, hints=hints, options=options)


def test_a_leg_its_hinge_holds_on_either_side_is_reported_unresolved():
    # seen side-on, the hips' line runs along the line of sight, and the leg mirrored as a
    # block (thigh and shank together) keeps its knee's hinge: its side is the convention's,
    # not the hinge's (a tester's lunge through a pinhole: "joint_limit" on both legs, 87 mm
    # once correct hints elsewhere moved the convention); from the front it is the hinge's
    tracks, config = _leg(np.array([np.sin(0.25), 0.0, np.cos(0.25)]))  # 14 deg off
    result = solve_fit(tracks, config)
    decided = {k: v["decided_by"] for k, v in result.info["signs"].items()}
    assert decided["hip_l-knee_l"] == decided["knee_l-ankle_l"] == "unresolved"
    assert any("not fixed by [[hints]] or [[limits]]" in w for w in result.warnings)
    # seen from the front, the hips' line across the image: the hinge decides the leg
    tracks, config = _leg(np.array([1.0, 0.0, 0.0]))
    decided = {k: v["decided_by"] for k, v in solve_fit(tracks, config).info["signs"].items()}
    assert decided["hip_l-knee_l"] == decided["knee_l-ankle_l"] == "joint_limit"


def test_a_limb_whose_mirror_costs_the_limits_next_to_nothing_is_reported_unresolved():
    # 131_02 side-on from frame 160, no hints: the right arm mirrored as a block (upper arm
    # and forearm together) costs the limits 0.02 (an elbow hinge barely bent the other way),
    # flipping the upper arm alone far more: "joint_limit" before, for a side the limits do
    # not tell; the signs themselves are the same
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_02"), "side_ortho", sigma=1.0, start=160, seed=0)
    result = solve_fit(sc.tracks, sc.config(given=True))
    assert result.info["signs"]["right_shoulder-right_elbow"]["decided_by"] == "unresolved"
    assert result.info["signs"]["left_hip-left_knee"]["decided_by"] == "joint_limit"
    named = [w for w in result.warnings if "not fixed by [[hints]] or [[limits]]" in w]
    assert named and "right_shoulder-right_elbow" in named[0]
    # the margin is in the limits' own weights: ten times them, the same verdicts
    heavy = [{**x, "weight": 100.0} for x in sc.limits]
    result = solve_fit(sc.tracks, sc.config(given=True, options={"limits": heavy}))
    assert result.info["signs"]["right_shoulder-right_elbow"]["decided_by"] == "unresolved"
    assert result.info["signs"]["left_hip-left_knee"]["decided_by"] == "joint_limit"


def test_an_unresolved_limb_through_a_pinhole_takes_its_flatter_reading(monkeypatch):
    """131_02 side-on through a 5 m pinhole from frame 160, no hints: the blocks whose side
    neither hints nor limits decide took the sign stage's convention (59.2 mm); of their
    two readings along the rays, the one nearer the image plane: 42.3 mm."""
    from posefit.solvers import fit
    from posefit.synthetic import mocap_scene

    sc = mocap_scene(_cmu_clip("131_02"), "side", sigma=1.0, start=160, seed=0)
    config = sc.config(given=True)
    assert mpjpe(solve_fit(sc.tracks, config).poses.xyz, sc.truth.xyz) < 0.05
    monkeypatch.setattr(fit, "_flatter_conventions", lambda branches, *rest: branches)
    assert mpjpe(solve_fit(sc.tracks, config).poses.xyz, sc.truth.xyz) > 0.055
