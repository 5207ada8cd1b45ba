"""Skeleton and camera TOML -> :class:`posefit.model.Config`, with errors naming the key."""

from __future__ import annotations

import dataclasses
import logging
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar, get_args

import numpy as np

from .errors import ConfigError
from .io.files import read_input
from .model import (
    CAMERA_BOUNDS,
    DISTORTION_COUNTS,
    MAX_VALUE,
    Camera,
    Config,
    Hint,
    RootMotion,
    ScaleSource,
    ScaleSpec,
    Segment,
    Skeleton,
    bound_problem,
)
from .skeleton import make_skeleton

log = logging.getLogger("posefit")

# Tables kept verbatim for the stage that owns them (each validates its own keys).
OPTION_TABLES = ("naive", "fit", "limits", "track")
_TOP_KEYS = {"root", "segments", "camera", "scale", "hints", *OPTION_TABLES}
_CAMERA_KEYS = {
    "model", "scale", "fx", "fy", "cx", "cy", "root_depth", "distortion", "image_size"
}  # fmt: skip
# a focal length this many times smaller than the principal point's distance from the
# image corner at the origin is a field of view near 180 deg: focal lengths in mm, not px
TINY_FOCAL = 10.0
TANGENTIAL_MAX = 0.05  # |p1|, |p2| beyond this are no lens's (phones: below 0.01)
_SCALE_KEYS = {"source", "segment", "frame", "points", "distance", "root_motion"}
_ROOT_MOTIONS = get_args(RootMotion)
_SCALE_SOURCES = get_args(ScaleSource)


