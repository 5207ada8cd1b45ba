"""The 3D result CSV (INTERFACE.md): frame,marker,X,Y,Z metres, empty where unknown."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model import Poses
from .atomic import atomic_text
from .tracks import _data_rows, _float, _frame, _header, _header_index, _read_rows


def write_poses(path: str | Path, poses: Poses) -> None:
    """Write ``poses`` atomically; NaN becomes an empty cell, extra columns follow Z."""
    if not isinstance(poses, Poses):
        raise TypeError(
            f"write_poses(path, poses): poses must be a posefit.Poses (a result's "
            f"result.poses), got {type(poses).__name__}"
        )
    extras = list(poses.extra)
    with atomic_text(path) as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["frame", "marker", "X", "Y", "Z", *extras])
        for i, f in enumerate(poses.frames):
            for m, name in enumerate(poses.markers):
                cells = [_cell(v) for v in poses.xyz[i, m]]
                cells += [_cell(poses.extra[e][i, m]) for e in extras]
                w.writerow([int(f), name, *cells])


def _cell(value: float) -> str:
    if not math.isfinite(value):
        return ""
    text = f"{value:.7f}"
    return text[1:] if text == "-0.0000000" else text  # no signed zeros from rounding


def read_poses(path: str | Path) -> Poses:
    """Read a 3D result file (e.g. ground truth for ``posefit compare --truth``)."""
    path = Path(path)
    rows = _read_rows(path)
    top = _header_index(rows)
    if top is None:
        raise InputError("empty file: expected the header frame,marker,X,Y,Z", path=path)
    header = _header(rows[top])
    for c in ("frame", "marker", "X", "Y", "Z"):
        if c not in header:
            raise InputError(
                f"missing column {c!r}: expected frame,marker,X,Y,Z",
                path=path,
                where=str(top + 1),
            )
    i_f, i_m, i_x, i_y, i_z = (header.index(c) for c in ("frame", "marker", "X", "Y", "Z"))
    markers: list[str] = []
    values: dict[tuple[int, str], tuple[float, float, float]] = {}
    for n, row in _data_rows(path, rows[top + 1 :], len(header), start=top + 2):
        f = _frame(row[i_f], path, n)
        name = row[i_m].strip()
        if not name:
            raise InputError("marker: empty name", path=path, where=str(n))
        if name not in markers:
            markers.append(name)
        if (f, name) in values:
            # as the tracks reader: which of two rows is the truth is not the reader's guess
            raise InputError(f"marker {name!r} appears twice in frame {f}", path=path, where=str(n))
        point = tuple(_float(row[i], path, n, c) for i, c in ((i_x, "X"), (i_y, "Y"), (i_z, "Z")))
        missing = [c for c, v in zip("XYZ", point, strict=True) if np.isnan(v)]
        if missing and len(missing) < 3:
            # a point is all three or none (not reconstructed): part of one is a cut-off row
            raise InputError(
                f"{', '.join(missing)}: missing where the others are given (a point needs all "
                "three, or none where it was not reconstructed)",
                path=path,
                where=str(n),
            )
        values[(f, name)] = point
    if not values:
        raise InputError("no data rows", path=path)
    frames = np.array(sorted({f for f, _ in values}), dtype=int)
    xyz = np.full((len(frames), len(markers), 3), np.nan)
    row_of = {f: i for i, f in enumerate(frames)}
    col_of = {m: j for j, m in enumerate(markers)}
    for (f, name), v in values.items():
        xyz[row_of[f], col_of[name]] = v
    return Poses(tuple(markers), frames, xyz)
