"""Identity keeping: crossings, gaps, extra blobs, labels, automatic identities."""

from __future__ import annotations

import numpy as np
import pytest

from posefit.errors import InputError
from posefit.model import Segment, Tracks
from posefit.skeleton import make_skeleton
from posefit.video.detect import Detections
from posefit.video.track import TrackOptions, associate


def _dets(points, area=50.0):
    """Detections from (N, 2) points (NaN rows are not detected), in shuffled order."""
    pts = np.asarray([p for p in points if np.isfinite(p).all()], float).reshape(-1, 2)
    order = np.random.default_rng(len(pts) + int(pts.sum()) % 97).permutation(len(pts))
    pts = pts[order]
    n = len(pts)
    a = np.full(n, area)
    return Detections(pts, a, np.ones(n), np.full(n, 100.0), np.full(n, 0.9))


def _chain(*names, lengths=None):
    lengths = lengths or [1.0] * (len(names) - 1)
    segs = [Segment(a, b, L) for a, b, L in zip(names[:-1], names[1:], lengths, strict=True)]
    return make_skeleton(names[0], segs)


def test_one_marker_config_is_valid_and_follows_the_blob():
    skeleton = make_skeleton("ball", [])
    assert skeleton.markers == ("ball",)
    path = np.stack([np.linspace(10, 200, 40), 50 + 20 * np.sin(np.linspace(0, 6, 40))], 1)
    dets = [_dets([p, (300.0, 300.0)]) for p in path]  # plus a fixed spurious blob
    dets[0] = _dets([path[0]])
    tracks, summary = associate(dets, skeleton)
    assert np.allclose(tracks.uv[:, 0], path)
    assert summary.frames_extra_blobs == 39


def test_crossing_markers_keep_identity_and_merge_is_a_gap():
    # a moves right, b moves left on nearly the same line: they cross at frame 20.
    t = np.arange(41.0)
    a = np.stack([100 + 5 * t, 100 + 0.2 * t], 1)
    b = np.stack([300 - 5 * t, 103 - 0.2 * t], 1)
    skeleton = _chain("a", "b")
    dets = []
    for f in range(41):
        if abs(f - 20) <= 1:  # one merged blob, twice the area, between them
            dets.append(_dets([(a[f] + b[f]) / 2], area=100.0))
        else:
            dets.append(_dets([a[f], b[f]]))
    labels = Tracks(("a", "b"), np.array([0]), np.array([[a[0], b[0]]]), np.ones((1, 2)))
    tracks, summary = associate(dets, skeleton, labels=labels)
    ok = np.isfinite(tracks.uv[..., 0])
    assert not ok[19:22].any()  # merged: missing for both, not a jump
    assert np.allclose(tracks.uv[ok[:, 0], 0], a[ok[:, 0]])
    assert np.allclose(tracks.uv[ok[:, 1], 1], b[ok[:, 1]])
    assert ok[22:].all()
    assert summary.lost == [1, 1] and summary.reacquired == [1, 1]


def test_disappearing_marker_is_a_gap_and_is_found_again():
    t = np.arange(30.0)
    a = np.stack([50 + 3 * t, 80 + 0 * t], 1)
    b = np.stack([50 + 3 * t, 160 + 0 * t], 1)
    dets = [_dets([a[f], b[f]] if not 10 <= f < 18 else [a[f]]) for f in range(30)]
    tracks, summary = associate(dets, _chain("a", "b"))
    seen_b = np.isfinite(tracks.uv[:, 1, 0])
    assert not seen_b[10:18].any() and seen_b[:10].all() and seen_b[18:].all()
    assert np.allclose(tracks.uv[seen_b, 1], b[seen_b])
    assert summary.longest_gap == [0, 8]


def test_labels_start_mid_video_and_track_both_ways():
    t = np.arange(20.0)
    a = np.stack([50 + 2 * t, 50 + t], 1)
    b = np.stack([150 - 2 * t, 60 + t], 1)
    c = np.stack([100 + 0 * t, 150 - t], 1)
    dets = [_dets([a[f], b[f], c[f]]) for f in range(20)]
    skeleton = make_skeleton("a", [Segment("a", "b", 1.0), Segment("a", "c", 1.0)])
    rough = np.array([[b[10] + 3, a[10] - 2, c[10] + 4]])  # approximate, any order of names
    labels = Tracks(("b", "a", "c"), np.array([10]), rough, np.ones((1, 3)))
    tracks, summary = associate(dets, skeleton, labels=labels)
    assert summary.init_frame == 10
    assert np.allclose(tracks.uv, np.stack([a, b, c], 1))


