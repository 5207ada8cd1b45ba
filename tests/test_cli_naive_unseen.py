"""The naive method says where it left markers empty because they were unseen, as the fit
does (the README promises a warning for whatever is left empty)."""

from __future__ import annotations

import numpy as np

from posefit.cli import main
from posefit.io import read_poses
from test_cli_errors import ARM
from test_cli_unseen import arm_rows


def solve_naive(tmp_path, capsys, rows: str) -> tuple[str, np.ndarray]:
    tracks, config, out = tmp_path / "t.csv", tmp_path / "c.toml", tmp_path / "out.csv"
    tracks.write_text(rows)
    config.write_text(ARM)
    code = main(["solve", str(tracks), "-c", str(config), "--method", "naive", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 0, err
    return err, read_poses(out).xyz


def test_naive_warns_of_the_marker_frames_it_left_empty_unseen(tmp_path, capsys):
    # the elbow's row of frame 3 absent (the wrist beyond it is then empty too), the
    # wrist of frame 7 weight 0
    rows = arm_rows(12, wrist_weight=lambda f: 0 if f == 7 else 1).splitlines()
    rows = [r for r in rows if not r.startswith("3,e,")]
    err, xyz = solve_naive(tmp_path, capsys, "\n".join(rows) + "\n")
    empty = ~np.isfinite(xyz).all(axis=-1)
    assert empty.sum() == 3
    assert "posefit: warning: 3 marker-frame(s) unseen, or beyond a marker unseen" in err


def test_naive_says_nothing_more_where_all_is_seen_or_never_seen(tmp_path, capsys):
    err, _ = solve_naive(tmp_path, capsys, arm_rows(12))
    assert "unseen" not in err
    err, _ = solve_naive(tmp_path, capsys, arm_rows(12, wrist_weight=lambda f: 0))
    assert "never seen: w" in err and "marker-frame(s) unseen" not in err
