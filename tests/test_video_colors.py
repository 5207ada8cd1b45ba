"""Markers told apart by colour ([track.colors], posefit.video.colors)."""

from __future__ import annotations

import numpy as np
import pytest

from posefit.config import parse_config
from posefit.errors import ConfigError, InputError
from posefit.model import Camera, Segment, Tracks
from posefit.skeleton import make_skeleton
from posefit.video.colors import blob_classes, marker_classes, parse_colors
from posefit.video.detect import Detections, detect_markers
from posefit.video.render import render_markers
from posefit.video.repair import repair_identities
from posefit.video.track import TrackOptions, associate, track_options

RED, BLUE, BLACK = (40, 40, 220), (220, 60, 30), (30, 30, 30)  # BGR
SKELETON = make_skeleton("a", [Segment("a", "b", 0.3), Segment("a", "c", 0.3)])


def _config(track: dict) -> dict:
    segments = [{"parent": "a", "child": "b", "length": 0.3}]
    return {"root": "a", "segments": segments, "track": track}


def test_colours_are_read_by_name_or_hex_and_bad_ones_named():
    config = parse_config(_config({"colors": {"a": "black", "b": "#dc1e1e"}, "gate": 20.0}))
    opts = track_options(config)
    assert opts.colors == ((0, 0, 0), (30, 30, 220)) and opts.gate == 20.0
    assert track_options(parse_config(_config({}))).colors == ()
    for table, where in (
        ({"colors": {"z": "red"}}, "track.colors.z"),
        ({"colors": {"b": "redish"}}, "track.colors.b"),
        ({"colors": {"b": "#12345"}}, "track.colors.b"),
        ({"colors": "red"}, "track.colors"),
        ({"color_tolerance": 0.0}, "track.color_tolerance"),
    ):
        with pytest.raises(ConfigError, match=where.replace(".", r"\.")):
            track_options(parse_config(_config(table)))
    assert (parse_colors(None, ("a", "b")) == -1).all()


def test_a_blob_is_of_the_nearest_colour_or_of_none():
    cls, palette = marker_classes(np.array([BLACK, RED, BLUE, RED, (-1, -1, -1)]))
    assert cls[1] == cls[3] and len({cls[0], cls[1], cls[2]}) == 3 and cls[4] == -1
    seen = np.array([(50, 60, 200), (200, 80, 50), (190, 190, 190)], float)
    got = blob_classes(seen, palette, 60.0)
    assert got[0] == cls[1] and got[1] == cls[2]
    assert got[2] == -1  # grey: far from every colour
    # the real red ball of ../shared/realvideo, dark in its shade: red by its hue
    assert got[0] == blob_classes(np.array([(5.0, 2.0, 98.0)]), palette, 30.0)[0]
    # red and orange (hue 36 and 62 degrees): a blob at 49 is of neither
    cls, palette = marker_classes(np.array([(30, 30, 220), (20, 130, 240)]))
    assert blob_classes(np.array([(25.0, 90.0, 230.0)]), palette, 60.0)[0] == -1
    assert blob_classes(np.array([(25.0, 60.0, 228.0)]), palette, 60.0)[0] == cls[0]


def _two_markers_jump(colors: tuple) -> np.ndarray:
    """b (red) and c (blue) 20 px apart; in frame 1 each blob lands nearer the other's
    spot. Returns b's tracked x in frame 1."""
    xy0 = [(300.0, 100.0), (290.0, 200.0), (310.0, 200.0)]
    xy1 = [(300.0, 100.0), (306.0, 200.0), (294.0, 200.0)]  # red at 306, blue at 294
    cols = np.array([BLACK, RED, BLUE], float)
    dets = [
        Detections(
            np.array(xy),
            np.full(3, 30.0),
            np.ones(3),
            np.full(3, 100.0),
            np.ones(3),
            np.tile([2.4, 0.0, 2.4], (3, 1)),
            cols,
        )
        for xy in (xy0, xy1)
    ]
    labels = Tracks(SKELETON.markers, np.array([0]), np.array([xy0]), np.ones((1, 3)))
    opts = TrackOptions(colors=colors, lookahead=0, window=0, repair=False)
    tracks, _ = associate(dets, SKELETON, opts, labels)
    return tracks.uv[1, SKELETON.markers.index("b"), 0]


