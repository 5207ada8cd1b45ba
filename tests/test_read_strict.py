"""The readers refuse input they would otherwise misread: one error naming the file and line."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from posefit.cli import main
from posefit.config import parse_options
from posefit.errors import ConfigError, InputError
from posefit.io import read_poses, read_tracks
from posefit.solvers.fit import FitOptions
from posefit.video.track import TrackOptions
from test_cli_errors import ARM


def write(tmp_path, text, name="t.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def error_of(reader, path) -> str:
    with pytest.raises(InputError) as err:
        reader(path)
    return str(err.value)


# --- rows with more fields than the header -------------------------------------------------


def test_decimal_commas_are_refused_with_a_hint(tmp_path):
    p = write(tmp_path, "frame,marker,x,y\n0,s,261,1,52,8\n")
    message = error_of(read_tracks, p)
    assert message.startswith(f"{p}:2: 6 fields where the header has 4")
    assert "decimal commas?" in message


def test_surplus_field_is_refused_without_the_decimal_hint(tmp_path):
    p = write(tmp_path, "frame,marker,x,y\n0,s,261.1,52.8\n1,s,261.1,52.8,99\n")
    message = error_of(read_tracks, p)
    assert message.startswith(f"{p}:3: 5 fields where the header has 4")
    assert "decimal" not in message


def test_surplus_field_in_the_wide_layout_is_refused(tmp_path):
    p = write(tmp_path, "frame,s_x,s_y\n0,261,1,52,8\n")
    assert error_of(read_tracks, p).startswith(f"{p}:2: 5 fields where the header has 3")


def test_surplus_field_in_deeplabcut_is_refused(tmp_path):
    p = write(tmp_path, "scorer,n,n\nbodyparts,a,a\ncoords,x,y\n0,1.5,2.5,7\n")
    assert error_of(read_tracks, p).startswith(f"{p}:4: 4 fields where the header has 3")


def test_surplus_field_in_poses_is_refused(tmp_path):
    p = write(tmp_path, "frame,marker,X,Y,Z\n0,s,0,0,0\n0,e,0,1,0,2\n")
    assert error_of(read_poses, p).startswith(f"{p}:3: 6 fields where the header has 5")


@pytest.mark.parametrize(
    "text",
    [
        "frame,marker,x,y\n0,s,1.5,2.5,\n1,s,3.5,4.5,\n",  # rows end in a comma
        "frame,marker,x,y,\n0,s,1.5,2.5,\n1,s,3.5,4.5,\n",  # so does the header
        "frame,marker,x,y,\n0,s,1.5,2.5\n1,s,3.5,4.5\n",  # only the header does
        "frame,marker,x,y\n0,s,1.5,2.5,,\n1,s,3.5,4.5, \n",  # several, or a blank
    ],
)
def test_trailing_empty_fields_are_no_data(tmp_path, text):
    t = read_tracks(write(tmp_path, text))
    assert t.markers == ("s",)
    np.testing.assert_array_equal(t.uv[:, 0], [[1.5, 2.5], [3.5, 4.5]])


def test_trailing_empty_fields_in_poses(tmp_path):
    poses = read_poses(write(tmp_path, "frame,marker,X,Y,Z,\n0,s,1,2,3\n1,s,4,5,6,\n"))
    np.testing.assert_array_equal(poses.xyz[:, 0], [[1, 2, 3], [4, 5, 6]])


# --- the poses reader's duplicates ---------------------------------------------------------


@pytest.mark.parametrize("z", ["9.0", "3"])  # conflicting, or the same row again
def test_poses_refuse_a_marker_twice_in_a_frame(tmp_path, z):
    p = write(
        tmp_path, f"frame,marker,X,Y,Z\n5,s,0,0,0\n5,wrist,1,2,3\n6,s,0,0,0\n5,wrist,1,2,{z}\n"
    )
    assert error_of(read_poses, p) == f"{p}:5: marker 'wrist' appears twice in frame 5"


# --- the wide layout's columns -------------------------------------------------------------


def test_wide_y_without_x_is_refused(tmp_path):
    p = write(tmp_path, "frame,s_x,s_y,e_x,e_y,w_y\n0,1,2,3,4,5\n")
    assert error_of(read_tracks, p) == f"{p}:1: column 'w_y' has no w_x beside it"


def test_wide_x_without_y_is_refused(tmp_path):
    p = write(tmp_path, "frame,s_x,s_y,w_x\n0,1,2,3\n")
    assert error_of(read_tracks, p) == f"{p}:1: column 'w_x' has no w_y beside it"


@pytest.mark.parametrize(
    ("header", "column"),
    [("e_x,e_y,s_x,s_y,e_X,e_Y", "e_X"), ("e_x,e_y,e_weight,e_Weight", "e_Weight")],
)
def test_wide_columns_differing_only_in_case_are_duplicates(tmp_path, header, column):
    p = write(tmp_path, f"frame,{header}\n0,{','.join(['1'] * header.count(','))},1\n")
    message = error_of(read_tracks, p)
    assert message.startswith(f"{p}:1: column {column!r} appears twice in the header")


def test_wide_markers_differing_in_case_are_two_markers(tmp_path):
    # marker names are as written in either layout; only the suffixes are read in any case
    t = read_tracks(write(tmp_path, "frame,e_x,e_y,E_X,E_Y\n0,1,2,3,4\n"))
    assert t.markers == ("e", "E")
    np.testing.assert_array_equal(t.uv[0], [[1, 2], [3, 4]])


# --- option tables: numbers must be finite, integers integers --------------------------------


TRACKS = "frame,marker,x,y\n0,s,100,100\n0,e,100,160\n0,w,130,200\n"


def solve_with(tmp_path, capsys, table: str) -> tuple[int, list[str]]:
    (tmp_path / "t.csv").write_text(TRACKS)
    (tmp_path / "c.toml").write_text(ARM + table)
    out = tmp_path / "out.csv"
    code = main(["solve", str(tmp_path / "t.csv"), "-c", str(tmp_path / "c.toml"), "-o", str(out)])
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("[fit]\nsmoothness = inf", "c.toml:fit.smoothness: must be a finite number, got inf"),
        ("[fit]\ntol = inf", "c.toml:fit.tol: must be a finite number, got inf"),
        ("[fit]\nflip_cost = -inf", "c.toml:fit.flip_cost: must be a finite number, got -inf"),
        ("[fit]\ndepth_prior = nan", "c.toml:fit.depth_prior: must be a finite number, got nan"),
        ("[fit]\nmax_iter = inf", "c.toml:fit.max_iter: must be an integer, got inf"),
        ("[fit]\nwindow = 40.5", "c.toml:fit.window: must be an integer, got 40.5"),
        ("[fit]\nscale_smoothing = 4.0", "c.toml:fit.scale_smoothing: must be an integer, got 4.0"),
        ("[fit]\nevent_context = -3", "c.toml:fit.event_context: must be >= 1 frame"),
        ("[fit]\nflip_cost = -1.0", "c.toml:fit.flip_cost: must be >= 0"),
        (
            '[[limits]]\ntype = "distance"\nbetween = ["s", "w"]\ndistance = 0.4\nweight = inf',
            "must be a positive finite number, got inf",
        ),
    ],
)
def test_option_numbers_are_finite_and_integers_integral(tmp_path, capsys, table, message):
    code, err = solve_with(tmp_path, capsys, table)
    assert code == 2
    assert len(err) == 1, err
    assert err[0].endswith(message), err


@pytest.mark.parametrize(("table", "cls"), [("track", TrackOptions), ("fit", FitOptions)])
def test_every_numeric_option_refuses_infinity_and_nan(table, cls):
    for f in dataclasses.fields(cls):
        default = f.default
        if isinstance(default, bool) or not isinstance(default, int | float):
            continue
        for bad in (math.inf, -math.inf, math.nan):
            with pytest.raises(ConfigError, match=rf"{table}\.{f.name}: must be"):
                parse_options(cls, {f.name: bad}, name=table)


# --- blank lines before the header ---------------------------------------------------------


def test_blank_lines_before_the_header_are_skipped(tmp_path):
    t = read_tracks(write(tmp_path, "\n \nframe,marker,x,y\n0,s,1.5,2.5\n"))
    np.testing.assert_array_equal(t.uv[0, 0], [1.5, 2.5])
    poses = read_poses(write(tmp_path, "\nframe,marker,X,Y,Z\n0,s,1,2,3\n", name="p.csv"))
    np.testing.assert_array_equal(poses.xyz[0, 0], [1, 2, 3])


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("frame,marker,x,y\n0,s,1.5\n", "4: 3 fields where the header has 4"),
        ("frame,marker,x,y,x\n", "3: column 'x' appears twice"),
        ("frame,marker,x\n", "3: missing column 'y'"),
        ("frame,s_x,s_y,w_y\n", "3: column 'w_y' has no w_x"),
        ("frame;marker;x;y\n", "3: columns separated by semicolons"),
        ("a,b\n", "3: header is neither"),
        ("scorer,n,n\nbodyparts,a,a\ncoords,x,y\n0,1\n", "6: 2 fields where the header has 3"),
        ("scorer,n,n\nbodyparts,a,a\nkoords,x,y\n", "5: third header row must start"),
        ("scorer,n,n\n", "4: DeepLabCut CSV needs three header rows"),
        # a blank line among DeepLabCut's header rows (it was an IndexError)
        ("scorer,n,n\n\nbodyparts,a,a\ncoords,x,y\n", "4: DeepLabCut CSV needs three"),
        ("scorer,n,n\nbodyparts,a,a\n\ncoords,x,y\n", "5: third header row must start"),
    ],
)
def test_lines_are_counted_from_the_top_of_the_file(tmp_path, text, where):
    p = write(tmp_path, "\n\n" + text)
    assert error_of(read_tracks, p).startswith(f"{p}:{where}")


def test_deeplabcut_frames_by_image_path_count_from_the_first_data_row(tmp_path):
    text = "scorer,n,n\nbodyparts,a,a\ncoords,x,y\nimg0.png,1,2\nimg1.png,3,4\n"
    t = read_tracks(write(tmp_path, "\n" + text))
    np.testing.assert_array_equal(t.frames, [0, 1])


def test_poses_lines_are_counted_from_the_top_of_the_file(tmp_path):
    p = write(tmp_path, "\n\nframe,marker,X,Y,Z\n0,s,1,2\n")
    assert error_of(read_poses, p).startswith(f"{p}:4: 4 fields where the header has 5")


@pytest.mark.parametrize("text", ["", "\n\n", " \n,,\n"])
def test_a_file_of_blank_lines_is_empty(tmp_path, text):
    assert "empty file" in error_of(read_tracks, write(tmp_path, text))
    assert "empty file" in error_of(read_poses, write(tmp_path, text))


# --- half a point --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("frame,marker,x,y\n0,s,1,2\n1,s,341,\n", "3: y: missing where x is given"),
        ("frame,marker,x,y\n0,s,,2\n", "2: x: missing where y is given"),
        ("frame,marker,x,y\n0,s,nan,2\n", "2: x: missing where y is given"),
        ("frame,s_x,s_y\n0,1,2\n1,,5\n", "3: s_x: missing where s_y is given"),
        ("scorer,n,n\nbodyparts,a,a\ncoords,x,y\n0,1,\n", "4: a y: missing where a x is given"),
    ],
)
def test_half_a_point_is_refused(tmp_path, text, message):
    p = write(tmp_path, text)
    assert error_of(read_tracks, p).startswith(f"{p}:{message}")


def test_a_point_missing_both_coordinates_is_a_missing_observation(tmp_path):
    t = read_tracks(write(tmp_path, "frame,marker,x,y,weight\n0,s,1,2,\n1,s,,,0.5\n2,s,nan,NaN,\n"))
    assert np.isnan(t.uv[1:, 0]).all()
    np.testing.assert_array_equal(t.weight[:, 0], [1, 0, 0])


# --- time ----------------------------------------------------------------------------------


def test_time_going_back_names_the_frame_and_its_line(tmp_path):
    p = write(
        tmp_path,
        "frame,marker,x,y,time\n0,s,1,2,0.0\n0,e,1,2,0.0\n4,s,1,2,0.1\n5,e,1,2,\n5,s,1,2,0.1\n",
    )
    assert error_of(read_tracks, p) == (
        f"{p}:6: time: frame 5 at 0.1 s is not after frame 4 at 0.1 s "
        "(the time must increase with the frame number)"
    )


def test_time_going_back_in_the_wide_layout(tmp_path):
    p = write(tmp_path, "frame,s_x,s_y,time\n2,1,2,0.5\n0,1,2,0.0\n1,1,2,0.7\n")
    assert error_of(read_tracks, p).startswith(
        f"{p}:2: time: frame 2 at 0.5 s is not after frame 1 at 0.7 s"
    )


def test_a_root_without_rows_or_only_weight_0_rows_gets_its_own_message(tmp_path, capsys):
    (tmp_path / "c.toml").write_text(ARM)
    no_root = "frame,marker,x,y\n0,e,100,160\n0,w,130,200\n"
    zero = "frame,marker,x,y,weight\n0,s,100,100,0\n0,e,100,160,1\n0,w,130,200,1\n"
    for text, says in ((no_root, "'s' has no rows in the tracks"), (zero, "all have weight 0")):
        (tmp_path / "t.csv").write_text(text)
        code = main(["solve", str(tmp_path / "t.csv"), "-c", str(tmp_path / "c.toml"), "-o",
                     str(tmp_path / "o.csv")])  # fmt: skip
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and says in err[0], err


def test_the_poses_reader_refuses_an_empty_marker_and_part_of_a_point(tmp_path):
    path = tmp_path / "truth.csv"
    for body, says in (
        ("0,,0,0,0\n", "truth.csv:2: marker: empty name"),
        ("0,s,0,0,0\n0,e,0.1,,0.2\n", "truth.csv:3: Y: missing where the others are given"),
    ):
        path.write_text("frame,marker,X,Y,Z\n" + body)
        with pytest.raises(InputError) as err:
            read_poses(path)
        assert says in str(err.value)
    path.write_text("frame,marker,X,Y,Z\n0,s,0,0,0\n0,e,,,\n")  # not reconstructed: fine
    assert np.isnan(read_poses(path).xyz[0, 1]).all()


# --- numbers as CSV writes them ------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        # Python's int() and float() take underscores and other scripts' digits: frame
        # 1_0 was read as 10, x 4_51.823 as 451.823, a full-width 1 as 1
        ("frame,marker,x,y\n1_0,s,1,2\n", "2: frame: not an integer: '1_0' (plain decimal"),
        ("frame,marker,x,y\n\uff11,s,1,2\n", "2: frame: not an integer: '\uff11' (plain"),
        ("frame,marker,x,y\n0,s,4_51.823,2\n", "2: x: not a number: '4_51.823' (plain"),
        ("frame,marker,x,y\n0,s,1,\u0663\n", "2: y: not a number: '\u0663' (plain"),
        ("frame,s_x,s_y\n0,1_0,2\n", "2: s_x: not a number: '1_0'"),
        ("frame,marker,x,y,time\n0,s,1,2,0_1\n", "2: time: not a number: '0_1'"),
        ("frame,marker,x,y\n0,s,1e999,2\n", "2: x: not a finite number: '1e999'"),
        # NaN in a weight read as full weight, in a time as none, while inf was refused
        ("frame,marker,x,y,weight\n0,s,1,2,nan\n", "2: weight: not a number: 'nan' (an empty"),
        ("frame,s_x,s_y,s_weight\n0,1,2,NaN\n", "2: s_weight: not a number: 'NaN'"),
        (
            "scorer,n,n,n\nbodyparts,a,a,a\ncoords,x,y,likelihood\n0,1,2,nan\n",
            "4: a likelihood: not a number: 'nan'",
        ),
        ("frame,marker,x,y,time\n0,s,1,2,nan\n", "2: time: not a number: 'nan' (an empty"),
        ("frame,s_x,s_y,time\n0,1,2,nan\n", "2: time: not a number: 'nan'"),
    ],
)
def test_numbers_only_in_spellings_csv_tools_write(tmp_path, text, message):
    p = write(tmp_path, text)
    assert error_of(read_tracks, p).startswith(f"{p}:{message}")


def test_common_spellings_of_numbers_are_read(tmp_path):
    text = (
        "frame,marker,x,y,time,weight\n"
        "+0,s,1.5e2,-3,0,1\n"
        "1e0,s,.5,7.,0.1,\n"  # an empty weight is full weight
        "2.0,s,nan,NaN,,nan\n"  # a missing point's every cell as numpy writes them
    )
    t = read_tracks(write(tmp_path, text))
    np.testing.assert_array_equal(t.frames, [0, 1, 2])
    np.testing.assert_array_equal(t.uv[:2, 0], [[150.0, -3.0], [0.5, 7.0]])
    np.testing.assert_array_equal(t.weight[:, 0], [1, 1, 0])


def test_poses_refuse_python_only_spellings_too(tmp_path):
    p = write(tmp_path, "frame,marker,X,Y,Z\n0,s,0_1,0,0\n")
    assert error_of(read_poses, p).startswith(f"{p}:2: X: not a number: '0_1'")
