"""Identity repair: swaps that make segments too long for the image scale are undone."""

from __future__ import annotations

import numpy as np

from posefit.model import Segment
from posefit.skeleton import make_skeleton
from posefit.video.repair import repair_identities

SCALE = 300.0  # px per metre
SKELETON = make_skeleton(
    "pelvis",
    [
        Segment("pelvis", "thorax", 0.5),
        Segment("thorax", "head", 0.25),
        Segment("thorax", "l_sh", 0.18),
        Segment("thorax", "r_sh", 0.18),
        Segment("l_sh", "l_el", 0.3),
        Segment("r_sh", "r_el", 0.3),
    ],
)


def upper_body(F: int = 120) -> np.ndarray:
    """(F, 7, 2) px: a torso seen side-on turning half a circle, so the shoulders pass
    through each other in the image at mid-clip, the arms swinging in opposition."""
    t = np.arange(F)
    idx = {m: i for i, m in enumerate(SKELETON.markers)}
    uv = np.zeros((F, len(idx), 2))
    pelvis = np.stack([400 + 0.5 * t, np.full(F, 500.0)], 1)
    thorax = pelvis - [0, 0.5 * SCALE]
    half = 0.18 * SCALE * np.cos(np.pi * t / (F - 1))  # the shoulders' half width in view
    swing = 0.6 * np.sin(2 * np.pi * t / 40)
    arm = 0.3 * SCALE * np.stack([np.sin(swing), np.cos(swing)], 1)
    uv[:, idx["pelvis"]] = pelvis
    uv[:, idx["thorax"]] = thorax
    uv[:, idx["head"]] = thorax - [0, 0.25 * SCALE]
    uv[:, idx["l_sh"]] = thorax + np.stack([half, 0 * t], 1)
    uv[:, idx["r_sh"]] = thorax - np.stack([half, 0 * t], 1)
    uv[:, idx["l_el"]] = uv[:, idx["l_sh"]] + arm
    uv[:, idx["r_el"]] = uv[:, idx["r_sh"]] + arm * [-1, 1]
    return uv


def test_a_swap_after_the_shoulders_meet_is_undone():
    uv = upper_body()
    a, b = SKELETON.markers.index("l_sh"), SKELETON.markers.index("r_sh")
    tracked = uv.copy()
    tracked[66:, [a, b]] = tracked[66:, [b, a]]  # named the wrong way once they parted
    fixed, swaps = repair_identities(tracked, SKELETON)
    assert np.allclose(fixed, uv)
    assert [(s[0], s[1], s[3]) for s in swaps] == [(a, b, 119)]
    assert 55 <= swaps[0][2] <= 66  # from the end of their meeting


def test_a_labelled_frame_keeps_its_names_and_cuts_the_stretch():
    # The shoulders were named the wrong way once they parted, until a user's label at
    # frame 90 put them right. The stretch from their meeting to the end is half wrong,
    # half right: as a whole no exchange helps it; cut at the labelled frame, the wrong
    # half is exchanged and the labelled names kept.
    uv = upper_body()
    a, b = SKELETON.markers.index("l_sh"), SKELETON.markers.index("r_sh")
    tracked = uv.copy()
    tracked[66:90, [a, b]] = tracked[66:90, [b, a]]
    unpinned, _ = repair_identities(tracked, SKELETON)
    assert not np.allclose(unpinned[66:90], uv[66:90])
    pinned = np.zeros(uv.shape[:2], bool)
    pinned[90, [a, b]] = True
    fixed, swaps = repair_identities(tracked, SKELETON, pinned=pinned)
    assert np.allclose(fixed, uv)
    assert [(s[0], s[1], s[3]) for s in swaps] == [(a, b, 89)]


def test_right_tracks_and_a_third_markers_error_are_left_alone():
    uv = upper_body()
    fixed, swaps = repair_identities(uv, SKELETON)
    assert swaps == [] and np.array_equal(fixed, uv)
    # an elbow on a stray blob far off makes its upper arm too long; no exchange of names
    # between markers that are right mends that, so none is made
    wrong = uv.copy()
    wrong[20:35, SKELETON.markers.index("l_el")] += [150.0, 60.0]
    fixed, swaps = repair_identities(wrong, SKELETON)
    assert swaps == [] and np.array_equal(fixed, wrong, equal_nan=True)


def test_a_gap_is_no_evidence():
    # the right shoulder unseen after the meeting: moving the left one's name onto the gap
    # would hide its segments' excess, not explain it
    uv = upper_body()
    a, b = SKELETON.markers.index("l_sh"), SKELETON.markers.index("r_sh")
    tracked = uv.copy()
    tracked[66:, a] = uv[66:, b]
    tracked[66:, b] = np.nan
    _, swaps = repair_identities(tracked, SKELETON)
    assert all({s[0], s[1]} != {a, b} for s in swaps)


def test_true_tracks_of_a_real_walk_are_never_exchanged(mocap_dir):
    # the bound must hold on real motion from every standard view, top-down included
    # (where most segments are foreshortened and the scale from the others runs low)
    from posefit.mocap import load_clip
    from posefit.synthetic import mocap_scene

    clip = load_clip(mocap_dir / "scaled_131_01.bvh", "body17")
    for view in ("side", "side_ortho", "top"):
        for start in (0, 300):
            sc = mocap_scene(clip, view, sigma=2.0, start=start, seed=1)
            _, swaps = repair_identities(sc.tracks.uv, sc.skeleton)
            assert swaps == [], (view, start)


def test_no_other_segment_no_judgement():
    # a shoulder-elbow-wrist chain: the elbow and wrist touch every segment, so nothing is
    # left to give the image scale, and a long-looking forearm proves nothing
    sk = make_skeleton("s", [Segment("s", "e", 0.3), Segment("e", "w", 0.25)])
    t = np.arange(60.0)
    s_ = np.stack([400 + 0 * t, 300 + 0 * t], 1)
    e = s_ + np.array([0.0, 90.0])
    w = e + np.stack([75 * np.sin(0.1 * t), 0 * t], 1)
    uv = np.stack([s_, e, w], 1)
    uv[30:, [1, 2]] = uv[30:, [2, 1]]
    uv[28:30, 1:] = np.nan  # where they "met"
    fixed, swaps = repair_identities(uv, sk)
    assert swaps == [] and np.array_equal(fixed, uv, equal_nan=True)


def test_long_meetings_are_where_two_markers_ran_together_and_parted():
    from posefit.video.repair import long_meetings

    t = np.arange(60.0)
    a = np.stack([170 + t, 100 + 0 * t], 1)  # within 16 px of b in frames 23-37
    b = np.stack([230 - t, 100 + 0 * t], 1)
    c = np.stack([100 + 0 * t, 400 + 0 * t], 1)  # far from both
    uv = np.stack([a, b, c], 1)
    uv[26:34, :2] = np.nan  # a and b one blob for 8 frames: missing, last seen close
    uv[40:50, 2] = np.nan  # c hidden by itself: no meeting
    assert long_meetings(uv) == [(0, 1, 23, 37)]
    # ran together at the very end and never parted: nothing to doubt afterwards
    assert long_meetings(uv[:30]) == []
    # too short a meeting
    short = np.stack([a, b, c], 1)
    short[:, 1] = np.stack([230 - 7 * t, 100 + 0 * t], 1)  # passing fast: 4 frames close
    assert long_meetings(short) == []