def test_a_marker_takes_only_blobs_of_its_colour():
    assert _two_markers_jump(()) == pytest.approx(294.0)  # alike: the nearer blob, blue
    assert _two_markers_jump((BLACK, RED, BLUE)) == pytest.approx(306.0)


def test_the_repair_never_exchanges_markers_of_different_colours():
    # b and c meet at frame 10 and are named the wrong way after it: b's segment is then
    # twice too long. Alike, the repair exchanges them back; told apart by colour (here:
    # their names are right by construction of the blobs), it leaves them.
    sk = make_skeleton(
        "p", [Segment("p", "q", 0.5), Segment("q", "b", 0.3), Segment("q", "c", 0.6)]
    )
    F, s = 40, 300.0
    uv = np.zeros((F, 4, 2))
    uv[:, 0] = (400.0, 100.0)
    uv[:, 1] = (400.0, 100.0 + 0.5 * s)
    t = np.abs(np.arange(F) - 10.0)
    uv[:, 2] = uv[:, 1] + np.stack([0.3 * s * np.minimum(t / 10, 1), 0 * t], 1)
    uv[:, 3] = uv[:, 1] + np.stack([-0.6 * s * np.minimum(t / 10, 1), 0 * t], 1)
    wrong = uv.copy()
    wrong[11:, [2, 3]] = wrong[11:, [3, 2]]
    fixed, swaps = repair_identities(wrong, sk)
    assert swaps and np.allclose(fixed, uv)
    kept, none = repair_identities(wrong, sk, classes=np.array([-1, -1, 0, 1]))
    assert not none and np.array_equal(kept, wrong, equal_nan=True)


def test_coloured_discs_are_rendered_and_their_colours_kept_by_the_detector():
    cam = Camera("pinhole", fx=500.0, fy=500.0, cx=160.0, cy=120.0)
    pts = np.array([[[-0.1, 0.0, 2.0], [0.1, 0.0, 2.0]]])
    [frame] = render_markers(pts, cam, (320, 240), 0.02, colors=np.array([RED, BLUE]))
    assert frame.shape == (240, 320, 3)
    gray = frame.mean(axis=2).astype(np.uint8)
    d = detect_markers(gray, None, None, frame)
    assert len(d) == 2 and d.color is not None
    order = np.argsort(d.xy[:, 0])
    assert np.allclose(d.color[order], [RED, BLUE], atol=12)
    assert detect_markers(gray).color is None


def test_posefit_track_reads_a_colour_video_with_the_configs_colours(tmp_path, capsys):
    # The jump of _two_markers_jump rendered and tracked by the command: with [track.colors]
    # the red marker follows the red disc, without them the nearer (blue) one.
    from posefit.video.commands import main
    from posefit.video.render import write_video

    cam = Camera("pinhole", fx=500.0, fy=500.0, cx=320.0, cy=240.0)
    z = 2.0
    spots = [
        [(300.0, 100.0), (290.0, 200.0), (310.0, 200.0)],
        [(300.0, 100.0), (306.0, 200.0), (294.0, 200.0)],
        [(300.0, 100.0), (306.0, 200.0), (294.0, 200.0)],
    ]
    uv = np.array(spots)
    pts = np.concatenate([(uv - [cam.cx, cam.cy]) * z / cam.fx, np.full((3, 3, 1), z)], axis=-1)
    video = tmp_path / "jump.avi"
    colors = np.array([BLACK, RED, BLUE])
    write_video(video, render_markers(pts, cam, (640, 480), 0.012, colors=colors), 30.0)
    labels = tmp_path / "labels.csv"
    labels.write_text("frame,marker,x,y\n" + "".join(
        f"0,{m},{x},{y}\n" for m, (x, y) in zip("abc", spots[0], strict=True)
    ))  # fmt: skip
    base = (
        'root = "a"\n[[segments]]\nparent = "a"\nchild = "b"\nlength = 0.3\n'
        '[[segments]]\nparent = "a"\nchild = "c"\nlength = 0.3\n'
        "[track]\nlookahead = 0\nwindow = 0\nrepair = false\n"
    )
    got = {}
    for name, extra in (
        ("grey", ""),
        ("colours", '[track.colors]\na = "black"\nb = "red"\nc = "blue"\n'),
    ):
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(base + extra)
        out = tmp_path / f"{name}.csv"
        rrd = tmp_path / f"{name}.rrd"
        assert main(["track", str(video), "-c", str(cfg), "-o", str(out), "--labels",
                     str(labels), "--rrd", str(rrd)]) == 0  # fmt: skip
        assert rrd.stat().st_size > 1000  # the frames in colour with colours set
        from posefit.io import read_tracks

        tracks = read_tracks(out)
        got[name] = tracks.uv[1, list(tracks.markers).index("b"), 0]
    summaries = capsys.readouterr().out
    assert summaries.count("markers told apart by 3 colours; 0.0 % of the blobs of none") == 1
    assert got["grey"] == pytest.approx(294.0, abs=0.5)
    assert got["colours"] == pytest.approx(306.0, abs=0.5)


