"""Bad input: one line on stderr naming the file and line or key, exit 2, no output file."""

from __future__ import annotations

import pytest

from posefit.cli import main

ARM = """root = "s"
[[segments]]
parent = "s"
child = "e"
length = 0.3
[[segments]]
parent = "e"
child = "w"
length = 0.25
"""
TRACKS = (
    "frame,marker,x,y\n0,s,100,100\n0,e,100,160\n0,w,130,200\n"
    "1,s,101,100\n1,e,99,161\n1,w,128,203\n"
)


def run(tmp_path, capsys, tracks=TRACKS, config=ARM, extra=(), raw_tracks=None):
    t = tmp_path / "t.csv"
    if raw_tracks is not None:
        t.write_bytes(raw_tracks)
    else:
        t.write_text(tracks)
    c = tmp_path / "c.toml"
    c.write_text(config)
    out = tmp_path / "out.csv"
    code = main(["solve", str(t), "-c", str(c), "--method", "naive", "-o", str(out), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err, out


def test_good_input_succeeds(tmp_path, capsys):
    code, err, out = run(tmp_path, capsys)
    assert code == 0, err
    assert out.read_text().startswith("frame,marker,X,Y,Z\n")


TRACK_CASES = {
    "missing column": ("frame,marker,x\n0,s,1\n", "t.csv:1: missing column 'y'"),
    "non-number": ("frame,marker,x,y\n0,s,1,1\n0,e,abc,2\n", "t.csv:3: x: not a number: 'abc'"),
    "non-integer frame": ("frame,marker,x,y\n0.5,s,1,1\n", "t.csv:2: frame: must be an integer"),
    "text frame": ("frame,marker,x,y\none,s,1,1\n", "t.csv:2: frame: not an integer"),
    "no frames": ("frame,marker,x,y\n", "no data rows"),
    "empty file": ("", "empty file"),
    "unknown header": ("a,b,c\n1,2,3\n", "t.csv:1: header is neither"),
    "short row": ("frame,marker,x,y\n0,s,1\n", "t.csv:2: 3 fields where the header has 4"),
    "duplicate": ("frame,marker,x,y\n0,s,1,1\n0,s,2,2\n", "t.csv:3: marker 's' appears twice"),
    "weight out of range": (
        "frame,marker,x,y,weight\n0,s,1,1,1.5\n",
        "t.csv:2: weight: must lie in 0..1",
    ),
    # a config marker absent while the tracks name another: the names do not match
    "config marker absent": (
        "frame,marker,x,y\n0,s,1,1\n0,e,1,50\n0,wrist,1,80\n",
        "marker(s) of the config not in the tracks: w (the tracks have: s, e, wrist)",
    ),
    "root absent": (
        "frame,marker,x,y\n0,e,1,50\n0,w,1,80\n",
        "the root marker 's' has no rows in the tracks (never seen)",
    ),
    "infinite": ("frame,marker,x,y\n0,s,inf,1\n", "t.csv:2: x: not a finite number"),
    # squares of such values overflow on the way (warnings from numpy and casadi, a failed fit)
    "absurd coordinate": (
        "frame,marker,x,y\n0,s,1,1\n0,e,1,-1e300\n",
        "t.csv:3: y: '-1e300' is no pixel coordinate",
    ),
    "absurd wide coordinate": ("frame,s_x,s_y\n0,2e9,1\n", "t.csv:2: s_x: '2e9' is no pixel"),
    "semicolons": ("frame;marker;x;y\n0;s;1,5;1\n", "t.csv:1: columns separated by semicolons"),
    "tabs": ("frame\tmarker\tx\ty\n0\ts\t1\t1\n", "t.csv:1: columns separated by tabs"),
    "huge frame": ("frame,marker,x,y\n0,s,1,1\n1e30,s,1,1\n", "t.csv:3: frame: too large"),
    "duplicate column": ("frame,marker,x,y,x\n0,s,1,1,2\n", "t.csv:1: column 'x' appears twice"),
    "wide duplicate column": (
        "frame,s_x,s_y,e_x,e_y,s_x,s_y\n0,1,1,2,2,3,3\n",
        "t.csv:1: column 's_x' appears twice",
    ),
}


@pytest.mark.parametrize("case", sorted(TRACK_CASES))
def test_bad_tracks(tmp_path, capsys, case):
    text, expected = TRACK_CASES[case]
    code, err, out = run(tmp_path, capsys, tracks=text)
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith("posefit: error: ") and str(tmp_path / "t.csv") in err[0]
    assert expected in err[0]
    assert not out.exists()


def test_binary_garbage(tmp_path, capsys):
    code, err, out = run(tmp_path, capsys, raw_tracks=b"\x89PNG\r\n\x1a\n\x00\x00\x00")
    assert code == 2 and len(err) == 1 and "binary data" in err[0] and not out.exists()


def test_not_utf8(tmp_path, capsys):
    code, err, out = run(tmp_path, capsys, raw_tracks=b"frame,marker,x,y\n0,\xff\xfe,1,1\n")
    assert code == 2 and len(err) == 1 and "t.csv:2: not UTF-8" in err[0] and not out.exists()


SEG = '[[segments]]\nparent = "{p}"\nchild = "{c}"\nlength = {L}\n'
PINHOLE = '[camera]\nmodel = "pinhole"\nfx = 1000.0\nfy = 1000.0\ncx = 640.0\ncy = 360.0\n'
CONFIG_CASES = {
    "toml syntax": ('root = "s"\n[[segments]\n', "c.toml: not valid TOML"),
    "no root": (SEG.format(p="s", c="e", L=0.3), "c.toml:root: missing"),
    "length zero": ('root = "s"\n' + SEG.format(p="s", c="e", L=0), "segments[1].length"),
    "length negative": ('root = "s"\n' + SEG.format(p="s", c="e", L=-1), "segments[1].length"),
    "length text": ('root = "s"\n' + SEG.format(p="s", c="e", L='"x"'), "segments[1].length"),
    "two parents": (
        'root = "s"\n'
        + SEG.format(p="s", c="e", L=0.3)
        + SEG.format(p="s", c="w", L=0.2)
        + SEG.format(p="e", c="w", L=0.2),
        "segments[3]: marker 'w' has two parents",
    ),
    "cycle": (
        'root = "s"\n'
        + SEG.format(p="s", c="e", L=0.3)
        + SEG.format(p="a", c="b", L=0.2)
        + SEG.format(p="b", c="a", L=0.2),
        "segments[2]: segment 'a' -> 'b' is not connected",
    ),
    "unreachable": (
        'root = "s"\n' + SEG.format(p="s", c="e", L=0.3) + SEG.format(p="x", c="w", L=0.2),
        "segments[2]: segment 'x' -> 'w' is not connected",
    ),
    "root as child": ('root = "s"\n' + SEG.format(p="e", c="s", L=0.3), "cannot be a segment"),
    "unknown camera": (ARM + '[camera]\nmodel = "fisheye"\n', "camera.model: unknown camera model"),
    "pinhole without intrinsics": (
        ARM + '[camera]\nmodel = "pinhole"\nfx = 1000.0\n',
        "camera: a pinhole camera needs fx, fy, cx, cy",
    ),
    "unknown key": ("colour = 3\n" + ARM, "c.toml:colour: unknown key"),
    "unknown segment key": (ARM + "colour = 3\n", "segments[2].colour: unknown key"),
    "bad hint": (
        ARM + '[[hints]]\nframe = 0\nchild = "e"\ndepth = "up"\n',
        "hints[1].depth",
    ),
    "hint for the root": (
        ARM + '[[hints]]\nframe = 0\nchild = "s"\ndepth = "toward"\n',
        "hints[1].child",
    ),
    "scale given without value": (ARM + '[scale]\nsource = "given"\n', "scale.source"),
    "scale segment unknown": (
        ARM + '[scale]\nsource = "widest_segment"\nsegment = ["s", "q"]\n',
        "scale.segment: marker 'q'",
    ),
    "naive option": (ARM + "[naive]\nclampp = true\n", "naive.clampp: unknown key"),
    "contradicting hints": (
        ARM
        + '[[hints]]\nframe = 3\nchild = "e"\ndepth = "toward"\n'
        + '[[hints]]\nframe = 3\nchild = "e"\ndepth = "away"\n',
        "hints[2]: contradicts hints[1] (frame 3, child 'e')",
    ),
    "spaces around a name": (
        ARM.replace('child = "w"', 'child = "w "'),
        "c.toml:segments[2].child: 'w ': spaces around a marker name",
    ),
    "scale given twice": (
        ARM + '[camera]\nscale = 400.0\n[scale]\nsource = "min_feasible"\n',
        'scale.source: "min_feasible" contradicts [camera] scale (given)',
    ),
    "root depth given twice": (
        ARM
        + '[camera]\nmodel = "pinhole"\nfx = 1.0\nfy = 1.0\ncx = 0.0\ncy = 0.0\nroot_depth = 3.0\n'
        + '[scale]\nsource = "widest_segment"\nsegment = ["s", "e"]\n',
        'scale.source: "widest_segment" contradicts [camera] root_depth (given)',
    ),
    "scale segment not a segment": (
        ARM + '[scale]\nsource = "widest_segment"\nsegment = ["s", "w"]\n',
        "c.toml:scale.segment: 's' and 'w' are not joined by a segment",
    ),
    "binary config": ("\x00\x01\x02", "c.toml: not valid TOML"),
    # squares of such values overflowed on the way (warnings from numpy and casadi)
    "absurd length": (
        'root = "s"\n' + SEG.format(p="s", c="e", L="1e300") + SEG.format(p="e", c="w", L=0.25),
        "c.toml:segments[1].length: 1e+300 is out of range",
    ),
    "absurd scale": (ARM + "[camera]\nscale = 1e12\n", "camera.scale: 1000000000000.0 is out"),
    # tiny positive values: a root depth of 1e-300 m ended in an OverflowError's traceback,
    # a scale or length of 1e-300 in numpy's RuntimeWarnings, fx = 1e-300 in a wrong
    # diagnosis ("no segment is seen")
    "tiny length": (
        'root = "s"\n' + SEG.format(p="s", c="e", L="1e-300") + SEG.format(p="e", c="w", L=0.25),
        "c.toml:segments[1].length: 1e-300 is out of range: below 0.0001 m",
    ),
    "tiny scale": (ARM + "[camera]\nscale = 1e-300\n", "camera.scale: 1e-300 is out of range"),
    "tiny root depth": (
        ARM + PINHOLE + "root_depth = 1e-200\n",
        "c.toml:camera.root_depth: 1e-200 is out of range: below 0.001 m",
    ),
    "tiny focal length": (
        ARM + PINHOLE.replace("fy = 1000.0", "fy = 1e-300"),
        "c.toml:camera.fy: 1e-300 is out of range: below 1 px",
    ),
    "tiny reference distance": (
        ARM
        + '[scale]\nsource = "reference_distance"\npoints = [[0, 0], [100, 0]]\n'
        + "distance = 1e-300\n",
        "c.toml:scale.distance: 1e-300 is out of range: below 0.0001 m",
    ),
    "tiny distance limit": (
        'root = "s"\n'
        + SEG.format(p="s", c="e", L=0.2)
        + SEG.format(p="s", c="w", L=0.2)
        + '[[limits]]\ntype = "distance"\nbetween = ["e", "w"]\ndistance = 1e-300\n',
        "c.toml:limits[1].distance: 1e-300 is out of range: below 0.0001 m",
    ),
}


@pytest.mark.parametrize("case", sorted(CONFIG_CASES))
def test_bad_config(tmp_path, capsys, case):
    text, expected = CONFIG_CASES[case]
    code, err, out = run(tmp_path, capsys, config=text)
    assert code == 2
    assert len(err) == 1, err
    assert str(tmp_path / "c.toml") in err[0] and expected in err[0], err[0]
    assert not out.exists()


def test_missing_files(tmp_path, capsys):
    code = main(["solve", str(tmp_path / "none.csv"), "-c", str(tmp_path / "none.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "none.toml: no such file" in err[0]
    (tmp_path / "c.toml").write_text(ARM)
    code = main(["solve", str(tmp_path / "none.csv"), "-c", str(tmp_path / "c.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "none.csv: no such file" in err[0]


def test_refuses_to_overwrite_input(tmp_path, capsys):
    t = tmp_path / "t.csv"
    t.write_text(TRACKS)
    (tmp_path / "c.toml").write_text(ARM)
    code = main(
        ["solve", str(t), "-c", str(tmp_path / "c.toml"), "--method", "naive", "-o", str(t)]
    )
    assert code == 2 and "refusing to overwrite an input" in capsys.readouterr().err
    assert t.read_text() == TRACKS


def test_unused_markers_warn_and_missing_frames_written_empty(tmp_path, capsys):
    tracks = TRACKS + "0,hat,5,5\n2,s,100,100\n2,e,100,160\n"
    code, err, out = run(tmp_path, capsys, tracks=tracks)
    assert code == 0
    assert sum("markers not in the config, ignored: hat" in line for line in err) == 1
    rows = out.read_text().splitlines()
    assert "2,w,,," in rows  # frame 2 lacks the wrist: written empty, not dropped
    assert not any(",hat," in r for r in rows)


def test_directories_given_as_files(tmp_path, capsys):
    (tmp_path / "c.toml").write_text(ARM)
    code = main(["solve", str(tmp_path / "c.toml"), "-c", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "is a directory, not a TOML config" in err[0]
    code = main(["solve", str(tmp_path), "-c", str(tmp_path / "c.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "is a directory, not a CSV file" in err[0]


def test_output_is_a_directory(tmp_path, capsys):
    (tmp_path / "out.csv").mkdir()
    code, err, out = run(tmp_path, capsys)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("posefit: error: ") and "out.csv: is a directory" in err[0]
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("method", ["naive", "optimize"])
def test_scale_rule_frame_not_in_the_tracks_names_the_config(tmp_path, capsys, method):
    config = ARM + '[scale]\nsource = "segment_in_plane"\nsegment = ["s", "e"]\nframe = 500\n'
    code, err, out = run(tmp_path, capsys, config=config, extra=["--method", method])
    assert code == 2 and len(err) == 1, err
    assert f"{tmp_path / 'c.toml'}:scale.frame: segment s-e is not seen in frame 500" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("method", ["naive", "optimize"])
def test_tracks_with_every_marker_on_one_pixel(tmp_path, capsys, method):
    tracks = "frame,marker,x,y\n" + "".join(f"{f},{m},5,5\n" for f in range(3) for m in "sew")
    code, err, out = run(tmp_path, capsys, tracks=tracks, extra=["--method", method])
    assert code == 2 and len(err) == 1, err
    assert "every segment is 0 px long in the image: nothing fixes the scale" in err[0]
    assert str(tmp_path / "t.csv") in err[0]
    assert not out.exists()


@pytest.mark.parametrize(
    ("table", "method", "expected"),
    [
        ("[naive]\nclamp = 1\n", "optimize", "naive.clamp: expected true or false"),
        ("[naive]\nclampp = true\n", "optimize", "naive.clampp: unknown key"),
        ("[fit]\nwindoww = 3\n", "naive", "fit.windoww: unknown key"),
        ("[fit]\nwindow = 0\n", "naive", "fit.window: must be >= 1"),
        ('[[limits]]\njoint = "q"\naxis = ["s", "w"]\n', "naive", "limits[1].joint"),
        # [track] is posefit track's, but a solve with that config must not hide its typo
        ("[track]\ntreshold = 40\n", "optimize", "track.treshold: unknown key"),
        ("[track]\ngate = -1\n", "naive", "track.gate"),
    ],
)
def test_option_tables_checked_whatever_the_method(tmp_path, capsys, table, method, expected):
    # A typo in the other method's table would otherwise pass unseen until that method runs.
    code, err, out = run(tmp_path, capsys, config=ARM + table, extra=["--method", method])
    assert code == 2 and len(err) == 1, err
    assert f"{tmp_path / 'c.toml'}:{expected}" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("method", ["naive", "optimize"])
def test_root_never_seen(tmp_path, capsys, method):
    # The optimize fit used to invent the root's image position (elbow 400 mm off, exit 0);
    # naive wrote every frame empty without a word.
    tracks = "frame,marker,x,y\n" + "".join(
        f"{f},s,,\n{f},e,{100 + f},160\n{f},w,130,{200 + f}\n" for f in range(5)
    )
    code, err, out = run(tmp_path, capsys, tracks=tracks, extra=["--method", method])
    assert code == 2 and len(err) == 1, err
    assert f"{tmp_path / 't.csv'}: the root marker 's' is never seen" in err[0]
    assert not out.exists()


def test_naive_says_which_markers_it_never_saw(tmp_path, capsys):
    tracks = "frame,marker,x,y\n" + "".join(f"{f},s,100,100\n{f},w,130,200\n" for f in range(3))
    config = ARM + "[camera]\nscale = 400.0\n"
    code, err, out = run(tmp_path, capsys, tracks=tracks + "0,e,,\n", config=config)
    assert code == 0
    assert any(
        "marker(s) never seen: e: left empty, with the markers beyond them" in line for line in err
    )
    rows = out.read_text().splitlines()
    assert "0,e,,," in rows and "0,w,,," in rows


def test_pinhole_keys_of_an_orthographic_camera_are_warned_about(tmp_path, capsys):
    config = ARM + "[camera]\nscale = 400.0\nfx = 1000.0\ndistortion = [0.1, 0, 0, 0]\n"
    code, err, out = run(tmp_path, capsys, config=config)
    assert code == 0 and out.exists()
    expected = "camera.fx, camera.distortion: ignored by an orthographic camera"
    assert sum(expected in line and "c.toml" in line for line in err) == 1, err


def test_two_outputs_on_one_path_are_refused(tmp_path, capsys):
    # --report on the -o path replaced the result CSV with the JSON report.
    out = str(tmp_path / "out.csv")
    code, err, _ = run(tmp_path, capsys, extra=["-o", out, "--report", out])
    assert code == 2 and len(err) == 1 and "out.csv: given for two outputs" in err[0], err
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.parametrize("method", ["naive", "optimize"])
def test_a_root_alone_is_for_tracking_not_solving(tmp_path, capsys, method):
    # naive said "no segment is seen in any frame: nothing fixes the scale".
    tracks = "frame,marker,x,y\n0,s,1,1\n1,s,2,2\n"
    code, err, out = run(
        tmp_path, capsys, tracks=tracks, config='root = "s"\n', extra=["--method", method]
    )
    assert code == 2 and len(err) == 1, err
    assert f"{tmp_path / 'c.toml'}: the skeleton has no segment: nothing to reconstruct" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("method", ["naive", "optimize"])
def test_a_hint_at_a_frame_the_tracks_lack_is_warned_about(tmp_path, capsys, method):
    # naive applied it silently (from that frame on), the fit warned: now both say so
    config = ARM + '[camera]\nscale = 400.0\n[[hints]]\nframe = 7\nchild = "e"\ndepth = "away"\n'
    code, err, out = run(tmp_path, capsys, config=config, extra=["--method", method])
    assert code == 0 and out.exists()
    assert any("hint at frame 7 (e): no such frame with data" in line for line in err), err


@pytest.mark.parametrize(
    "argv, said",
    [
        (["solve", "tracks.csv"], "required: -c/--config"),
        (["solve", "tracks.csv", "-c", "c.toml", "--method", "foo"], "invalid choice: 'foo'"),
        ([], "required: COMMAND"),
        (["frob"], "invalid choice: 'frob'"),
        # an unknown argument after the command is the command's: it was said as
        # "posefit: error: ... (see posefit --help)"
        (
            ["solve", "t.csv", "-c", "c.toml", "--bogus"],
            "posefit solve: error: unrecognized arguments: --bogus (see posefit solve --help)",
        ),
        (["compare", "t.csv", "-c", "c.toml", "x", "solve"], "posefit compare: error: unrec"),
        (["--bogus", "solve", "t.csv", "-c", "c.toml"], "posefit: error: unrecognized arg"),
    ],
)
def test_a_command_line_mistake_is_one_line(capsys, argv, said):
    # argparse printed its usage block before the error: five lines, not the contract's one
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0] and err[0].endswith("--help)")


def test_a_closed_stdout_is_no_traceback(tmp_path):
    # `posefit solve ... | head -1`: the reader goes away before the summary is written
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    cmd = [sys.executable, "-m", "posefit", "solve", "examples/tour_jump/tracks.csv", "-c"]
    cmd += ["configs/tour_jump.toml", "-o", str(tmp_path / "out.csv")]
    env = {**__import__("os").environ, "PYTHONPATH": str(repo / "src")}
    p = subprocess.Popen(cmd, cwd=repo, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait() == 0
    assert "Traceback" not in err and (tmp_path / "out.csv").exists()


def test_a_config_and_a_hints_file_with_a_byte_order_mark_are_read(tmp_path, capsys):
    # an editor's UTF-8 BOM read as "not valid TOML: Invalid statement (at line 1, column 1)"
    # (a CSV with one was read)
    hints = tmp_path / "h.toml"
    hints.write_text('\ufeff[[hints]]\nframe = 0\nchild = "e"\ndepth = "away"\n')
    code, err, out = run(tmp_path, capsys, config="\ufeff" + ARM, extra=("--hints", str(hints)))
    assert code == 0, err
    assert out.exists()