def test_branching_skeleton_without_labels_is_refused():
    skeleton = make_skeleton("a", [Segment("a", "b", 1.0), Segment("a", "c", 1.0)])
    with pytest.raises(InputError, match="--labels"):
        associate([_dets([(1, 1), (5, 5), (9, 1)])], skeleton)


def test_labels_missing_a_marker_are_refused():
    labels = Tracks(("a",), np.array([0]), np.array([[[1.0, 1.0]]]), np.ones((1, 1)))
    with pytest.raises(InputError, match="do not place marker"):
        associate([_dets([(1, 1), (5, 5)])], _chain("a", "b"), labels=labels)


def test_chain_orientation_from_length_ratios():
    # shoulder-elbow 0.30 m, elbow-wrist 0.15 m: the root is the end of the long segment,
    # even though it is the lower end in the image.
    pts = np.array([[100.0, 200.0], [100.0, 110.0], [145.0, 110.0]])
    skeleton = _chain("shoulder", "elbow", "wrist", lengths=[0.30, 0.15])
    tracks, summary = associate([_dets(pts)] * 3, skeleton)
    assert np.allclose(tracks.uv[0], pts)
    assert "length ratios" in summary.init_how


def test_chain_orientation_falls_back_to_the_upper_end():
    pts = np.array([[100.0, 50.0], [100.0, 100.0], [100.0, 150.0]])  # equal image lengths
    skeleton = _chain("top", "mid", "bottom", lengths=[0.2, 0.2])
    tracks, _ = associate([_dets(pts[::-1])], skeleton)
    assert np.allclose(tracks.uv[0], pts)


def test_no_frame_with_the_right_blob_count_is_refused():
    with pytest.raises(InputError, match="exactly 3 blobs"):
        associate([_dets([(1, 1), (5, 5)])] * 3, _chain("a", "b", "c"))


def test_gate_stops_jumps_to_a_far_blob():
    a = np.stack([np.full(10, 50.0), np.full(10, 50.0)], 1)
    dets = [_dets([a[f]]) for f in range(5)] + [_dets([(400.0, 400.0)]) for _ in range(5)]
    tracks, _ = associate(dets, make_skeleton("a", []), TrackOptions(reacquire=100.0))
    assert np.isfinite(tracks.uv[:5, 0, 0]).all() and np.isnan(tracks.uv[5:, 0, 0]).all()


def test_lost_marker_is_not_found_again_far_from_its_parent():
    # b hangs 20 px below a; it vanishes at frame 10, and a stray blob appears where b's
    # gate reaches (b's own last motion pointed that way) but 105 px from a.
    t = np.arange(25.0)
    a = np.stack([100 + 2 * t, 100 + 0 * t], 1)
    b = a + np.array([0.0, 20.0])
    b[5:10, 1] += np.arange(5.0) * 3  # b swinging down before it vanishes
    stray = np.array([130.0, 205.0])
    dets = []
    for f in range(25):
        pts = [a[f], b[f]] if f < 10 else ([a[f], stray] if f >= 13 else [a[f]])
        dets.append(_dets(pts))
    tracks, _ = associate(dets, _chain("a", "b"))
    assert np.isfinite(tracks.uv[:10, 1, 0]).all()
    assert np.isnan(tracks.uv[10:, 1, 0]).all()  # a gap, not a jump to the stray blob


