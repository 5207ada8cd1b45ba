"""Marker names with a "/" or spaces in a rerun recording: one entity path part each, and no
warnings of rerun's own on standard error."""

from __future__ import annotations

import pytest
from rerun.chunk import RrdReader

from posefit.cli import main

CONFIG = """root = "shoulder"
[[segments]]
parent = "shoulder"
child = "r/elbow"
length = 0.3
[[segments]]
parent = "r/elbow"
child = 'r wrist "x"'
length = 0.25
[camera]
scale = 100.0
"""


@pytest.fixture
def slashed(tmp_path):
    from test_cli_unseen import arm_rows

    rows = arm_rows(10).replace(",s,", ",shoulder,").replace(",e,", ",r/elbow,")
    rows = rows.replace(",w,", ',"r wrist ""x""",')
    tracks, config = tmp_path / "t.csv", tmp_path / "c.toml"
    tracks.write_text(rows)
    config.write_text(CONFIG)
    return tracks, config


def entity_paths(path) -> set[str]:
    return {str(chunk.entity_path) for chunk in RrdReader(path).stream()}


@pytest.mark.parametrize("command", ["solve", "compare"])
def test_odd_marker_names_are_one_entity_part_each(slashed, tmp_path, capfd, command):
    tracks, config = slashed
    if command == "solve":
        rrd = tmp_path / "out.rrd"
        argv = ["solve", str(tracks), "-c", str(config), "--method", "naive", "--rrd", str(rrd)]
        argv += ["-o", str(tmp_path / "out.csv")]
    else:
        rrd = tmp_path / "cf" / "compare.rrd"
        argv = ["compare", str(tracks), "-c", str(config), "-o", str(tmp_path / "cf")]
    assert main(argv) == 0
    err = capfd.readouterr().err
    assert "WARN" not in err and "\x1b[" not in err, err
    alpha = sorted(p for p in entity_paths(rrd) if p.startswith("/plots/alpha/naive/"))
    # two segments, two entities directly under the method (not r/elbow-... split in two)
    assert len(alpha) == 2, alpha
    assert all(p.count("/") - p.count("\\/") == 4 for p in alpha), alpha
