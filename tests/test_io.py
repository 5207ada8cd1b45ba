"""Tracks readers (long, wide, DeepLabCut), the poses writer/reader, atomic writes."""

from __future__ import annotations

import numpy as np
import pytest

from posefit.errors import InputError, OutputError
from posefit.io import read_poses, read_tracks, write_poses, write_tracks
from posefit.io.atomic import atomic_text
from posefit.model import Poses


def write(tmp_path, text, name="t.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_long_layout_with_gaps_empty_cells_time_and_weight(tmp_path):
    p = write(
        tmp_path,
        "frame,marker,x,y,time,weight\n"
        "0,a,1.5,2.5,0.0,1\n0,b,,,0.0,\n"
        "3,a,4,5,0.1,0.25\n3,b,6,7,0.1,0.5\n",
    )
    t = read_tracks(p)
    assert t.markers == ("a", "b")
    np.testing.assert_array_equal(t.frames, [0, 3])  # a frame with no rows is absent
    np.testing.assert_array_equal(t.uv[0, 0], [1.5, 2.5])
    assert np.isnan(t.uv[0, 1]).all() and not t.observed[0, 1]
    np.testing.assert_array_equal(t.weight[1], [0.25, 0.5])
    np.testing.assert_array_equal(t.time, [0.0, 0.1])


def test_wide_layout_matches_long(tmp_path):
    long = read_tracks(write(tmp_path, "frame,marker,x,y\n0,a,1,2\n0,b,3,4\n1,a,5,6\n", "l.csv"))
    wide = read_tracks(write(tmp_path, "frame,a_x,a_y,b_x,b_y\n0,1,2,3,4\n1,5,6,,\n", "w.csv"))
    assert wide.markers == long.markers
    np.testing.assert_array_equal(wide.frames, long.frames)
    np.testing.assert_array_equal(np.isnan(wide.uv), np.isnan(long.uv))
    np.testing.assert_array_equal(np.nan_to_num(wide.uv), np.nan_to_num(long.uv))


def test_deeplabcut_csv(tmp_path):
    p = write(
        tmp_path,
        "scorer,DLC_resnet50,DLC_resnet50,DLC_resnet50,DLC_resnet50,DLC_resnet50,DLC_resnet50\n"
        "bodyparts,elbow,elbow,elbow,wrist,wrist,wrist\n"
        "coords,x,y,likelihood,x,y,likelihood\n"
        "0,10.0,20.0,0.9,30.0,40.0,0.1\n"
        "1,11.0,21.0,1.0,31.0,41.0,0.8\n",
    )
    t = read_tracks(p)
    assert t.markers == ("elbow", "wrist")
    np.testing.assert_array_equal(t.uv[1, 1], [31.0, 41.0])
    np.testing.assert_array_equal(t.weight[:, 0], [0.9, 1.0])
    assert t.weight[0, 1] == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ("99999999999999999999,1,2\n", "t.csv:4: frame: too large"),
        ("3,1,2\n3,1,2\n", "t.csv:5: frame 3 appears twice"),
    ],
)
def test_deeplabcut_bad_frame_labels(tmp_path, rows, message):
    p = write(tmp_path, "scorer,s,s\nbodyparts,a,a\ncoords,x,y\n" + rows)
    with pytest.raises(InputError) as err:
        read_tracks(p)
    assert message in str(err.value)


def test_deeplabcut_multi_animal_is_refused(tmp_path):
    p = write(tmp_path, "scorer,s,s\nindividuals,i1,i1\nbodyparts,a,a\ncoords,x,y\n0,1,2\n")
    with pytest.raises(InputError, match="multi-animal"):
        read_tracks(p)


def test_tracks_round_trip(tmp_path):
    t = read_tracks(write(tmp_path, "frame,marker,x,y,time\n0,a,1,2,0\n2,a,3,4,0.5\n2,b,5,6,0.5\n"))
    out = tmp_path / "o.csv"
    write_tracks(out, t)
    back = read_tracks(out)
    np.testing.assert_array_equal(np.isnan(back.uv), np.isnan(t.uv))
    np.testing.assert_allclose(np.nan_to_num(back.uv), np.nan_to_num(t.uv))
    np.testing.assert_allclose(back.time, t.time)