def test_synth_paints_the_markers_and_writes_their_colours_to_the_config(tmp_path, capsys):
    from posefit.config import load_config
    from posefit.video.commands import main

    video = tmp_path / "arm.avi"
    args = ["synth", "arm", "-o", str(video), "--frames", "10", "--size", "320x240",
            "--focal", "300"]  # fmt: skip
    assert main([*args, "--colors", "black,red,blue"]) == 0
    config = load_config(tmp_path / "arm.toml")
    assert track_options(config).colors == ((0, 0, 0), (30, 30, 220), (220, 60, 30))
    out = tmp_path / "arm.csv"
    assert main(["track", str(video), "-c", str(tmp_path / "arm.toml"), "-o", str(out)]) == 0
    assert "told apart by 3 colours; 0.0 %" in capsys.readouterr().out
    for bad, message in (("black,red", "2 colour(s) for 3 markers"), ("a,b,c", "colour name")):
        assert main([*args, "-o", str(tmp_path / "bad.avi"), "--colors", bad]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "bad.avi").exists()


def test_markers_each_of_its_own_colour_need_no_labels(tmp_path, capsys):
    # A branching skeleton cannot be named from the blobs' layout; one colour per marker
    # names them in the first frame showing one blob of each.
    from posefit.io import read_tracks
    from posefit.video.commands import main
    from posefit.video.render import write_video

    cam = Camera("pinhole", fx=500.0, fy=500.0, cx=320.0, cy=240.0)
    uv = np.array([[(300.0, 100.0), (250.0, 200.0), (350.0, 200.0)]] * 3)
    uv[1:, 1:, 1] += 10.0
    pts = np.concatenate([(uv - [cam.cx, cam.cy]) * 2.0 / cam.fx, np.full((3, 3, 1), 2.0)], -1)
    video = tmp_path / "tree.avi"
    write_video(video, render_markers(pts, cam, (640, 480), 0.012,
                                      colors=np.array([BLACK, RED, BLUE])), 30.0)  # fmt: skip
    base = (
        'root = "a"\n[[segments]]\nparent = "a"\nchild = "b"\nlength = 0.3\n'
        '[[segments]]\nparent = "a"\nchild = "c"\nlength = 0.3\n'
    )
    cfg, out = tmp_path / "tree.toml", tmp_path / "tree.csv"
    cfg.write_text(base)
    assert main(["track", str(video), "-c", str(cfg), "-o", str(out)]) == 2
    assert "branching skeleton" in capsys.readouterr().err
    cfg.write_text(base + '[track.colors]\na = "black"\nb = "blue"\nc = "red"\n')
    assert main(["track", str(video), "-c", str(cfg), "-o", str(out)]) == 0
    assert "identities from their colours at frame 0" in capsys.readouterr().out
    tracks = read_tracks(out)
    b = list(tracks.markers).index("b")
    assert tracks.uv[2, b] == pytest.approx((350.0, 210.0), abs=0.3)  # b is the blue one


def _seen(points: np.ndarray, colors: list[tuple[int, int, int]]) -> Detections:
    """Detections of isolated discs of ``colors`` (BGR) at ``points`` (N, 2) px."""
    one = np.ones(len(points))
    spread = np.tile([3.0, 0.0, 3.0], (len(points), 1))
    return Detections(points, 40 * one, one, 100 * one, 0.9 * one, spread, np.array(colors, float))


