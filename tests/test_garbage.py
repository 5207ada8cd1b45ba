"""Property: whatever bytes a user feeds in, the readers answer with a PosefitError or data,
never another exception."""

from __future__ import annotations

import contextlib
import tomllib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from posefit.config import load_config, parse_config
from posefit.errors import PosefitError
from posefit.io import read_tracks

FAST = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

csv_cell = st.one_of(
    st.sampled_from(
        ["", "0", "1.5", "-3", "nan", "inf", "x", "a_x", "frame", "marker", '"', "1e400"]
    ),
    st.text(max_size=6),
)
csv_text = st.lists(st.lists(csv_cell, min_size=1, max_size=6), max_size=6).map(
    lambda rows: "\n".join(",".join(r) for r in rows)
)
headers = st.sampled_from(
    [
        "frame,marker,x,y",
        "frame,marker,x,y,weight,time",
        "frame,a_x,a_y",
        "scorer,s\nbodyparts,a\ncoords,x",
    ]
)


@FAST
@given(data=st.binary(max_size=200))
def test_tracks_from_random_bytes(tmp_path, data):
    p = tmp_path / "t.csv"
    p.write_bytes(data)
    with contextlib.suppress(PosefitError):
        read_tracks(p)


@FAST
@given(header=headers, body=csv_text)
def test_tracks_from_random_csv(tmp_path, header, body):
    p = tmp_path / "t.csv"
    p.write_text(header + "\n" + body, encoding="utf-8")
    try:
        tracks = read_tracks(p)
    except PosefitError:
        return
    assert tracks.uv.shape == (len(tracks.frames), len(tracks.markers), 2)


toml_value = st.recursive(
    st.one_of(st.integers(-3, 3), st.floats(allow_nan=True), st.text(max_size=5), st.booleans()),
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)
keys = st.sampled_from(["root", "segments", "camera", "scale", "hints", "naive", "fit", "x"])


@FAST
@given(doc=st.dictionaries(keys, toml_value, max_size=5))
def test_config_from_random_documents(doc):
    with contextlib.suppress(PosefitError):
        parse_config(doc, source="c.toml")


@FAST
@given(data=st.binary(max_size=120))
def test_config_from_random_bytes(tmp_path, data):
    p = tmp_path / "c.toml"
    p.write_bytes(data)
    try:
        load_config(p)
    except PosefitError:
        pass
    except tomllib.TOMLDecodeError as exc:  # pragma: no cover - would be a bug
        raise AssertionError("TOML error escaped") from exc