def load_config(path: str | Path) -> Config:
    """Read and validate a skeleton/camera TOML file (format: INTERFACE.md)."""
    path = Path(path)
    return parse_config(_read_toml(path, "TOML config"), source=str(path))


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    raw = read_input(path, what=what, error=ConfigError)
    try:
        # utf-8-sig: an editor's byte-order mark read as "Invalid statement" at line 1
        return tomllib.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise ConfigError("not a text file (TOML must be UTF-8)", path=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", path=path) from None


def add_hints_file(
    config: Config, path: str | Path, given_in: Sequence[str] | None = None
) -> Config:
    """``config`` with the ``[[hints]]`` of the TOML file ``path`` added (a file holding only
    hints, such as the one ``posefit solve --suggest-hints`` writes and a user corrects). A
    hint contradicting one of the config's, or another key than ``hints``, is refused;
    ``given_in``: per hint of ``config``, the file it came from, for that message (default:
    the config's own)."""
    path = Path(path)
    data = _read_toml(path, "hints TOML")

    def fail(where: str, message: str) -> ConfigError:
        return ConfigError(message, path=path, where=where)

    unknown = sorted(set(data) - {"hints"})
    if unknown:
        raise fail(unknown[0], "unknown key; a hints file holds only [[hints]] tables")
    markers, root = config.skeleton.markers, config.skeleton.root
    added = _hints(data.get("hints", []), markers, root, fail)
    # each list is consistent on its own: a contradiction pairs one of each
    clash = first_contradiction(config.hints + added)
    if clash is not None:
        a, b, frame = clash
        src = given_in[a] if given_in is not None else (config.source or "the config")
        raise fail(
            f"hints[{b - len(config.hints) + 1}]",
            f"contradicts {src}'s hint at {config.hints[a].describe()} for "
            f"{added[b - len(config.hints)].child!r} (frame {frame})",
        )
    return dataclasses.replace(config, hints=config.hints + added)


def parse_config(data: dict[str, Any], *, source: str | None = None) -> Config:
    """Validate a parsed TOML document; ``source`` names the file in messages."""

    def fail(where: str, message: str) -> ConfigError:
        return ConfigError(message, path=source, where=where)

    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise fail(unknown[0], f"unknown key; expected one of {', '.join(sorted(_TOP_KEYS))}")
    root = data.get("root")
    if not isinstance(root, str) or not root.strip():
        raise fail("root", "missing or not a marker name (the point held fixed)")
    if root != root.strip():
        raise fail("root", f"{root!r}: spaces around a marker name (the tracks' are trimmed)")
    segments_raw = data.get("segments", [])
    if not isinstance(segments_raw, list):
        raise fail("segments", "must be an array of tables ([[segments]])")
    segments = []
    for k, seg in enumerate(segments_raw):
        where = f"segments[{k + 1}]"
        if not isinstance(seg, dict):
            raise fail(where, "must be a table with parent, child, length")
        extra = sorted(set(seg) - {"parent", "child", "length", "naive_sign"})
        if extra:
            raise fail(
                f"{where}.{extra[0]}", "unknown key; expected parent, child, length, naive_sign"
            )
        for key in ("parent", "child"):
            if not isinstance(seg.get(key), str) or not seg[key].strip():
                raise fail(f"{where}.{key}", "missing or not a marker name")
            if seg[key] != seg[key].strip():
                raise fail(
                    f"{where}.{key}",
                    f"{seg[key]!r}: spaces around a marker name (the tracks' are trimmed)",
                )
        length = _number(seg.get("length"), f"{where}.length", fail, kind="length")
        segments.append(Segment(seg["parent"], seg["child"], length))
    skeleton = make_skeleton(root, segments, source=source)
    camera = _camera(data.get("camera", {}), fail, source)
    scale = _scale(data.get("scale"), camera, skeleton, fail)
    hints = _hints(data.get("hints", []), skeleton.markers, root, fail)
    options = {name: data[name] for name in OPTION_TABLES if name in data}
    signs = {
        seg["child"]: seg["naive_sign"]
        for seg in segments_raw
        if isinstance(seg, dict) and "naive_sign" in seg
    }
    for k, seg in enumerate(segments_raw):
        if "naive_sign" in seg and seg["naive_sign"] not in ("toward", "away"):
            raise fail(f"segments[{k + 1}].naive_sign", 'must be "toward" or "away"')
    if signs:
        options.setdefault("naive", {})
        options["naive"] = {**options["naive"], "signs": signs}
    return Config(skeleton, camera, scale, hints, options, source)


def _number(
    value: Any, where: str, fail, *, positive: bool = True, kind: str | None = None
) -> float:
    """``value`` as a float: finite, within :data:`MAX_VALUE` in magnitude, positive unless
    ``positive`` is False, and within ``kind``'s bounds (a key of
    :data:`posefit.model.LOWER_BOUNDS`) when given."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(where, f"must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or (positive and value <= 0):
        raise fail(where, f"must be a positive number, got {value!r}")
    problem = (
        bound_problem(value, kind)
        if kind is not None
        else f"{value!r} is out of range (beyond {MAX_VALUE:g})"
        if abs(value) > MAX_VALUE
        else None
    )
    if problem:
        raise fail(where, problem)
    return value


def _camera(table: Any, fail, source: str | None) -> Camera:
    if not isinstance(table, dict):
        raise fail("camera", "must be a table")
    unknown = sorted(set(table) - _CAMERA_KEYS)
    if unknown:
        raise fail(
            f"camera.{unknown[0]}",
            f"unknown key; expected {', '.join(sorted(_CAMERA_KEYS))}",
        )
    model = table.get("model", "orthographic")
    if model not in ("orthographic", "pinhole"):
        raise fail(
            "camera.model",
            f'unknown camera model {model!r}: use "orthographic" or "pinhole"',
        )
    values: dict[str, Any] = {"model": model}
    for key in ("scale", "fx", "fy", "root_depth"):
        if key in table:
            values[key] = _number(table[key], f"camera.{key}", fail, kind=CAMERA_BOUNDS[key])
    for key in ("cx", "cy"):
        if key in table:
            values[key] = _number(table[key], f"camera.{key}", fail, positive=False)
    if model == "pinhole":
        missing = [k for k in ("fx", "fy", "cx", "cy") if k not in values]
        if missing:
            raise fail(
                "camera",
                f"a pinhole camera needs fx, fy, cx, cy (pixels); missing {', '.join(missing)}",
            )
        if "scale" in values:
            raise fail("camera.scale", "a pinhole camera has no scale: give root_depth instead")
    elif "root_depth" in values and "scale" not in values:
        raise fail("camera.root_depth", "an orthographic camera has no root depth: give scale")
    else:
        unused = [k for k in ("fx", "fy", "cx", "cy", "distortion", "image_size") if k in table]
        if unused:
            # Not an error (switching the model back and forth is handy), but no silence:
            # a distortion that is not removed from the tracks is easy to miss.
            log.warning(
                '%s: camera.%s: ignored by an orthographic camera (model = "pinhole" uses it)',
                source or "config",
                ", camera.".join(unused),
            )
    if "distortion" in table:
        dist = table["distortion"]
        if not isinstance(dist, list) or len(dist) not in DISTORTION_COUNTS:
            raise fail(
                "camera.distortion",
                "must be OpenCV's coefficients: 4, 5, 8, 12 or 14 numbers",
            )
        values["distortion"] = tuple(
            _number(d, f"camera.distortion[{i}]", fail, positive=False) for i, d in enumerate(dist)
        )
    if "image_size" in table:
        size = table["image_size"]
        ok = isinstance(size, list) and len(size) == 2
        whole = ok and all(isinstance(v, int) and not isinstance(v, bool) for v in size)
        if not whole or min(size) <= 0:
            raise fail("camera.image_size", "must be [width, height], whole pixels")
        if model == "pinhole":
            values["image_size"] = (int(size[0]), int(size[1]))
    if model == "pinhole":
        _plausible_intrinsics(values, source)
    return Camera(**values)


def _plausible_intrinsics(values: dict[str, Any], source: str | None) -> None:
    """Warn of pinhole intrinsics no camera has: a focal length given in millimetres (fx =
    4.25 with cx = 639.5, a field of view of 178 deg: the fit was 237 mm off, the warnings
    blamed the lengths), tangential coefficients in the radial ones' places."""
    name = source or "config"
    f = min(values["fx"], values["fy"])
    reach = max(abs(values["cx"]), abs(values["cy"]))
    if reach > TINY_FOCAL * f:
        fov = 2 * np.degrees(np.arctan(reach / f))
        log.warning(
            "%s: camera.fx, fy = %g, %g px give a field of view of about %.0f deg: focal "
            "lengths are pixels (mm x image width in px / sensor width in mm; posefit "
            "calibrate measures them)",
            name,
            values["fx"],
            values["fy"],
            fov,
        )
    dist = values.get("distortion", ())
    if len(dist) >= 4 and max(abs(dist[2]), abs(dist[3])) > TANGENTIAL_MAX:
        log.warning(
            "%s: camera.distortion: p1, p2 = %g, %g are far larger than any lens's tangential "
            "terms: the order is k1, k2, p1, p2, k3 (OpenCV's)",
            name,
            dist[2],
            dist[3],
        )


def _scale(table: Any, camera: Camera, skeleton: Skeleton, fail) -> ScaleSpec:
    markers = skeleton.markers
    given = camera.scale is not None or camera.root_depth is not None
    if table is None:
        return ScaleSpec("given" if given else "min_feasible")
    if not isinstance(table, dict):
        raise fail("scale", "must be a table")
    unknown = sorted(set(table) - _SCALE_KEYS)
    if unknown:
        raise fail(
            f"scale.{unknown[0]}",
            f"unknown key; expected {', '.join(sorted(_SCALE_KEYS))}",
        )
    source = table.get("source", "given" if given else "min_feasible")
    if source not in _SCALE_SOURCES:
        raise fail(
            "scale.source",
            f"unknown source {source!r}; expected one of {', '.join(_SCALE_SOURCES)}",
        )
    key = "root_depth" if camera.model == "pinhole" else "scale"
    if source == "given" and not given:
        raise fail("scale.source", f'"given" needs [camera] {key}')
    if source != "given" and given:
        # Two statements of one number: the rule would silently win over the given value.
        raise fail(
            "scale.source",
            f'"{source}" contradicts [camera] {key} (given): use "given", or drop {key}',
        )
    segment = frame = points = distance = None
    if source in ("segment_in_plane", "widest_segment"):
        seg = table.get("segment")
        if not isinstance(seg, list) or len(seg) != 2 or not all(isinstance(m, str) for m in seg):
            raise fail(
                "scale.segment",
                'must name two markers, e.g. ["right_shoulder", "left_shoulder"]',
            )
        for m in seg:
            if m not in markers:
                raise fail("scale.segment", f"marker {m!r} is not in the skeleton")
        if not any({s.parent, s.child} == set(seg) for s in skeleton.segments):
            raise fail("scale.segment", f"{seg[0]!r} and {seg[1]!r} are not joined by a segment")
        segment = (seg[0], seg[1])
    if source == "segment_in_plane":
        f = table.get("frame", 0)
        if isinstance(f, bool) or not isinstance(f, int) or f < 0:
            raise fail("scale.frame", f"must be a frame number (integer >= 0), got {f!r}")
        frame = f
    if source == "reference_distance":
        pts = table.get("points")
        ok = (
            isinstance(pts, list)
            and len(pts) == 2
            and all(isinstance(p, list) and len(p) == 2 for p in pts)
        )
        if not ok:
            raise fail(
                "scale.points",
                "must be two image points [[x1, y1], [x2, y2]] in pixels",
            )
        p = [
            [_number(c, f"scale.points[{i}]", fail, positive=False) for c in pt]
            for i, pt in enumerate(pts)
        ]
        if p[0] == p[1]:
            raise fail("scale.points", "the two points coincide")
        points = ((p[0][0], p[0][1]), (p[1][0], p[1][1]))
        distance = _number(table.get("distance"), "scale.distance", fail, kind="length")
    motion = table.get("root_motion", "auto")
    if motion not in _ROOT_MOTIONS:
        raise fail(
            "scale.root_motion",
            f"unknown value {motion!r}; expected one of {', '.join(_ROOT_MOTIONS)}",
        )
    if motion != "auto" and camera.model != "pinhole":
        raise fail(
            "scale.root_motion",
            "applies to a pinhole camera: the orthographic scale is one number for the "
            "sequence (use the pinhole model for a subject that moves in depth)",
        )
    return ScaleSpec(source, segment, frame, points, distance, motion)


def _hints(items: Any, markers: tuple[str, ...], root: str, fail) -> tuple[Hint, ...]:
    if not isinstance(items, list):
        raise fail("hints", "must be an array of tables ([[hints]])")
    hints: list[Hint] = []
    for k, h in enumerate(items):
        where = f"hints[{k + 1}]"
        if not isinstance(h, dict):
            raise fail(where, "must be a table with frame (or frames), child, depth")
        unknown = sorted(set(h) - {"frame", "frames", "child", "depth"})
        if unknown:
            raise fail(
                f"{where}.{unknown[0]}", "unknown key; expected frame (or frames), child, depth"
            )
        if "frame" in h and "frames" in h:
            raise fail(where, "give frame (one frame) or frames = [first, last], not both")
        last = None
        if "frames" in h:
            span = h["frames"]
            ok = (
                isinstance(span, list)
                and len(span) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in span)
                and span[0] <= span[1]
            )
            if not ok:
                raise fail(
                    f"{where}.frames",
                    "must be [first, last]: two frame numbers (integers >= 0), first <= last, "
                    f"got {span!r}",
                )
            f, last = span
        elif "frame" not in h:
            raise fail(f"{where}.frame", "missing: give frame, or frames = [first, last]")
        else:
            f = h["frame"]
            if isinstance(f, list):
                raise fail(f"{where}.frame", f"one frame number; for a stretch, frames = {f!r}")
            if isinstance(f, bool) or not isinstance(f, int) or f < 0:
                raise fail(f"{where}.frame", f"must be a frame number (integer >= 0), got {f!r}")
        child = h.get("child")
        if child == root:
            raise fail(
                f"{where}.child", f"{child!r} is the root: a hint names a segment by its child"
            )
        if child not in markers:
            raise fail(f"{where}.child", f"{child!r} is not the child of any segment")
        if h.get("depth") not in ("toward", "away"):
            raise fail(f"{where}.depth", 'must be "toward" or "away"')
        hints.append(Hint(f, child, h["depth"], last))
    clash = first_contradiction(hints)
    if clash is not None:
        a, b, frame = clash
        child = hints[b].child
        raise fail(
            f"hints[{b + 1}]", f"contradicts hints[{a + 1}] (frame {frame}, child {child!r})"
        )
    return tuple(hints)