def test_a_second_labelled_frame_mends_a_swap_from_there_on():
    # Two markers alike meet, run together for 5 frames and go back the way they came: the
    # tracker takes them to have passed each other. Labelling a frame after the meeting
    # restarts the identities there (the frames before it keep what the first label gave).
    t = np.arange(60.0)
    x = np.where(t < 30, 5 * t, 300 - 5 * t)  # to the meeting point and back
    a = np.stack([100 + x, 100 + 0 * t], 1)
    b = np.stack([400 - x, 102 + 0 * t], 1)
    dets = []
    for f in range(60):
        if np.linalg.norm(a[f] - b[f]) < 12:
            dets.append(_dets([(a[f] + b[f]) / 2], area=100.0))
        else:
            dets.append(_dets([a[f], b[f]]))
    skeleton = make_skeleton("a", [Segment("a", "b", 1.0)])  # no length cue: a root and one
    once = Tracks(("a", "b"), np.array([0]), np.array([[a[0], b[0]]]), np.ones((1, 2)))
    tracks, _ = associate(dets, skeleton, labels=once)
    assert np.allclose(tracks.uv[45, 0], b[45])  # the swap this is for
    frames = np.array([0, 40])
    twice = Tracks(("a", "b"), frames, np.stack([[a[0], b[0]], [a[40], b[40]]]), np.ones((2, 2)))
    tracks, summary = associate(dets, skeleton, labels=twice)
    assert np.allclose(tracks.uv[40:], np.stack([a, b], 1)[40:])
    assert np.allclose(tracks.uv[:25], np.stack([a, b], 1)[:25])
    assert summary.init_frame == 0 and "again at frame 40" in summary.init_how


def _swap_scene(with_c: bool = True):
    """Two markers alike (a, b) meet, run together for 5 frames and go back the way they
    came, so the tracker takes them to have passed each other; c (a's child) moves on its
    own, far from both."""
    t = np.arange(60.0)
    x = np.where(t < 30, 5 * t, 300 - 5 * t)  # to the meeting point and back
    a = np.stack([100 + x, 100 + 0 * t], 1)
    b = np.stack([400 - x, 102 + 0 * t], 1)
    c = np.stack([250 + 40 * np.sin(t / 9), 300 + 2 * t], 1)
    dets = []
    for f in range(60):
        pair = [(a[f] + b[f]) / 2] if np.linalg.norm(a[f] - b[f]) < 12 else [a[f], b[f]]
        dets.append(_dets(pair + ([c[f]] if with_c else []), area=50.0))
        if len(pair) == 1:  # the merged blob is twice a marker's area
            d = dets[-1]
            d.area[np.argmin(np.linalg.norm(d.xy - pair[0], axis=1))] = 100.0
    skeleton = make_skeleton("a", [Segment("a", "b", 1.0), Segment("a", "c", 1.0)])
    return dets, skeleton, np.stack([a, b, c], 1)


def test_a_labelled_frame_placing_some_markers_mends_their_swap_and_leaves_the_others():
    dets, skeleton, true = _swap_scene()
    once = Tracks(("a", "b", "c"), np.array([0]), true[:1], np.ones((1, 3)))
    before, _ = associate(dets, skeleton, labels=once)
    assert np.allclose(before.uv[45, 0], true[45, 1])  # the swap this is for
    assert np.allclose(before.uv[:, 2], true[:, 2])
    # frame 40 places a and b only (c's cells empty), roughly: within the gate
    uv = np.stack([true[0], true[40] + [3.0, -2.0]])
    uv[1, 2] = np.nan
    twice = Tracks(("a", "b", "c"), np.array([0, 40]), uv, np.ones((2, 3)))
    after, summary = associate(dets, skeleton, labels=twice)
    assert np.allclose(after.uv[40:, :2], true[40:, :2])
    assert np.allclose(after.uv[:25], true[:25])
    assert np.array_equal(after.uv[:, 2], before.uv[:, 2])  # c carried on, untouched
    assert "again at frame 40" in summary.init_how


def test_a_marker_hidden_in_the_first_labelled_frame_starts_where_it_is_placed():
    dets, skeleton, true = _swap_scene()
    for f in range(12):  # c is hidden at first
        keep = np.linalg.norm(dets[f].xy - true[f, 2], axis=1) > 1e-9
        dets[f] = Detections(*(v[keep] for v in vars(dets[f]).values() if v is not None))
    uv = np.stack([true[0], true[15]])
    uv[0, 2] = np.nan  # frame 0 cannot place c; frame 15 places c only
    uv[1, :2] = np.nan
    labels = Tracks(("a", "b", "c"), np.array([0, 15]), uv, np.ones((2, 3)))
    tracks, _ = associate(dets, skeleton, labels=labels)
    assert np.isnan(tracks.uv[:15, 2]).all()
    assert np.allclose(tracks.uv[15:, 2], true[15:, 2])
    assert np.allclose(tracks.uv[:25, :2], true[:25, :2])


