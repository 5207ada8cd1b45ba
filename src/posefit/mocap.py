"""Ground-truth bodies from motion capture: the CMU BVH skeleton mapped to posefit markers.

Two marker sets: ``body17`` (pelvis root; hips, knees, ankles, spine, thorax, neck, head,
shoulders, elbows, wrists, the Human3.6M-style 17 joints; ``configs/body17.toml``) and ``arm``
(right shoulder root, elbow, wrist). The CMU joints chosen for each marker are in
:data:`CMU_BODY17`. A joint of the BVH is a rotation centre, so a segment made of one BVH bone
is rigid; a segment spanning several bones (spine to thorax, thorax to shoulder across the
collar) is not, and :func:`length_stats` measures by how much.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .io.bvh import Bvh, read_bvh
from .model import Camera, Config, Hint, ScaleSpec, Segment, Skeleton
from .skeleton import make_skeleton

# posefit marker -> CMU joint. The CMU "Neck" joint sits at shoulder height at the base of the
# neck (where Human3.6M puts the thorax), "Head" at the base of the skull and the head's end
# site at its top; "Chest" is the lower thoracic spine, 0.11 m above the pelvis.
CMU_BODY17: dict[str, str] = {
    "pelvis": "Hips",
    "left_hip": "LeftHip",
    "left_knee": "LeftKnee",
    "left_ankle": "LeftAnkle",
    "right_hip": "RightHip",
    "right_knee": "RightKnee",
    "right_ankle": "RightAnkle",
    "spine": "Chest",
    "thorax": "Neck",
    "neck": "Head",
    "head": "Head_End",
    "left_shoulder": "LeftShoulder",
    "left_elbow": "LeftElbow",
    "left_wrist": "LeftWrist",
    "right_shoulder": "RightShoulder",
    "right_elbow": "RightElbow",
    "right_wrist": "RightWrist",
}

# The same 17 markers placed so that every segment is exactly one BVH bone, hence rigid: the
# thorax at the top of the chest (Chest2, the collars' origin) and the head at the base of
# the skull. Less like Human3.6M, but a fit with the right lengths can then be exact.
CMU_BODY17_RIGID: dict[str, str] = {
    **CMU_BODY17,
    "thorax": "Chest2",
    "neck": "Neck",
    "head": "Head",
}
MAPPINGS: dict[str, dict[str, str]] = {"h36m": CMU_BODY17, "rigid": CMU_BODY17_RIGID}

# (parent, child) in tree order; the root is the first parent.
BODY17: tuple[tuple[str, str], ...] = (
    ("pelvis", "left_hip"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("pelvis", "right_hip"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("pelvis", "spine"),
    ("spine", "thorax"),
    ("thorax", "neck"),
    ("neck", "head"),
    ("thorax", "left_shoulder"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("thorax", "right_shoulder"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
)
ARM: tuple[tuple[str, str], ...] = (
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
)
MARKER_SETS: dict[str, tuple[tuple[str, str], ...]] = {"body17": BODY17, "arm": ARM}

# Knees and elbows are hinges: against the body's left-right axis each bends one way only, so
# a depth reflection of the limb (its mirror image) is what they rule out. Checked on the
# whole CMU walks 131_01/131_02 (tests/test_mocap.py): (thigh x shank) . (right hip - left
# hip) is never positive beyond 1e-3 of the unit vectors' product (a leg standing straight),
# and (upper arm x forearm) . (right shoulder - left shoulder) is negative beyond sin 6° in
# at most 2 % of frames (an arm held about straight). A knee's bend axis also stays within
# 40° of the hips' line (``cone``: a thigh mirrored alone bends the knee sideways); an
# elbow's does not (up to 90° from the shoulders'). The same tables are in
# configs/body17.toml.
BODY17_HINGES: tuple[dict, ...] = (
    {"joint": "left_knee", "child": "left_ankle", "axis": ["left_hip", "right_hip"],
     "sign": "negative", "cone": 45},
    {"joint": "right_knee", "child": "right_ankle", "axis": ["left_hip", "right_hip"],
     "sign": "negative", "cone": 45},
    {"joint": "left_elbow", "child": "left_wrist", "axis": ["left_shoulder", "right_shoulder"],
     "sign": "positive"},
    {"joint": "right_elbow", "child": "right_wrist",
     "axis": ["left_shoulder", "right_shoulder"], "sign": "positive"},
)  # fmt: skip


# Trunk segments lie across the hips' and the shoulders' lines: on the whole CMU walks the
# pelvis -> spine segment stays within 11° of perpendicular to the hips' line and spine ->
# thorax within 10° of the shoulders' (tests/test_mocap.py). A reflection keeps angles, so
# these tie the trunk's lean toward or away from the camera to the hips and shoulders, whose
# signs the hinges decide (a walk seen from 60° without hints: the trunk was mirrored).
# The neck and head lean farther (up to 21° from the shoulders' perpendicular) and have none.
BODY17_PERPENDICULARS: tuple[dict, ...] = (
    {"type": "perpendicular", "child": "spine", "axis": ["left_hip", "right_hip"],
     "tolerance": 15},
    {"type": "perpendicular", "child": "thorax", "axis": ["left_shoulder", "right_shoulder"],
     "tolerance": 15},
)  # fmt: skip

# The shoulders' line stays near the hips' (the trunk's twist): within 33° on the whole CMU
# walks (tests/test_mocap.py). Seen side-on both lie along the line of sight, so the
# shoulders' signs follow the hips', which the knees decide; 45° leaves room for a twist.
BODY17_PARALLELS: tuple[dict, ...] = (
    {"type": "parallel", "axes": [["left_hip", "right_hip"], ["left_shoulder", "right_shoulder"]],
     "tolerance": 45},
)  # fmt: skip


# Marker pairs a body holds a fixed distance apart though the tree does not: the hip joints
# (one bone, the pelvis) and the shoulders. On the CMU walks both distances are constant to
# 0.1 % (tests/test_mocap.py; a real shoulder girdle shrugs a little). Their values are the
# subject's, measured: :func:`distance_limits` takes them from a clip.
BODY17_DISTANCES: tuple[tuple[str, str], ...] = (
    ("left_hip", "right_hip"),
    ("left_shoulder", "right_shoulder"),
)


def distance_limits(world: np.ndarray, markers: Sequence[str]) -> list[dict]:
    """``[[limits]]`` tables (``type = "distance"``) for the pairs of
    :data:`BODY17_DISTANCES` among ``markers`` (M,), each at its mean distance (metres) in
    ``world`` (F, M, 3) m."""
    index = {m: i for i, m in enumerate(markers)}
    out = []
    for a, b in BODY17_DISTANCES:
        if a in index and b in index:
            gap = np.linalg.norm(world[:, index[a]] - world[:, index[b]], axis=-1)
            out.append({"type": "distance", "between": [a, b], "distance": float(gap.mean())})
    return out


def body_limits(
    world: np.ndarray,
    markers: Sequence[str],
    *,
    hinges: bool = True,
    distances: bool = True,
    trunk: bool = True,
) -> list[dict]:
    """The ``[[limits]]`` tables a body of ``markers`` (M,) obeys: the hinges of
    :func:`hinge_limits`, the trunk's perpendiculars and parallel of :func:`trunk_limits` and the
    distances of :func:`distance_limits`, measured in ``world`` (F, M, 3) m; any set may be
    left out."""
    tables = hinge_limits(markers) if hinges else []
    tables += trunk_limits(markers) if trunk else []
    return tables + (distance_limits(world, markers) if distances else [])


def trunk_limits(markers: Sequence[str]) -> list[dict]:
    """The ``[[limits]]`` tables of :data:`BODY17_PERPENDICULARS` and
    :data:`BODY17_PARALLELS` (the trunk's: its lean and twist) whose markers are all in
    ``markers``."""
    have = set(markers)
    out = [dict(x) for x in BODY17_PERPENDICULARS if {x["child"], *x["axis"]} <= have]
    return out + [
        {**x, "axes": [list(a) for a in x["axes"]]}
        for x in BODY17_PARALLELS
        if {m for a in x["axes"] for m in a} <= have
    ]


def hinge_limits(markers: Sequence[str]) -> list[dict]:
    """The ``[[limits]]`` tables of :data:`BODY17_HINGES` whose markers are all in
    ``markers`` (the right arm alone has no left shoulder for the elbow's axis: none)."""
    have = set(markers)
    return [dict(h) for h in BODY17_HINGES if {h["joint"], h["child"], *h["axis"]} <= have]


@dataclass(frozen=True)
class Clip:
    """Marker trajectories of a motion-capture clip.

    ``world``: (F, M, 3) metres in the capture's world axes (BVH: Y up); ``markers`` (M,) in
    the skeleton's tree order (root first, marker k + 1 the child of ``pairs[k]``, as in
    :class:`posefit.model.Skeleton`); ``fps`` frames per second.
    """

    name: str
    markers: tuple[str, ...]
    pairs: tuple[tuple[str, str], ...]
    world: np.ndarray
    fps: float

    @property
    def n_frames(self) -> int:
        return int(self.world.shape[0])


def marker_order(pairs: tuple[tuple[str, str], ...]) -> tuple[str, ...]:
    """Root first, then every segment's child in the order given."""
    return (pairs[0][0], *(c for _, c in pairs))


def tree_order(pairs: tuple[tuple[str, str], ...]) -> tuple[tuple[str, str], ...]:
    """``pairs`` in the order :func:`posefit.skeleton.make_skeleton` puts segments, so that
    :func:`marker_order` matches ``Skeleton.markers``."""
    skeleton = make_skeleton(pairs[0][0], [Segment(a, b, 1.0) for a, b in pairs])
    return tuple((s.parent, s.child) for s in skeleton.segments)


def clip_from_bvh(
    bvh: Bvh, marker_set: str = "body17", *, mapping: dict[str, str] | None = None
) -> Clip:
    """The markers of ``marker_set`` (``"body17"`` or ``"arm"``) from a parsed BVH."""
    if marker_set not in MARKER_SETS:
        raise ValueError(f"unknown marker set {marker_set!r}: use one of {sorted(MARKER_SETS)}")
    mapping = CMU_BODY17 if mapping is None else mapping
    pairs = tree_order(MARKER_SETS[marker_set])
    markers = marker_order(pairs)
    absent = [mapping.get(m, m) for m in markers if mapping.get(m) not in bvh.names]
    if absent:
        raise ValueError(f"the BVH has no joint(s) {', '.join(absent)}")
    positions = bvh.positions()
    world = positions[:, [bvh.index(mapping[m]) for m in markers]]
    name = Path(bvh.source).stem if bvh.source else "bvh"
    return Clip(name, markers, pairs, world, bvh.fps)


def load_clip(path: str | Path, marker_set: str = "body17", *, mapping: str = "h36m") -> Clip:
    """Read a CMU BVH file (metres, Y up) and keep the markers of ``marker_set``, placed on
    the CMU joints by ``mapping`` (``"h36m"``: :data:`CMU_BODY17`, ``"rigid"``:
    :data:`CMU_BODY17_RIGID`)."""
    if mapping not in MAPPINGS:
        raise ValueError(f"unknown mapping {mapping!r}: use one of {sorted(MAPPINGS)}")
    clip = clip_from_bvh(read_bvh(path), marker_set, mapping=MAPPINGS[mapping])
    if mapping != "h36m":
        clip = Clip(f"{clip.name} ({mapping})", clip.markers, clip.pairs, clip.world, clip.fps)
    return clip


def segment_lengths(world: np.ndarray, pairs: tuple[tuple[str, str], ...]) -> np.ndarray:
    """(F, S) metres: each segment's length in every frame. ``world``: (F, M, 3) in the
    marker order of :func:`marker_order`."""
    markers = marker_order(pairs)
    idx = {m: i for i, m in enumerate(markers)}
    p = np.array([idx[a] for a, _ in pairs])
    c = np.array([idx[b] for _, b in pairs])
    return np.linalg.norm(world[:, c] - world[:, p], axis=-1)


@dataclass(frozen=True)
class LengthStat:
    """One segment's length over a clip, metres; ``variation`` = (max - min) / mean."""

    parent: str
    child: str
    mean: float
    std: float
    min: float
    max: float

    @property
    def variation(self) -> float:
        return (self.max - self.min) / self.mean

    @property
    def max_deviation(self) -> float:
        """The largest relative departure from the mean, max |L - mean| / mean."""
        return max(self.max - self.mean, self.mean - self.min) / self.mean


def length_stats(clip: Clip) -> list[LengthStat]:
    """Mean, spread and range of every segment's length over the whole clip."""
    lengths = segment_lengths(clip.world, clip.pairs)
    return [
        LengthStat(a, b, float(col.mean()), float(col.std()), float(col.min()), float(col.max()))
        for (a, b), col in zip(clip.pairs, lengths.T, strict=True)
    ]


def skeleton_with_lengths(
    pairs: tuple[tuple[str, str], ...], lengths: np.ndarray | list[float]
) -> Skeleton:
    """A :class:`Skeleton` of ``pairs`` with ``lengths`` (S,) metres; ``pairs`` must already
    be in tree order (as a :class:`Clip`'s are), so the skeleton's markers keep their order."""
    segments = [Segment(a, b, float(L)) for (a, b), L in zip(pairs, lengths, strict=True)]
    skeleton = make_skeleton(pairs[0][0], segments)
    if skeleton.markers != marker_order(pairs):
        raise ValueError("pairs are not in tree order: pass them through tree_order first")
    return skeleton


def clip_config(
    clip: Clip,
    camera: Camera | None = None,
    scale: ScaleSpec | None = None,
    hints: tuple[Hint, ...] = (),
    options: dict | None = None,
    limits: bool = True,
    distances: bool = True,
) -> Config:
    """A Config whose segment lengths are the clip's mean lengths (what a user measuring the
    subject once would write). ``scale`` defaults to ``given`` when the camera carries a
    scale or root depth, else ``min_feasible``. ``limits``: add the knee and elbow hinges
    (:data:`BODY17_HINGES`) and the trunk's perpendiculars and twist (:func:`trunk_limits`),
    as configs/body17.toml has them, unless ``options`` has some; ``distances``: add the
    fixed distances of :func:`distance_limits` too."""
    camera = Camera() if camera is None else camera
    if scale is None:
        given = camera.scale is not None or camera.root_depth is not None
        scale = ScaleSpec("given" if given else "min_feasible")
    means = [s.mean for s in length_stats(clip)]
    skeleton = skeleton_with_lengths(clip.pairs, means)
    options = dict(options or {})
    tables = body_limits(clip.world, clip.markers, hinges=limits, trunk=limits, distances=distances)
    if tables and "limits" not in options:
        options["limits"] = tables
    return Config(skeleton, camera, scale, tuple(hints), options, clip.name)