def test_a_coloured_marker_lost_long_is_looked_for_at_its_place_beside_its_parent():
    # The walk carries the red marker b, hidden from frame 3 to 29, some 250 px past the
    # spot where it was lost; it comes back beside its parent a as it was. Looked for
    # only where it was lost, it is never found again; at its last offset from a, it is.
    # Markers alike are not looked for there, but the one blob within reach of a with no
    # other marker missing is b's (test_video_track: a fast marker ... the one blob).
    t = np.arange(40.0)
    a = np.stack([100 + 10 * t, 200 + 0 * t], 1)
    offset = np.array([0.0, -45.0])
    dets = [
        _seen(np.stack([a[f], a[f] + offset]) if f < 3 or f >= 30 else a[f : f + 1],
              [BLACK, RED] if f < 3 or f >= 30 else [BLACK])
        for f in range(40)
    ]  # fmt: skip
    skeleton = make_skeleton("a", [Segment("a", "b", 0.45)])
    labels = Tracks(
        skeleton.markers, np.array([0]), np.stack([a[:1], a[:1] + offset], 1), np.ones((1, 2))
    )
    for colors in ((BLACK, RED), ()):
        tracks, _ = associate(dets, skeleton, TrackOptions(colors=colors), labels)
        back = tracks.uv[30:, 1]
        assert np.abs(back - (a[30:] + offset)).max() < 1e-6


def test_a_coloured_marker_no_labelled_frame_places_is_found_beside_its_parent(caplog):
    # Only the root is labelled; the red b, hidden until frame 5, is then taken up on the
    # one red blob within its segment's reach of a. A marker without a colour is refused.
    t = np.arange(20.0)
    a = np.stack([100 + 4 * t, 200 + 0 * t], 1)
    c = a + np.array([30.0, 0.0])  # black: gives the image's px per metre (100)
    b = a + np.array([10.0, -40.0])
    dets = [
        _seen(np.stack([a[f], c[f], b[f]]) if f >= 5 else np.stack([a[f], c[f]]),
              [BLACK, BLUE, RED] if f >= 5 else [BLACK, BLUE])
        for f in range(20)
    ]  # fmt: skip
    skeleton = make_skeleton("a", [Segment("a", "c", 0.3), Segment("a", "b", 0.45)])
    labels = Tracks(
        skeleton.markers, np.array([0]), np.stack([a[:1], c[:1], a[:1] * np.nan], 1),
        np.ones((1, 3)),
    )  # fmt: skip
    opts = TrackOptions(colors=(BLACK, BLUE, RED))
    with caplog.at_level("WARNING", logger="posefit"):
        tracks, _ = associate(dets, skeleton, opts, labels)
    assert "marker b is in no labelled frame" in caplog.text
    assert np.isnan(tracks.uv[:5, 2]).all()
    assert np.abs(tracks.uv[5:, 2] - b[5:]).max() < 1e-6
    with pytest.raises(InputError, match=r"place marker\(s\) b in no frame"):
        associate(dets, skeleton, TrackOptions(colors=(BLACK, BLUE, (-1, -1, -1))), labels)
    # seen in the labelled frame itself, it is taken up there
    dets = [_seen(np.stack([a[f], c[f], b[f]]), [BLACK, BLUE, RED]) for f in range(20)]
    tracks, _ = associate(dets, skeleton, opts, labels)
    assert np.abs(tracks.uv[:, 2] - b).max() < 1e-6


def test_a_blob_another_lost_marker_of_its_colour_could_be_is_left_unnamed():
    # a (black) carries a short red h and an arm e -> w (e black, w red). h and w are hidden
    # from frame 10; at frame 20 a red blob appears nearer h's expected spot than w's, and
    # within reach of both: it is w, swinging down (it keeps its distance to e, not to a).
    # Given to h, h would follow w for good; it stays unnamed until it is beyond h's reach.
    t = np.arange(40.0)
    a = np.stack([300 + 1 * t, 300 + 0 * t], 1)
    h = a + np.array([0.0, 20.0])
    e = a + np.array([40.0, 0.0])
    w = e + np.array([0.0, 45.0])
    turn = np.clip((t - 20) / 14, 0, 1)[:, None] * np.pi / 4
    w[20:] = e[20:] + 44 * np.hstack([-np.sin(np.pi / 4 - turn), np.cos(np.pi / 4 - turn)])[20:]
    seen = [(a, BLACK), (h, RED), (e, BLACK), (w, RED)]
    dets = []
    for f in range(40):
        keep = [(p[f], col) for i, (p, col) in enumerate(seen) if i in (0, 2) or f < 10
                or (i == 3 and f >= 20)]  # fmt: skip
        dets.append(_seen(np.array([p for p, _ in keep]), [col for _, col in keep]))
    skeleton = make_skeleton(
        "a", [Segment("a", "h", 0.15), Segment("a", "e", 0.3), Segment("e", "w", 0.3)]
    )
    labels = Tracks(skeleton.markers, np.array([0]), np.stack([a[:1], h[:1], e[:1], w[:1]], 1),
                    np.ones((1, 4)))  # fmt: skip
    hi, wi = skeleton.index("h"), skeleton.index("w")
    assert np.linalg.norm(w[20] - h[20]) < np.linalg.norm(w[20] - w[9])  # nearer h's spot
    tracks, _ = associate(dets, skeleton, TrackOptions(colors=(BLACK, RED, BLACK, RED)), labels)
    assert np.isnan(tracks.uv[10:, hi]).all()  # never on w's blob
    named = np.isfinite(tracks.uv[20:, wi, 0])
    assert named[-5:].all() and not named[0]
    assert np.abs(tracks.uv[20:, wi][named] - w[20:][named]).max() < 1e-6