def test_a_marker_placed_in_no_labelled_frame_is_refused():
    frames = np.array([0, 5])
    uv = np.array([[[1.0, 1.0], [np.nan, np.nan]], [[1.0, 1.0], [np.nan, np.nan]]])
    labels = Tracks(("a", "b"), frames, uv, np.ones((2, 2)))
    dets = [_dets([(1, 1), (5, 5)])] * 8
    with pytest.raises(InputError, match=r"place marker\(s\) b in no frame"):
        associate(dets, _chain("a", "b"), labels=labels)


def test_one_segment_seen_too_long_does_not_let_a_lost_marker_jump_across_the_body():
    # b, c and d hang off a (30, 30 and 10 px: 100 px per metre). From frame 4 b's track
    # runs out to 80 px from a (a wrong match: another marker's blob); later d
    # is lost and a stray blob appears 40 px from a, within d's gate. Read off the longest
    # segment image, every segment could reach 1.3 x 267 px per metre: d would take it;
    # read off the second longest (of three segments), the stray is out of d's reach.
    t = np.arange(30.0)
    a = np.stack([200 + 0 * t, 200 + 0 * t], 1)
    b = a + np.array([0.0, -30.0])
    b[4:7, 1] -= np.array([15.0, 30.0, 50.0])
    b[7:, 1] -= 50.0
    c = a + np.array([30.0, 0.0])
    swing = np.concatenate([np.zeros(12), 0.3 * np.arange(1, 19)])  # d swings before it vanishes
    d = a + 10.0 * np.stack([np.sin(swing), np.cos(swing)], 1)
    stray = a[0] + np.array([0.0, 40.0])
    dets = [_dets([a[f], b[f], c[f], *([d[f]] if f < 16 else [stray] if f >= 18 else [])])
            for f in range(30)]  # fmt: skip
    skeleton = make_skeleton(
        "a", [Segment("a", "b", 0.3), Segment("a", "c", 0.3), Segment("a", "d", 0.1)]
    )
    labels = Tracks(skeleton.markers, np.array([0]), np.stack([a[:1], b[:1], c[:1], d[:1]], 1),
                    np.ones((1, 4)))  # fmt: skip
    tracks, _ = associate(dets, skeleton, labels=labels)
    assert np.allclose(tracks.uv[:, 1], b)  # b's excursion was followed
    assert np.allclose(tracks.uv[:16, 3], d[:16])
    assert np.isnan(tracks.uv[16:, 3]).all()  # a gap, not a jump to the stray blob


def test_a_blob_much_less_round_than_usual_is_not_an_observation():
    # b's disc runs into a stray disc for frames 10-13 (one elongated blob, its centre 4 px
    # off): the track keeps b moving through them but does not report them.
    t = np.arange(25.0)
    a = np.stack([100 + 2 * t, 100 + 0 * t], 1)
    b = a + np.array([0.0, 30.0])
    dets = []
    for f in range(25):
        pts = np.stack([a[f], b[f] + (4.0 if 10 <= f < 14 else 0.0)])
        rnd = np.array([0.95, 0.5 if 10 <= f < 14 else 0.95])
        dets.append(Detections(pts, np.full(2, 50.0), rnd, np.full(2, 100.0), rnd))
    tracks, _ = associate(dets, _chain("a", "b"), labels=Tracks(
        ("a", "b"), np.array([0]), np.stack([a[:1], b[:1]], 1), np.ones((1, 2))))  # fmt: skip
    assert np.isnan(tracks.uv[10:14, 1]).all()
    assert np.allclose(tracks.uv[:10, 1], b[:10]) and np.allclose(tracks.uv[14:, 1], b[14:])
    assert np.allclose(tracks.uv[:, 0], a)


def _swinging_arm(frames: int = 30):
    """Shoulder fixed, elbow 100 px below it, the wrist circling the elbow 80 px out at
    0.5 rad a frame (40 px a frame, beyond the 30 px gate from the first frame on)."""
    t = np.arange(float(frames))
    shoulder = np.tile([300.0, 100.0], (frames, 1))
    elbow = np.tile([300.0, 200.0], (frames, 1))
    wrist = elbow + 80 * np.stack([np.cos(0.5 * t), np.sin(0.5 * t)], 1)
    skeleton = _chain("shoulder", "elbow", "wrist", lengths=[0.3, 0.25])
    return skeleton, np.stack([shoulder, elbow, wrist], 1)


