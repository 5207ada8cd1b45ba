"""The data that flows between posefit's stages: frozen dataclasses over numpy arrays.

Conventions, everywhere in posefit:
- image points are pixels, origin at the top-left corner, x right, y down;
- 3D points are metres in the camera's axes as OpenCV has them: X right, Y down, Z along the
  optical axis away from the camera; results are root-relative (the root is at the origin);
- F frames, M markers; marker 0 is the skeleton's root and marker m >= 1 is the child of
  segment m - 1 (see :class:`Skeleton`); a missing value is NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np

TOWARD = "toward"  # the child is nearer the camera than its parent (smaller Z)
AWAY = "away"


def _is_number(v: Any) -> bool:
    """A real number (numpy's too), not a bool."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
        v, (bool, np.bool_)
    )


def _is_whole(v: Any) -> bool:
    """A whole number (numpy's too), not a bool."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


# Far beyond any length (m), focal length, scale or coordinate (px) a config can mean:
# squares of larger values overflow on the way (a length of 1e300 m: warnings from numpy and
# casadi).
MAX_VALUE = 1e9
# The smallest value of each positive quantity a body or a camera can have: (bound, unit,
# why). Far below them the numbers break before any check can say why (a root depth of
# 1e-300 m squared its 1e303 px/m scale into an OverflowError; a scale or a length of 1e-300
# divided by zero in numpy; fx = 1e-300 left no segment "seen"), and nothing real is there:
# the bounds sit orders of magnitude below any real subject, so they refuse only typos and
# unit slips. The config parser (posefit.config) and the objects' checks read these alike.
LOWER_BOUNDS: dict[str, tuple[float, str, str]] = {
    # 0.1 mm: smaller than any marker, let alone a segment between two of them
    "length": (1e-4, "m", "shorter than any segment (lengths are metres)"),
    # 1 mm: nearer than any lens focuses
    "root_depth": (1e-3, "m", "nearer than any lens focuses (depths are metres)"),
    # one pixel per kilometre: no subject is filmed that small
    "scale": (1e-3, "px/m", "a metre a thousandth of a pixel (the scale is px per metre)"),
    # 1 px: a 100 px image would span 178 deg (real lenses: a few hundred px and up)
    "focal": (1.0, "px", "a field of view of 180 deg (focal lengths are pixels)"),
}


def bound_problem(value: float, kind: str) -> str | None:
    """Why the positive finite ``value`` is implausible as a ``kind`` (a key of
    :data:`LOWER_BOUNDS`), or None: below its lower bound, or above :data:`MAX_VALUE`."""
    low, unit, why = LOWER_BOUNDS[kind]
    if value < low:
        return f"{value!r} is out of range: below {low:g} {unit}, {why}"
    if value > MAX_VALUE:
        return f"{value!r} is out of range (beyond {MAX_VALUE:g})"
    return None


@dataclass(frozen=True)
class Segment:
    """A rigid link from ``parent`` to ``child`` marker, ``length`` metres long."""

    parent: str
    child: str
    length: float

    def __post_init__(self) -> None:
        if not (_is_number(self.length) and np.isfinite(self.length)):
            raise ValueError(
                f"Segment {self.parent}-{self.child}: length must be a number of metres, "
                f"got {self.length!r}"
            )
        if self.length <= 0:
            raise ValueError(f"Segment {self.parent}-{self.child}: length must be > 0 m")
        problem = bound_problem(float(self.length), "length")
        if problem:
            raise ValueError(f"Segment {self.parent}-{self.child}: length {problem}")
        object.__setattr__(self, "length", float(self.length))


@dataclass(frozen=True)
class Skeleton:
    """A tree of rigid segments rooted at ``root``, in topological order.

    ``segments[k].child`` is marker ``k + 1``; ``markers[0]`` is the root. Build one with
    :func:`posefit.skeleton.make_skeleton`, which orders and validates the tree.
    """

    root: str
    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        known = {self.root}
        for k, seg in enumerate(self.segments):
            if seg.parent not in known or seg.child in known:
                raise ValueError(
                    f"Skeleton: segments[{k}] {seg.parent}-{seg.child} is out of order "
                    "(each segment's parent must be the root or an earlier child, each child "
                    "new): build the skeleton with posefit.make_skeleton, which orders and "
                    "checks the tree"
                )
            known.add(seg.child)

    @property
    def markers(self) -> tuple[str, ...]:
        return (self.root, *(s.child for s in self.segments))

    @property
    def n_markers(self) -> int:
        return len(self.segments) + 1

    @property
    def lengths(self) -> np.ndarray:
        """(M-1,) segment lengths in metres."""
        return np.array([s.length for s in self.segments], dtype=float)

    @property
    def parents(self) -> np.ndarray:
        """(M-1,) marker index of each segment's parent (children are 1..M-1)."""
        index = {m: i for i, m in enumerate(self.markers)}
        return np.array([index[s.parent] for s in self.segments], dtype=int)

    def index(self, marker: str) -> int:
        return self.markers.index(marker)

    def segment_of(self, child: str) -> int:
        """Index of the segment whose child is ``child``."""
        return self.markers.index(child) - 1