def test_poses_round_trip_keeps_empty_cells(tmp_path):
    xyz = np.array([[[0, 0, 0], [0.1, 0.2, -0.3]], [[0, -1e-12, -0.0], [np.nan] * 3]])
    poses = Poses(("r", "c"), np.array([4, 5]), xyz, {"sigma_Z": np.array([[0, 0.01], [0, 0]])})
    out = tmp_path / "p.csv"
    write_poses(out, poses)
    lines = out.read_text().splitlines()
    assert lines[0] == "frame,marker,X,Y,Z,sigma_Z"
    assert lines[3] == "5,r,0.0000000,0.0000000,0.0000000,0.0000000"
    assert lines[4] == "5,c,,,,0.0000000"
    back = read_poses(out)
    np.testing.assert_array_equal(back.frames, [4, 5])
    np.testing.assert_allclose(back.xyz[0], xyz[0])
    assert np.isnan(back.xyz[1, 1]).all()


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_text(target) as fh:
        fh.write("half a file")
        raise RuntimeError("solver died")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_atomic_output_has_ordinary_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        with atomic_text(tmp_path / "o.csv") as fh:
            fh.write("x")
    finally:
        os.umask(umask)
    assert (tmp_path / "o.csv").stat().st_mode & 0o777 == 0o644


@pytest.mark.parametrize(
    ("target", "message"),
    [
        ("adir", "adir: is a directory"),  # -o names an existing folder
        ("afile/out.csv", "cannot create the folder"),  # a parent is a file
    ],
)
def test_atomic_output_path_that_cannot_be_written(tmp_path, target, message):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("keep")
    with pytest.raises(OutputError) as err, atomic_text(tmp_path / target) as fh:
        fh.write("x")
    assert message in str(err.value)
    assert (tmp_path / "afile").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]
    assert list((tmp_path / "adir").iterdir()) == []


def test_long_layout_columns_it_does_not_read_are_named(tmp_path, caplog):
    p = write(tmp_path, "frame,marker,x,y,likelihood,\n0,a,1,2,0.5,\n")
    with caplog.at_level("WARNING", logger="posefit"):
        t = read_tracks(p)
    assert t.weight[0, 0] == 1.0  # "likelihood" is not the weight column
    assert [r.getMessage() for r in caplog.records] == [
        f"{p}: columns not read as tracks: likelihood"
    ]


@pytest.mark.parametrize("eol", ["\r", "\r\n", "\n"])
def test_any_line_ending(tmp_path, eol):
    p = tmp_path / "t.csv"
    p.write_bytes(eol.join(["frame,marker,x,y", "0,a,1,2", "1,a,3,4", ""]).encode())
    t = read_tracks(p)
    np.testing.assert_array_equal(t.uv[:, 0], [[1, 2], [3, 4]])


def test_atomic_output_to_a_pipe_writes_into_it(tmp_path):
    # -o /dev/stdout, /dev/null: renaming the temporary file over them replaced the device
    # with a regular file (as root, /dev/full became one); a FIFO stands in for them here
    import os
    import stat

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # so that the writer's open returns
    try:
        with atomic_text(fifo) as fh:
            fh.write("frame,marker,X,Y,Z\n")
        assert os.read(reader, 1000) == b"frame,marker,X,Y,Z\n"
    finally:
        os.close(reader)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_atomic_output_through_a_symlink_keeps_the_link(tmp_path):
    target = tmp_path / "real.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    with atomic_text(link) as fh:
        fh.write("new")
    assert link.is_symlink()
    assert target.read_text() == "new"


def test_wide_layout_suffixes_in_any_case(tmp_path):
    # the long layout's header is read in any case; elbow_X was read as no column at all,
    # and the file then as one with "no data rows"
    lower = read_tracks(write(tmp_path, "frame,s_x,s_y,e_x,e_y,e_weight\n0,1,2,3,4,0.5\n"))
    upper = read_tracks(
        write(tmp_path, "Frame,s_X,s_Y,e_X,e_Y,e_Weight\n0,1,2,3,4,0.5\n", name="u.csv")
    )
    assert upper.markers == lower.markers == ("s", "e")
    np.testing.assert_array_equal(upper.uv, lower.uv)
    np.testing.assert_array_equal(upper.weight, lower.weight)