def test_a_fast_marker_lost_at_the_start_takes_the_one_blob_it_can_be():
    skeleton, pts = _swinging_arm()
    dets = [_dets(p) for p in pts]
    labels = Tracks(skeleton.markers, np.array([0]), pts[:1], np.ones((1, 3)))
    tracks, _ = associate(dets, skeleton, labels=labels)
    seen = np.isfinite(tracks.uv[..., 0])
    assert seen[:, :2].all() and seen[2:, 2].all()  # at most frame 1 missed
    assert np.allclose(tracks.uv[seen[:, 2], 2], pts[seen[:, 2], 2])


def test_a_blob_two_lost_markers_could_be_is_left_unnamed():
    # elbow and wrist both vanish; one blob comes back within the elbow's reach of the
    # shoulder (138 px) but beyond the widest gate from where the elbow was lost, and within
    # the wrist's reach too: either could be it, so neither takes it
    skeleton, pts = _swinging_arm()
    pts[:, 2] = pts[:, 1] + (-60.0, 0.0)  # the wrist held still
    dets = [_dets(p) for p in pts[:10]]
    back = pts[0, 0] + (0.0, -130.0)  # 230 px from the elbow's last place, 238 from the wrist's
    dets += [_dets([pts[f, 0], back]) for f in range(10, 20)]
    labels = Tracks(skeleton.markers, np.array([0]), pts[:1], np.ones((1, 3)))
    tracks, _ = associate(dets, skeleton, labels=labels)
    assert np.isnan(tracks.uv[10:, 1:, 0]).all()


def test_labels_that_match_no_blob_share_a_spot_or_name_unknown_markers_are_warned(caplog):
    skeleton, pts = _swinging_arm(10)
    dets = [_dets(p) for p in pts]
    uv = pts[:1].copy()
    uv[0, 1] = (5000.0, 5000.0)  # off the image: a slip
    uv[0, 2] = uv[0, 0]  # on the shoulder's spot
    labels = Tracks(
        (*skeleton.markers, "knee"), np.array([0]), np.concatenate([uv, [[[1.0, 1.0]]]], 1),
        np.ones((1, 4)),
    )  # fmt: skip
    with caplog.at_level("WARNING", logger="posefit"):
        associate(dets, skeleton, labels=labels)
    assert "not in the config, ignored: knee" in caplog.text
    assert "labels at frame 0: elbow matched no blob within 30 px (5000,5000)" in caplog.text
    assert "put shoulder and wrist on one spot" in caplog.text


def _ball_past_a_spot(frames: int = 150):
    """A ball (area 50 px²) swinging 150 px either side of a dark spot on the wall (45 px²,
    fixed at (200, 100)); where they overlap, one blob of both areas at their mean (the
    real footage's red disc on the path)."""
    t = np.arange(float(frames))
    ball = np.stack([200 + 150 * np.sin(0.12 * t + 0.3), 100 + 3 * np.cos(0.24 * t)], 1)
    spot = np.array([200.0, 100.0])
    dets = []
    for p in ball:
        if np.linalg.norm(p - spot) < 8.0:
            dets.append(_dets([(p + spot) / 2], area=95.0))
        else:
            dets.append(Detections(np.array([p, spot]), np.array([50.0, 45.0]), np.ones(2),
                                   np.full(2, 100.0), np.full(2, 0.9)))  # fmt: skip
    return ball, dets


def test_a_marker_passing_a_blob_that_stays_put_does_not_stop_on_it():
    # the ball took the disc when it lost itself in their merged blob, and kept it for the
    # rest of the video (160 of 250 frames, weight 1, nothing said)
    ball, dets = _ball_past_a_spot()
    tracks, summary = associate(dets, make_skeleton("ball", []))
    uv = tracks.uv[:, 0]
    seen = np.isfinite(uv[:, 0])
    assert seen.mean() > 0.85
    assert np.abs(uv[seen] - ball[seen]).max() < 1e-6  # never on the spot, never merged
    assert len(summary.background) == 1
    x, y, share = summary.background[0]
    assert abs(x - 200) < 1 and abs(y - 100) < 1 and share > 0.8
    assert any("stay put" in line for line in summary.lines())