def test_a_coloured_marker_never_found_among_blobs_of_its_colour_is_a_warning(
    tmp_path, capsys, caplog
):
    # c (red) is in no labelled frame, and the only red blob besides b's is beyond c's reach
    # of a: c stays empty, with a warning; the colour itself is not wrong, so no error.
    from posefit.io import read_tracks
    from posefit.video.commands import main
    from posefit.video.render import write_video

    cam = Camera("pinhole", fx=500.0, fy=500.0, cx=320.0, cy=240.0)
    uv = np.array([[(300.0, 100.0), (300.0, 250.0), (600.0, 420.0)]] * 4)
    pts = np.concatenate([(uv - [cam.cx, cam.cy]) * 2.0 / cam.fx, np.full((4, 3, 1), 2.0)], -1)
    video = tmp_path / "far.avi"
    write_video(video, render_markers(pts, cam, (640, 480), 0.012,
                                      colors=np.array([BLACK, RED, RED])), 30.0)  # fmt: skip
    labels = tmp_path / "labels.csv"
    labels.write_text("frame,marker,x,y\n0,a,300,100\n0,b,300,250\n0,c,,\n")
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(
        'root = "a"\n[[segments]]\nparent = "a"\nchild = "b"\nlength = 0.6\n'
        '[[segments]]\nparent = "a"\nchild = "c"\nlength = 0.3\n'
        '[track.colors]\na = "black"\nb = "red"\nc = "red"\n'
    )
    out = tmp_path / "t.csv"
    with caplog.at_level("WARNING", logger="posefit"):
        assert main(["track", str(video), "-c", str(cfg), "-o", str(out), "--labels",
                     str(labels)]) == 0  # fmt: skip
    assert "c was never found" in caplog.text
    assert "matched no blob" not in capsys.readouterr().err
    tracks = read_tracks(out)  # a marker never found has no rows (the solve leaves it empty)
    assert tracks.markers == ("a", "b") and np.isfinite(tracks.uv).all()


def test_a_root_found_in_few_frames_is_a_warning(tmp_path, caplog):
    # every result is relative to the root: one the tracker finds in under half the frames
    # is most often not the root (a pivot out of view, its place taken by a smudge)
    from posefit.video.commands import main
    from posefit.video.render import write_video

    cam = Camera("pinhole", fx=500.0, fy=500.0, cx=320.0, cy=240.0)
    uv = np.array([[(300.0, 100.0), (300.0, 250.0)]] * 6)
    pts = np.concatenate([(uv - [cam.cx, cam.cy]) * 2.0 / cam.fx, np.full((6, 2, 1), 2.0)], -1)
    hidden = np.zeros((6, 2), bool)
    hidden[2:, 0] = True
    video = tmp_path / "pend.avi"
    write_video(video, render_markers(pts, cam, (640, 480), 0.012, hidden=hidden), 30.0)
    cfg = tmp_path / "cfg.toml"
    cfg.write_text('root = "a"\n[[segments]]\nparent = "a"\nchild = "b"\nlength = 0.6\n')
    with caplog.at_level("WARNING", logger="posefit"):
        assert main(["track", str(video), "-c", str(cfg), "-o", str(tmp_path / "t.csv")]) == 0
    assert "the root a was found in only 2 of 6 frames" in caplog.text