def first_contradiction(hints: Sequence[Hint]) -> tuple[int, int, int] | None:
    """``(a, b, frame)``, ``a < b``: two of ``hints`` that give one segment both depths at
    ``frame`` (the first frame they share), or None. One sweep per child over the hints
    sorted by their first frame: of the earlier hints of the other depth, the one reaching
    farthest overlaps the new one if any does."""
    by_child: dict[str, list[int]] = {}
    for j, h in enumerate(hints):
        by_child.setdefault(h.child, []).append(j)
    found = []
    for idx in by_child.values():
        reach: dict[str, tuple[int, int]] = {}  # depth -> (farthest end so far, its hint)
        for j in sorted(idx, key=lambda j: (hints[j].frame, j)):
            h = hints[j]
            other = reach.get("away" if h.depth == "toward" else "toward")
            if other is not None and other[0] >= h.frame:
                found.append((min(j, other[1]), max(j, other[1]), h.frame))
            mine = reach.get(h.depth)
            if mine is None or h.end > mine[0]:
                reach[h.depth] = (h.end, j)
    return min(found, key=lambda c: (c[1], c[0])) if found else None


T = TypeVar("T")


def parse_options(cls: type[T], table: Any, *, name: str, source: str | None = None) -> T:
    """Build the options dataclass ``cls`` from a config table ``[name]``.

    Unknown keys and values of the wrong type are a :class:`ConfigError` naming ``name.key``.
    """
    if table is None:
        return cls()
    if not isinstance(table, dict):
        raise ConfigError("must be a table", path=source, where=name)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    values = {}
    for key, value in table.items():
        if key not in fields:
            raise ConfigError(
                f"unknown key; expected one of {', '.join(sorted(fields))}",
                path=source,
                where=f"{name}.{key}",
            )
        default = getattr(cls(), key)
        if (
            isinstance(default, bool) != isinstance(value, bool)
            or (isinstance(default, int | float) and not isinstance(value, int | float))
            or (isinstance(default, str) and not isinstance(value, str))
        ):
            like = (
                "true or false (TOML booleans, unquoted)"
                if isinstance(default, bool)
                else f"a value like {default!r}"
            )
            raise ConfigError(
                f"expected {like}, got {value!r}",
                path=source,
                where=f"{name}.{key}",
            )
        problem = _option_number(default, value)
        if problem:
            raise ConfigError(problem, path=source, where=f"{name}.{key}")
        values[key] = float(value) if isinstance(default, float) else value
    return cls(**values)


