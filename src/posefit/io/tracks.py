"""Readers and writer of 2D tracks: the contract's long and wide CSV, DeepLabCut's CSV.

All readers return :class:`posefit.model.Tracks` with markers in order of first appearance.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model import Tracks
from .atomic import atomic_text
from .files import read_input

log = logging.getLogger("posefit")


def read_tracks(path: str | Path) -> Tracks:
    """Read a tracks file, detecting its layout from the header (long, wide or DeepLabCut)."""
    path = Path(path)
    rows = _read_rows(path)
    top = _header_index(rows)
    if top is None:
        raise InputError("empty file: expected a header such as frame,marker,x,y", path=path)
    line = top + 1
    header = _header(rows[top])
    lowered = [h.lower() for h in header]
    if lowered and lowered[0] == "scorer":
        return _read_dlc(path, rows[top:], line)
    if "marker" in lowered:
        _no_duplicate_columns(path, lowered, line=line)
        return _read_long(path, header, rows[top + 1 :], line)
    if any(h.endswith("_x") for h in lowered):
        _no_duplicate_columns(path, header, [_wide_key(h) for h in header], line=line)
        return _read_wide(path, header, rows[top + 1 :], line)
    for sep, name in ((";", "semicolons"), ("\t", "tabs"), ("|", "bars")):
        if len(header) == 1 and sep in header[0]:
            raise InputError(
                f"columns separated by {name}: posefit reads comma-separated files "
                "(frame,marker,x,y with a dot as the decimal mark)",
                path=path,
                where=str(line),
            )
    raise InputError(
        "header is neither the long layout (frame,marker,x,y), the wide one "
        "(frame,<marker>_x,<marker>_y,...) nor DeepLabCut's (scorer/bodyparts/coords)",
        path=path,
        where=str(line),
    )


def _read_rows(path: Path) -> list[list[str]]:
    raw = read_input(path, what="CSV file")
    if b"\x00" in raw:
        raise InputError("binary data, not a CSV text file", path=path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise InputError("not UTF-8 text", path=path, where=str(line)) from None
    try:
        # Universal newlines: a file with CR-only line ends (old Mac exports) reads too.
        return [row for row in csv.reader(io.StringIO(text, newline=None))]
    except csv.Error as exc:
        raise InputError(f"not a CSV file: {exc}", path=path) from None


def _blank(row: list[str]) -> bool:
    return not any(cell.strip() for cell in row)


def _header_index(rows: list[list[str]]) -> int | None:
    """Index of the header row: the first that is not blank (a blank line before it says
    nothing, and an editor or a script easily leaves one), None for a file of blank lines."""
    return next((k for k, row in enumerate(rows) if not _blank(row)), None)


def _header(row: list[str]) -> list[str]:
    """The column names of a header row, trimmed; empty names at its end are no columns (a
    trailing comma, as spreadsheets write)."""
    names = [h.strip() for h in row]
    while len(names) > 1 and not names[-1]:
        names.pop()
    return names


def _data_rows(
    path: Path, rows: list[list[str]], n_fields: int, *, start: int
) -> Iterator[tuple[int, list[str]]]:
    """(line number, row) for each non-blank row, checking it has ``n_fields`` fields. Empty
    fields past those are dropped (a trailing comma); any other surplus is refused, not cut
    off: with decimal commas (``261,1``) what is left would be wrong numbers."""
    for n, row in enumerate(rows, start=start):
        if _blank(row):
            continue
        if len(row) > n_fields and not any(cell.strip() for cell in row[n_fields:]):
            row = row[:n_fields]
        if len(row) != n_fields:
            hint = ""
            if len(row) > n_fields and _decimal_commas(row, n_fields):
                hint = " (decimal commas? numbers need a dot as the decimal mark: 261.1)"
            raise InputError(
                f"{len(row)} fields where the header has {n_fields}{hint}",
                path=path,
                where=str(n),
            )
        yield n, row


def _decimal_commas(row: list[str], n_fields: int) -> bool:
    """Whether ``row`` looks like numbers written with decimal commas, each split in two by
    the CSV: no number has a dot (a decimal-comma file has none, a stray extra column sits
    beside dotted numbers) and there are integers enough to pair up into the surplus."""
    cells = [cell.strip().lstrip("+-") for cell in row]
    if any("." in cell and cell.replace(".", "", 1).isdigit() for cell in cells):
        return False
    return sum(cell.isdigit() for cell in cells) >= 2 * (len(row) - n_fields)


# far beyond any image; squares of larger values overflow on the way (1e300 px: inf)
MAX_COORDINATE = 1e9


# A number as CSV from any tool writes it: ASCII digits, an optional sign, decimal point and
# exponent (-3, 451.8, .5, 1.5e2). Python's float() also takes "1_0" (as 10) and other
# scripts' digits ("１"): no other reader does, so they are slips, not numbers.
_NUMBER = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?", re.ASCII)


def _parse_number(
    cell: str, path: Path, line: int, column: str, *, frame: bool = False, empty: str = ""
) -> float:
    """The finite number in the stripped, non-empty ``cell``, refusing Python-only
    spellings, NaN and infinities; ``frame``: the message asks for an integer; ``empty``:
    what an empty cell of the column means, said where the cell is NaN."""
    what, like = ("an integer", "12") if frame else ("a number", "-3, 451.8 or 1.5e2")
    if _NUMBER.fullmatch(cell):
        value = float(cell)
        if math.isfinite(value):
            return value
        # 1e999: beyond a float, read as inf
        raise InputError(f"{column}: not a finite number: {cell!r}", path=path, where=str(line))
    try:
        value = float(cell)
    except ValueError:
        raise InputError(f"{column}: not {what}: {cell!r}", path=path, where=str(line)) from None
    if math.isnan(value):
        raise InputError(
            f"{column}: not {what}: {cell!r}" + (f" (an empty cell is {empty})" if empty else ""),
            path=path,
            where=str(line),
        )
    if math.isinf(value):
        raise InputError(f"{column}: not a finite number: {cell!r}", path=path, where=str(line))
    raise InputError(
        f"{column}: not {what}: {cell!r} (plain decimal numbers only, such as {like}: no "
        "underscores, ASCII digits)",
        path=path,
        where=str(line),
    )


def _float(
    cell: str, path: Path, line: int, column: str, pixel: bool = False, empty: str = ""
) -> float:
    """A number, or NaN for an empty cell; "nan" too unless ``empty`` says what an empty
    cell of the column means (numpy writes a missing coordinate as "nan", but a NaN weight
    or time was read as full weight or no time while inf was refused); ``pixel``: a
    coordinate, refused beyond ``MAX_COORDINATE``."""
    cell = cell.strip()
    if cell == "" or (not empty and cell.lower() == "nan"):
        return math.nan
    value = _parse_number(cell, path, line, column, empty=empty)
    if pixel and abs(value) > MAX_COORDINATE:
        raise InputError(
            f"{column}: {cell!r} is no pixel coordinate (beyond {MAX_COORDINATE:g} px)",
            path=path,
            where=str(line),
        )
    return value


def _point(
    row: list[str], jx: int, jy: int, path: Path, line: int, names: tuple[str, str]
) -> tuple[float, float]:
    """The pixel point in columns ``jx``, ``jy`` (called ``names``), NaN for a missing
    observation; half a point is refused: it is a slip or a cut-off file, not a marker
    unseen, and read as missing it would hide the fault."""
    x = _float(row[jx], path, line, names[0], pixel=True)
    y = _float(row[jy], path, line, names[1], pixel=True)
    if math.isnan(x) != math.isnan(y):
        given, lost = names if math.isnan(y) else names[::-1]
        raise InputError(
            f"{lost}: missing where {given} is given: a point needs both "
            "(neither, for a missing observation)",
            path=path,
            where=str(line),
        )
    return x, y


MAX_FRAME = 2**31 - 1  # frame numbers are stored as int64; beyond this a float loses digits


def _frame(cell: str, path: Path, line: int) -> int:
    """A frame number: a whole number >= 0, spelled as any number is (1, +1, 1e0, 1.0)."""
    cell = cell.strip()
    if not _NUMBER.fullmatch(cell):
        _parse_number(cell, path, line, "frame", frame=True)  # raises, saying why
    value = float(cell)
    if not value.is_integer() or value < 0:
        raise InputError(
            f"frame: must be an integer >= 0, got {cell!r}", path=path, where=str(line)
        )
    if value > MAX_FRAME:
        raise InputError(
            f"frame: too large, at most {MAX_FRAME}, got {cell!r}", path=path, where=str(line)
        )
    return int(value)


def _no_duplicate_columns(
    path: Path, names: list[str], keys: list[str] | None = None, *, line: int
) -> None:
    """Refuse two columns of one key (``keys[k]`` is how ``names[k]`` is read; default: the
    name itself) in the header at ``line``."""
    first: dict[str, str] = {}
    for name, key in zip(names, names if keys is None else keys, strict=True):
        if name and key in first:
            also = "" if first[key] == name else f" (as {first[key]!r}, read in any case)"
            raise InputError(
                f"column {name!r} appears twice in the header{also}", path=path, where=str(line)
            )
        first.setdefault(key, name)


_WIDE_SUFFIXES = ("_x", "_y", "_weight")


def _wide_key(column: str) -> str:
    """How the wide layout reads a column name: the marker's name as written, its suffix
    (and any other column's name) in any case."""
    for suffix in _WIDE_SUFFIXES:
        if column.lower().endswith(suffix) and len(column) > len(suffix):
            return column[: -len(suffix)] + suffix
    return column.lower()


def _weight(cell: str, path: Path, line: int, column: str, point_given: bool = True) -> float:
    """A confidence in 0..1; an empty cell is full weight. "nan" is refused beside a given
    point, taken beside a missing one (numpy writes a missing row's every cell so)."""
    w = _float(cell, path, line, column, empty="full weight" if point_given else "")
    if math.isnan(w):
        return 1.0
    if not 0.0 <= w <= 1.0:
        raise InputError(f"{column}: must lie in 0..1, got {cell!r}", path=path, where=str(line))
    return w


def _assemble(
    path: Path,
    markers: list[str],
    obs: dict[tuple[int, int], tuple[float, float, float]],
    times: dict[int, tuple[float, int]],
) -> Tracks:
    """Tracks of ``obs`` ((frame, marker) -> x, y, weight) and ``times`` (frame -> its time and
    the line that gave it)."""
    if not obs:
        raise InputError("no data rows: the file has a header but no frames", path=path)
    frames = np.array(sorted({f for f, _ in obs}), dtype=int)
    row = {f: i for i, f in enumerate(frames)}
    uv = np.full((len(frames), len(markers), 2), np.nan)
    weight = np.zeros((len(frames), len(markers)))
    for (f, m), (x, y, w) in obs.items():
        if math.isnan(x) or math.isnan(y):
            continue
        uv[row[f], m] = (x, y)
        weight[row[f], m] = w
    time = None
    if times:
        time = np.array([times.get(f, (math.nan, 0))[0] for f in frames])
        if np.isnan(time).any():
            time = None
            log.warning("%s: the time column is not given for every frame: ignored", path)
        elif np.any(np.diff(time) <= 0):
            k = int(np.argmax(np.diff(time) <= 0)) + 1
            (t0, _), (t1, line) = times[frames[k - 1]], times[frames[k]]
            raise InputError(
                f"time: frame {frames[k]} at {t1} s is not after frame {frames[k - 1]} at "
                f"{t0} s (the time must increase with the frame number)",
                path=path,
                where=str(line),
            )
    return Tracks(tuple(markers), frames, uv, weight, time, str(path))


def _column(header_lower: list[str], name: str) -> int | None:
    return header_lower.index(name) if name in header_lower else None


def _read_long(path: Path, header: list[str], body: list[list[str]], line: int) -> Tracks:
    lowered = [h.lower() for h in header]
    for required in ("frame", "marker", "x", "y"):
        if required not in lowered:
            raise InputError(
                f"missing column {required!r}: the long layout is frame,marker,x,y",
                path=path,
                where=str(line),
            )
    i_f, i_m, i_x, i_y = (lowered.index(c) for c in ("frame", "marker", "x", "y"))
    i_t, i_w = _column(lowered, "time"), _column(lowered, "weight")
    known = {"frame", "marker", "x", "y", "time", "weight"}
    ignored = [h for h in header if h and h.lower() not in known]
    if ignored:
        # e.g. a detector's "likelihood": only a column named weight is read as confidence
        log.warning("%s: columns not read as tracks: %s", path, ", ".join(ignored))
    markers: list[str] = []
    index: dict[str, int] = {}
    obs: dict[tuple[int, int], tuple[float, float, float]] = {}
    times: dict[int, tuple[float, int]] = {}
    for n, row in _data_rows(path, body, len(header), start=line + 1):
        frame = _frame(row[i_f], path, n)
        name = row[i_m].strip()
        if not name:
            raise InputError("marker: empty name", path=path, where=str(n))
        if name not in index:
            index[name] = len(markers)
            markers.append(name)
        key = (frame, index[name])
        if key in obs:
            raise InputError(
                f"marker {name!r} appears twice in frame {frame}",
                path=path,
                where=str(n),
            )
        x, y = _point(row, i_x, i_y, path, n, ("x", "y"))
        w = 1.0 if i_w is None else _weight(row[i_w], path, n, "weight", not math.isnan(x))
        obs[key] = (x, y, w)
        if i_t is not None:
            t = _float(row[i_t], path, n, "time", empty="no time given")
            if not math.isnan(t):
                if frame in times and times[frame][0] != t:
                    raise InputError(
                        f"time: frame {frame} has two times ({times[frame][0]} and {t})",
                        path=path,
                        where=str(n),
                    )
                times.setdefault(frame, (t, n))
    return _assemble(path, markers, obs, times)


def _read_wide(path: Path, header: list[str], body: list[list[str]], line: int) -> Tracks:
    lowered = [h.lower() for h in header]
    if "frame" not in lowered:
        raise InputError("missing column 'frame' in the wide layout", path=path, where=str(line))
    i_f, i_t = lowered.index("frame"), _column(lowered, "time")
    markers, cols = [], []

    def column_of(name: str, suffix: str) -> int | None:
        # suffixes in any case, as the long layout's header (elbow_X read as no column, and
        # the file as one with "no data rows"); the marker's name as written
        hits = [k for k, h in enumerate(header) if h[: len(name)] == name
                and h[len(name):].lower() == suffix]  # fmt: skip
        return hits[0] if hits else None

    for j, h in enumerate(header):
        if h[-2:].lower() == "_x":
            name = h[:-2]
            jy = column_of(name, "_y")
            if jy is None:
                raise InputError(
                    f"column {h!r} has no {name}_y beside it", path=path, where=str(line)
                )
            cols.append((j, jy, column_of(name, "_weight")))
            markers.append(name)
        elif h[-2:].lower() == "_y" and column_of(h[:-2], "_x") is None:
            # as a missing _y: the marker's track would silently go
            raise InputError(
                f"column {h!r} has no {h[:-2]}_x beside it", path=path, where=str(line)
            )
    used = {i_f, i_t} | {c for trio in cols for c in trio}
    ignored = [h for j, h in enumerate(header) if j not in used]
    if ignored:
        log.warning("%s: columns not read as tracks: %s", path, ", ".join(ignored))
    obs: dict[tuple[int, int], tuple[float, float, float]] = {}
    times: dict[int, tuple[float, int]] = {}
    seen: set[int] = set()
    for n, row in _data_rows(path, body, len(header), start=line + 1):
        frame = _frame(row[i_f], path, n)
        if frame in seen:
            raise InputError(f"frame {frame} appears twice", path=path, where=str(n))
        seen.add(frame)
        for m, (jx, jy, jw) in enumerate(cols):
            x, y = _point(row, jx, jy, path, n, (header[jx], header[jy]))
            w = 1.0 if jw is None else _weight(row[jw], path, n, header[jw], not math.isnan(x))
            obs[(frame, m)] = (x, y, w)
        if i_t is not None:
            t = _float(row[i_t], path, n, "time", empty="no time given")
            if not math.isnan(t):
                times.setdefault(frame, (t, n))
    return _assemble(path, markers, obs, times)


def _read_dlc(path: Path, rows: list[list[str]], line: int) -> Tracks:
    """DeepLabCut's CSV, ``rows`` from its first header row, which is at ``line``."""

    def first(k: int) -> str:  # a blank line reads as a row of no cells
        return rows[k][0].strip().lower() if len(rows) > k and rows[k] else ""

    if first(1) != "bodyparts" or len(rows) < 3:
        if first(1) == "individuals":
            raise InputError(
                "multi-animal DeepLabCut files are not supported: export one individual",
                path=path,
                where=str(line + 1),
            )
        raise InputError(
            "DeepLabCut CSV needs three header rows: scorer, bodyparts, coords",
            path=path,
            where=str(line + 1),
        )
    parts, coords = rows[1], rows[2]
    if first(2) != "coords":
        raise InputError(
            "third header row must start with 'coords'", path=path, where=str(line + 2)
        )
    markers: list[str] = []
    cols: dict[str, dict[str, int]] = {}
    for j in range(1, len(parts)):
        name, coord = (
            parts[j].strip(),
            coords[j].strip().lower() if j < len(coords) else "",
        )
        if name not in cols:
            cols[name] = {}
            markers.append(name)
        cols[name][coord] = j
    for name in markers:
        if not {"x", "y"} <= set(cols[name]):
            raise InputError(
                f"bodypart {name!r} lacks an x or y column", path=path, where=str(line + 2)
            )
    obs: dict[tuple[int, int], tuple[float, float, float]] = {}
    for n, row in _data_rows(path, rows[3:], len(parts), start=line + 3):
        label = row[0].strip()
        # DeepLabCut indexes rows by frame number, or by image path for labelled frames.
        frame = _frame(label, path, n) if label.isdigit() else n - (line + 3)
        if (frame, 0) in obs:
            raise InputError(f"frame {frame} appears twice", path=path, where=str(n))
        for m, name in enumerate(markers):
            c = cols[name]
            x, y = _point(row, c["x"], c["y"], path, n, (f"{name} x", f"{name} y"))
            w = (
                _weight(row[c["likelihood"]], path, n, f"{name} likelihood", not math.isnan(x))
                if "likelihood" in c
                else 1.0
            )
            obs[(frame, m)] = (x, y, w)
    return _assemble(path, markers, obs, {})


def write_tracks(path: str | Path, tracks: Tracks) -> None:
    """Write ``tracks`` in the contract's long layout (with ``time``/``weight`` when known)."""
    with atomic_text(path) as fh:
        w = csv.writer(fh, lineterminator="\n")
        header = ["frame", "marker", "x", "y"]
        if tracks.time is not None:
            header.append("time")
        header.append("weight")
        w.writerow(header)
        for i, f in enumerate(tracks.frames):
            for m, name in enumerate(tracks.markers):
                x, y = tracks.uv[i, m]
                if not (np.isfinite(x) and np.isfinite(y)):
                    continue
                row = [int(f), name, f"{x:.3f}", f"{y:.3f}"]
                if tracks.time is not None:
                    row.append(f"{tracks.time[i]:.6f}")
                row.append(f"{tracks.weight[i, m]:.3f}")
                w.writerow(row)