@dataclass(frozen=True)
class Camera:
    """How 3D points (metres, camera axes) map to pixels.

    ``orthographic``: u = u_root + scale * (X - X_root), the same for v/Y; ``scale`` px per
    metre is solved for unless given. ``pinhole``: u = fx X / Z + cx, v = fy Y / Z + cy with the
    root's depth ``root_depth`` (metres) solved for unless given. ``distortion`` holds OpenCV's
    coefficients (k1, k2, p1, p2[, k3, ...]); tracks are undistorted before any solve.
    ``image_size``: (width, height) px of the images the intrinsics were calibrated on, when
    known (``posefit track`` checks a video against it).
    """

    model: Literal["orthographic", "pinhole"] = "orthographic"
    scale: float | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    root_depth: float | None = None
    distortion: tuple[float, ...] = ()
    image_size: tuple[int, int] | None = None  # (width, height) px the intrinsics are for

    def __post_init__(self) -> None:
        if self.model not in ("orthographic", "pinhole"):
            raise ValueError(
                f"Camera: model must be 'orthographic' or 'pinhole', got {self.model!r}"
            )
        for key in ("scale", "fx", "fy", "root_depth"):
            v = getattr(self, key)
            if v is not None and not (_is_number(v) and np.isfinite(v) and v > 0):
                raise ValueError(f"Camera: {key} must be a positive number, got {v!r}")
            problem = None if v is None else bound_problem(float(v), CAMERA_BOUNDS[key])
            if problem:
                raise ValueError(f"Camera: {key} {problem}")
        for key in ("cx", "cy"):
            v = getattr(self, key)
            if v is not None and not (_is_number(v) and np.isfinite(v) and abs(v) <= MAX_VALUE):
                raise ValueError(f"Camera: {key} must be a finite number of px, got {v!r}")
        if self.image_size is not None and not (
            len(self.image_size) == 2 and all(_is_whole(v) and v > 0 for v in self.image_size)
        ):
            raise ValueError(
                f"Camera: image_size must be (width, height), whole px, got {self.image_size!r}"
            )
        if self.model == "pinhole":
            absent = [k for k in ("fx", "fy", "cx", "cy") if getattr(self, k) is None]
            if absent:
                raise ValueError(f"Camera: a pinhole camera needs {', '.join(absent)} (px)")
        if len(self.distortion) not in (0, *DISTORTION_COUNTS):
            raise ValueError(
                "Camera: distortion takes OpenCV's 4, 5, 8, 12 or 14 coefficients "
                f"(k1, k2, p1, p2[, k3, ...]), got {len(self.distortion)}"
            )

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) intrinsic matrix K of a pinhole camera."""
        if self.model != "pinhole":
            raise ValueError("an orthographic camera has no intrinsic matrix")
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


CAMERA_BOUNDS = {"scale": "scale", "fx": "focal", "fy": "focal", "root_depth": "root_depth"}
DISTORTION_COUNTS = (4, 5, 8, 12, 14)  # the lengths OpenCV takes a distortion vector in
RootMotion = Literal["auto", "fixed", "moving"]
ScaleSource = Literal[
    "min_feasible", "given", "segment_in_plane", "widest_segment", "reference_distance"
]


@dataclass(frozen=True)
class ScaleSpec:
    """How the orthographic scale (px/m), or the pinhole root depth, is fixed.

    - ``given``: ``Camera.scale`` (or ``Camera.root_depth``) as configured;
    - ``min_feasible``: the smallest scale at which no segment is longer in the image than in
      reality (a lower bound: Taylor 2000), the default when nothing else is known;
    - ``segment_in_plane``: ``segment`` lies in the image plane at ``frame`` (seed formula 1.2,
      the paper's precondition 4);
    - ``widest_segment``: ``segment`` is in the image plane where it looks longest (formula 1.4);
    - ``reference_distance``: the image points ``points`` (2, 2) px are ``distance`` metres
      apart at the root's depth (a calibration stick).

    ``root_motion`` (pinhole): ``fixed``, the root keeps one depth, the rule's, in every
    frame; ``moving``, its depth may change, following the apparent size; ``auto``, fixed
    when the root keeps its place in the image (a pendulum's pivot, a shoulder). Given
    depths (``given``, ``reference_distance``) hold in every frame.
    """

    source: ScaleSource = "min_feasible"
    segment: tuple[str, str] | None = None
    frame: int | None = None
    points: tuple[tuple[float, float], tuple[float, float]] | None = None
    distance: float | None = None
    root_motion: RootMotion = "auto"

    def __post_init__(self) -> None:
        sources = get_args(ScaleSource)
        if self.source not in sources:
            raise ValueError(f"ScaleSpec: source must be one of {', '.join(sources)}")
        motions = get_args(RootMotion)
        if self.root_motion not in motions:
            raise ValueError(f"ScaleSpec: root_motion must be one of {', '.join(motions)}")
        if self.source == "segment_in_plane" and self.frame is None:
            object.__setattr__(self, "frame", 0)  # as a config's [scale] without frame
        needs = {
            "segment_in_plane": ("segment",),
            "widest_segment": ("segment",),
            "reference_distance": ("points", "distance"),
        }.get(self.source, ())
        absent = [k for k in needs if getattr(self, k) is None]
        if absent:
            raise ValueError(f"ScaleSpec: source {self.source!r} needs {', '.join(absent)}")
        if self.points is not None:
            shape = f"two finite image points ((x1, y1), (x2, y2)) px, got {self.points!r}"
            try:
                pts = np.asarray(self.points, dtype=float)
            except (TypeError, ValueError):  # ragged or not numbers: numpy's own words
                raise ValueError(f"ScaleSpec: points must be {shape}") from None
            if pts.shape != (2, 2) or not (np.abs(pts) <= MAX_VALUE).all():
                raise ValueError(f"ScaleSpec: points must be {shape}")
            if np.array_equal(pts[0], pts[1]):
                # as the config parser refuses them: solve then failed with "0.0 px/m"
                raise ValueError("ScaleSpec: the two points coincide")
        if self.distance is not None:
            d = self.distance
            if not (_is_number(d) and np.isfinite(d) and d > 0):
                raise ValueError(
                    f"ScaleSpec: distance must be a positive number of metres, got {d!r}"
                )
            problem = bound_problem(float(d), "length")
            if problem:
                raise ValueError(f"ScaleSpec: distance {problem}")


@dataclass(frozen=True)
class Hint:
    """At ``frame`` (through ``last``, inclusive, when given: every frame of that stretch),
    the segment ending at ``child`` points ``toward`` or ``away`` from the camera."""

    frame: int
    child: str
    depth: Literal["toward", "away"]
    last: int | None = None

    def __post_init__(self) -> None:
        if self.depth not in (TOWARD, AWAY):
            raise ValueError(f"Hint: depth must be 'toward' or 'away', got {self.depth!r}")
        if not _is_whole(self.frame) or self.frame < 0:
            raise ValueError(f"Hint: frame must be a frame number >= 0, got {self.frame!r}")
        if self.last is not None and (not _is_whole(self.last) or self.last < self.frame):
            raise ValueError(f"Hint: last must be a frame number >= frame, got {self.last!r}")

    @property
    def end(self) -> int:
        """The hint's last frame (``frame`` for a hint at one frame)."""
        return self.frame if self.last is None else self.last

    def describe(self) -> str:
        """ "frame 12" or "frames 0..239", as messages name it."""
        return f"frame {self.frame}" if self.last is None else f"frames {self.frame}..{self.last}"


@dataclass(frozen=True)
class Config:
    """Everything a skeleton TOML says; ``options`` holds the per-solver tables verbatim
    (already checked by :mod:`posefit.config`), e.g. ``options["naive"]``, ``options["fit"]``."""

    skeleton: Skeleton
    camera: Camera = field(default_factory=Camera)
    scale: ScaleSpec = field(default_factory=ScaleSpec)
    hints: tuple[Hint, ...] = ()
    options: dict[str, dict[str, Any]] = field(default_factory=dict)
    source: str | None = None  # the file it came from, for messages

    def __post_init__(self) -> None:
        # as the config parser checks [[hints]]: a hint naming no segment was taken, and
        # solve then failed with "tuple.index(x): x not in tuple"
        if not isinstance(self.skeleton, Skeleton):
            raise ValueError(
                "Config: skeleton must be a posefit.Skeleton (posefit.make_skeleton), got "
                f"{type(self.skeleton).__name__}"
            )
        object.__setattr__(self, "hints", tuple(self.hints))  # a list adds to no tuple
        children = self.skeleton.markers[1:]
        for k, h in enumerate(self.hints):
            if not isinstance(h, Hint):
                raise ValueError(f"Config: hints[{k}] must be a posefit.Hint, got {h!r}")
            if h.child == self.skeleton.root:
                raise ValueError(
                    f"Config: hints[{k}] names the root {h.child!r}: a hint names a segment "
                    "by its child"
                )
            if h.child not in children:
                raise ValueError(
                    f"Config: hints[{k}] names {h.child!r}, not the child of any segment "
                    f"(the skeleton's: {', '.join(children)})"
                )


@dataclass(frozen=True)
class Tracks:
    """2D observations. ``uv``: (F, M, 2) px, NaN where missing; ``weight``: (F, M) in 0..1
    (0 where missing); ``frames``: (F,) int frame numbers, increasing, gaps allowed;
    ``time``: (F,) seconds or None; ``markers``: (M,) names in the order of the arrays."""

    markers: tuple[str, ...]
    frames: np.ndarray
    uv: np.ndarray
    weight: np.ndarray
    time: np.ndarray | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        # arrays built in Python (not read by posefit.io) are checked here: a wrong shape or
        # an unordered frame number otherwise failed deep inside a solver (numpy's
        # "Singular matrix" for a repeated frame)
        M = len(self.markers)
        if len(set(self.markers)) != M:
            raise ValueError("Tracks: marker names must be unique")
        frames = np.asarray(self.frames)
        uv = np.asarray(self.uv)
        weight = np.asarray(self.weight)
        if frames.ndim != 1:
            raise ValueError(f"Tracks: frames must be (F,), got shape {frames.shape}")
        F = frames.shape[0]
        if uv.shape != (F, M, 2):
            raise ValueError(f"Tracks: uv must be (F, M, 2) = {(F, M, 2)}, got {uv.shape}")
        if weight.shape != (F, M):
            raise ValueError(f"Tracks: weight must be (F, M) = {(F, M)}, got {weight.shape}")
        if F and not np.issubdtype(frames.dtype, np.integer):
            whole = np.issubdtype(frames.dtype, np.number) and bool(
                np.all(np.isfinite(frames) & (frames == np.round(frames)))
            )
            if not whole:
                raise ValueError("Tracks: frames must be whole frame numbers")
            object.__setattr__(self, "frames", frames.astype(np.int64))  # 0.0, 1.0, ...
            frames = self.frames
        if (np.diff(frames) <= 0).any():
            raise ValueError("Tracks: frames must be increasing, each frame once")
        # as the CSV reader refuses them: a negative frame number, half a point
        if F and frames.min() < 0:
            raise ValueError(f"Tracks: frames must be frame numbers >= 0, got {frames.min()}")
        if np.isinf(uv).any():
            raise ValueError("Tracks: uv must be finite px (NaN where missing)")
        half = np.isnan(uv).any(axis=-1) & ~np.isnan(uv).all(axis=-1)
        if half.any():
            i, m = np.argwhere(half)[0]
            raise ValueError(
                f"Tracks: uv[{i}, {m}] ({self.markers[m]!r}) has one coordinate NaN: a point "
                "needs both (both NaN where unseen)"
            )
        if not ((weight >= 0) & (weight <= 1 + 1e-9)).all():
            raise ValueError("Tracks: weight must lie in 0..1 (0 where unseen, never NaN)")
        if self.time is not None and np.asarray(self.time).shape != (F,):
            raise ValueError(f"Tracks: time must be (F,) seconds, got {np.shape(self.time)}")
        if self.time is not None and not np.isfinite(np.asarray(self.time, dtype=float)).all():
            # as the reader refuses it: written out, a NaN time could not be read back
            raise ValueError("Tracks: time must be finite seconds (None for no time)")

    @property
    def observed(self) -> np.ndarray:
        """(F, M) bool, True where a marker was seen."""
        return np.isfinite(self.uv).all(axis=-1) & (self.weight > 0)

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    def select(self, markers: tuple[str, ...]) -> Tracks:
        """The same tracks with the columns reordered to ``markers`` (NaN for unseen ones)."""
        index = {m: i for i, m in enumerate(self.markers)}
        F = self.n_frames
        uv = np.full((F, len(markers), 2), np.nan)
        weight = np.zeros((F, len(markers)))
        for j, m in enumerate(markers):
            if m in index:
                uv[:, j] = self.uv[:, index[m]]
                weight[:, j] = self.weight[:, index[m]]
        return Tracks(markers, self.frames, uv, weight, self.time, self.source)


@dataclass(frozen=True)
class Poses:
    """3D result: ``xyz`` (F, M, 3) metres, root-relative, OpenCV camera axes, NaN where a
    marker could not be reconstructed; ``frames`` (F,) int; ``markers`` (M,) names;
    ``extra``: optional per-marker columns of shape (F, M) (e.g. ``"sigma_Z"`` in metres)."""

    markers: tuple[str, ...]
    frames: np.ndarray
    xyz: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class Result:
    """What a solve returns: the poses and how they were obtained.

    ``uv_fit``: (F, M, 2) px, the result's reprojection (NaN where not reconstructed);
    ``scale``: px/m used (orthographic) or None; ``root_depth``: (F,) m (pinhole) or None;
    ``cos_failures``: (F, M-1) bool, segment-frames where the closed form had cos α > 1;
    ``signs``: (F, M-1) int, +1 where the child is nearer the camera than its parent,
    -1 farther, 0 undecided; ``status``: (F,) per frame, ``"ok"``; the fit's
    ``"recovered"`` (its window solved by the Ipopt retry), ``"fallback"`` (both solvers
    failed: the sign stage's poses kept, warned), ``"failed"`` (no marker to fit: empty);
    the closed form's ``"incomplete"`` (some marker left empty); ``warnings``: the messages
    the CLI prints as ``posefit: warning: ...``; ``info``: method-specific facts for the
    report (JSON-able). Every per-marker array follows ``poses.markers``, the skeleton's
    order (root first, each child after its parent), which may differ from the tracks'.
    """

    method: str
    poses: Poses
    uv_fit: np.ndarray
    scale: float | None
    scale_source: str
    root_depth: np.ndarray | None = None
    cos_failures: np.ndarray | None = None
    signs: np.ndarray | None = None
    status: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0