def test_a_marker_that_stays_put_is_no_background():
    # a pendulum's pivot marker sits on one spot throughout: it keeps its blob
    t = np.arange(60.0)
    bob = np.stack([300 + 80 * np.sin(0.2 * t), 300 + 10 * np.cos(0.4 * t)], 1)
    pivot = np.tile([300.0, 100.0], (60, 1))
    dets = [_dets([a, b]) for a, b in zip(pivot, bob, strict=True)]
    skeleton = _chain("pivot", "bob", lengths=[1.0])
    labels = Tracks(skeleton.markers, np.array([0]), np.stack([pivot[:1], bob[:1]], 1),
                    np.ones((1, 2)))  # fmt: skip
    tracks, summary = associate(dets, skeleton, labels=labels)
    assert np.allclose(tracks.uv[:, 0], pivot) and np.allclose(tracks.uv[:, 1], bob)
    assert summary.background == []


def test_a_root_moving_beyond_its_gate_from_the_first_frame_takes_the_one_blob_its_size():
    # a ball at 15 fps moving 38 px a frame from frame 0, its velocity unknown, the gate 30
    # px: lost for 33 frames though its blob was the only one of its size (a speck beside)
    t = np.arange(40.0)
    ball = np.stack([100 + 38 * t, 200 + 0 * t], 1)
    dets = []
    for p in ball:
        d = _dets([p])
        speck = Detections(np.array([[50.0, 50.0]]), np.array([6.0]), np.ones(1),
                           np.full(1, 100.0), np.full(1, 0.5))  # fmt: skip
        dets.append(Detections(np.concatenate([d.xy, speck.xy]),
                               np.concatenate([d.area, speck.area]),
                               np.ones(2), np.full(2, 100.0), np.full(2, 0.9)))  # fmt: skip
    dets[0] = _dets([ball[0]])
    tracks, _ = associate(dets, make_skeleton("ball", []))
    assert np.allclose(tracks.uv[:, 0], ball)


def test_a_place_one_marker_rested_on_is_not_barred_to_another():
    # the elbow rests at P for 60 frames, moves off, and the wrist then rests at P: the
    # wrist had been counted "seen elsewhere while P had a blob" (the elbow's) and was
    # refused P for its last 100 frames, P reported as background
    shoulder = np.array([300.0, 300.0])

    def on(c, ang):
        return c + 100 * np.array([np.cos(ang), np.sin(ang)])

    P, E2 = on(shoulder, 0.0), on(shoulder, np.pi / 3)
    elbow, wrist = [], []
    for f in range(60):
        elbow.append(P)
        wrist.append(on(P, 1.0 + 0.8 * np.sin(0.2 * f)))
    a0, target = 1.0 + 0.8 * np.sin(0.2 * 59), np.arctan2(*(P - E2)[::-1])
    for j in range(20):
        s = (j + 1) / 20
        e = on(shoulder, s * np.pi / 3)
        elbow.append(e)
        wrist.append(on(e, (1 - s) * a0 + s * target))
    for f in range(100):
        elbow.append(E2)
        wrist.append(P + 0.2 * np.array([np.sin(f), np.cos(f)]))
    elbow, wrist = np.array(elbow), np.array(wrist)
    dets = [_dets([shoulder, e, w]) for e, w in zip(elbow, wrist, strict=True)]
    sk = _chain("shoulder", "elbow", "wrist", lengths=[0.3, 0.3])
    labels = Tracks(sk.markers, np.array([0]), np.stack([shoulder[None], elbow[:1], wrist[:1]], 1),
                    np.ones((1, 3)))  # fmt: skip
    tracks, summary = associate(dets, sk, labels=labels)
    seen = np.isfinite(tracks.uv[:, 2, 0])
    assert seen[80:].sum() >= 98  # as before the spots (one frame lost on the way in)
    assert np.allclose(tracks.uv[seen, 2], wrist[seen], atol=1e-6)
    assert summary.background == []


def test_a_root_gone_from_view_does_not_jump_to_a_blob_of_its_size_across_the_image():
    # its velocity unknown, the root takes the one free blob of its size only within a lost
    # marker's widest gate (reacquire) of where it was
    t = np.arange(12.0)
    ball = np.stack([100 + 38 * t, 200 + 0 * t], 1)
    dets = [_dets([ball[0]])] + [_dets([(900.0, 600.0)]) for _ in t[1:]]  # it left at once
    tracks, _ = associate(dets, make_skeleton("ball", []))
    assert np.isnan(tracks.uv[1:, 0, 0]).all()