def _option_number(default: Any, value: Any) -> str | None:
    """Why ``value`` cannot stand for the numeric option whose default is ``default``, or None.

    An option's range is its stage's to check, but no range of an option means infinity (a
    large finite number says "no bound"; inf as a tolerance or a weight solves nothing), and
    NaN fails every comparison a check makes: refused here for all tables alike. A count
    (an int default) must be a TOML integer: 40.5 frames is no window, and a float reaching
    ``range`` is a traceback."""
    if isinstance(default, bool) or not isinstance(default, int | float):
        return None
    if isinstance(default, int) and not isinstance(value, int):
        return f"must be an integer, got {value!r}"
    if not math.isfinite(value):
        return f"must be a finite number, got {value!r}"
    return None


def hints_without_data(config: Config, frames: Any, read: Any = None) -> list[str]:
    """Warnings for the config's hints at frames that ``frames`` (the frame numbers solved)
    lack: most often a typo or a trimmed clip. Both methods say so. ``read``: the tracks'
    frame numbers, where the solver left some frames out (the fit: those before the root's
    first sighting or after its last, or with no marker seen)."""
    have = np.unique(np.asarray(frames, dtype=int))
    tracked = have if read is None else np.unique(np.asarray(read, dtype=int))
    out = []
    for h in config.hints:
        if _any_within(have, h):
            continue
        if _any_within(tracked, h):
            what = "left empty (the root, or every marker, unseen)"
            out.append(f"hint at {h.describe()} ({h.child}): {what} there: not used")
        else:
            what = "no such frame" if h.last is None else "none of them a frame"
            out.append(f"hint at {h.describe()} ({h.child}): {what} with data")
    return out


def _any_within(frames: np.ndarray, hint: Hint) -> bool:
    """Whether any of ``frames`` (sorted) lies within the hint's frames."""
    i = int(np.searchsorted(frames, hint.frame))
    return i < frames.size and frames[i] <= hint.end
