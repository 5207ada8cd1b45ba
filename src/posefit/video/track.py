"""Marker identity through a video: predict each marker, assign detections, keep gaps as gaps.

Detection runs once over all frames; association then runs forward from the frame where the
identities are known (the labels' frame, or the first frame where they are unambiguous) and
backward from it to frame 0; a further labelled frame that places every marker restarts the
forward pass from its positions, one that places some markers puts those on their spots and
lets the others carry on. Each step predicts every marker at constant velocity and solves
the assignment of detections to markers by total distance (Hungarian method, scipy's
``linear_sum_assignment``) in two rounds: first the markers seen in the previous frame, within
``gate`` px of their prediction, then the lost ones, with a gate that widens by half of
``gate`` per missed frame up to ``reacquire`` px (and only where its image distance to its
parent changed by less than ``gate`` plus that distance). A marker with no detection inside
its gate is a missing observation (NaN), never a jump to another blob. The per-frame step, with the
skeleton's length cue, the lookahead at near-ties, the splitting of merged blobs and the
settling of two markers that part after sharing a blob, is in :mod:`posefit.video.tracker`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace
from itertools import pairwise, permutations

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..config import parse_options
from ..errors import ConfigError, InputError
from ..model import Camera, Config, Skeleton, Tracks
from .colors import NAMED, TOLERANCE, blob_classes, marker_classes, parse_colors
from .detect import Detections, DetectorOptions, background_level, detect_markers
from .fixtures import CELL, fixed_spots
from .reader import open_video, to_gray
from .repair import MEETING_FRAMES, long_meetings, repair_identities
from .tracker import Tracker

log = logging.getLogger("posefit")
MEETINGS_SHOWN = 8  # the longest meetings the summary lists

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class TrackOptions(DetectorOptions):
    """Detector settings plus association, in px unless said otherwise:

    - ``gate``: how far a seen marker may be from its prediction; one that moves predictably
      gets a tighter gate (four times its RMS prediction error), down to ``min_gate``;
    - ``reacquire``: the widest gate of a lost marker (it widens by half a gate a frame);
    - ``max_coast``: frames of constant-velocity extrapolation while lost (then it waits);
    - ``merge_ratio``: a blob this many times a marker's usual area, with a marker not found
      elsewhere predicted nearby, is two markers run together (crossing in the image): not
      an observation of either, though its halves keep both moving; a blob under
      1/``merge_ratio`` of the usual area is the marker partly hidden: missing too;
    - ``length_weight``: the weight, against the distance to the prediction, of the change
      in the marker's image distance to its parent (the skeleton's cue at crossings);
    - ``ambiguity``: where swapping two markers costs less extra than this, both ways are
      followed ``lookahead`` frames on and the one that explains them better is kept;
    - ``window``: frames; two markers that shared a blob this recently are settled when they
      part by the smoother of the two pairings over the episode (0: frame by frame only;
      see :mod:`posefit.video.separation`);
    - ``repair``: after tracking, exchange two markers' names between their meetings where
      the other way round their segments would be too long for the image
      (:mod:`posefit.video.repair`);
    - ``colors``: per marker (skeleton order) its colour, BGR 0..255, or (-1, -1, -1) for
      none, from the ``[track.colors]`` table (marker = "red", "#rrggbb", ...); empty: the
      video is read in grey and any marker may take any blob (:mod:`posefit.video.colors`);
    - ``color_tolerance``: degrees of hue (Lab) a blob's mean colour may be off a named one.
    """

    gate: float = 30.0
    min_gate: float = 8.0
    reacquire: float = 120.0
    max_coast: int = 5
    merge_ratio: float = 1.3
    length_weight: float = 1.0
    ambiguity: float = 10.0
    lookahead: int = 4
    window: int = 10
    repair: bool = True
    colors: tuple[tuple[int, int, int], ...] = ()
    color_tolerance: float = TOLERANCE

    def check(self, source: str | None = None) -> None:
        """Raise :class:`ConfigError` naming ``track.KEY`` for a value out of its range."""

        def fail(key: str, msg: str) -> ConfigError:
            return ConfigError(
                f"{msg}, got {getattr(self, key)!r}", path=source, where=f"track.{key}"
            )

        if self.polarity not in ("auto", "dark", "light", "both"):
            raise fail("polarity", 'must be "auto", "dark", "light" or "both"')
        if not 0 < self.threshold < 255:
            raise fail("threshold", "must be between 0 and 255 grey levels")
        for key in ("gate", "min_gate", "reacquire"):
            if not getattr(self, key) > 0:
                raise fail(key, "must be > 0 px")
        if self.min_gate > self.gate:
            raise fail("min_gate", f"must be at most gate ({self.gate:g} px)")
        if not 0 <= self.min_area < self.max_area:
            raise fail("min_area", f"must be >= 0 and less than max_area ({self.max_area:g} px²)")
        if not 0 <= self.min_roundness <= 1:
            raise fail("min_roundness", "must be between 0 and 1")
        if not self.merge_ratio > 1:
            raise fail("merge_ratio", "must be > 1")
        for key in ("grow", "max_coast", "lookahead", "window", "length_weight", "ambiguity"):
            if not getattr(self, key) >= 0:
                raise fail(key, "must be >= 0")
        if not 0 < self.color_tolerance < 180:
            raise fail("color_tolerance", "must be between 0 and 180 degrees of hue")

    def detector(self) -> DetectorOptions:
        return DetectorOptions(**{f.name: getattr(self, f.name) for f in fields(DetectorOptions)})


def track_options(config: Config) -> TrackOptions:
    """The config's ``[track]`` table, checked (errors name ``track.KEY`` and the file)."""
    table = config.options.get("track")
    colors = None
    if isinstance(table, dict) and "colors" in table:
        table = dict(table)
        colors = parse_colors(table.pop("colors"), config.skeleton.markers, config.source)
    options = parse_options(TrackOptions, table, name="track", source=config.source)
    if colors is not None and (colors[:, 0] >= 0).any():
        options = replace(options, colors=tuple(tuple(int(v) for v in c) for c in colors))
    options.check(config.source)
    return options


@dataclass
class TrackSummary:
    """What happened: per marker, frames ``seen`` and ``lost`` events (a run of missing
    frames after a detection), ``reacquired`` events; frames with more blobs than markers."""

    markers: tuple[str, ...]
    n_frames: int
    seen: list[int] = field(default_factory=list)
    lost: list[int] = field(default_factory=list)
    reacquired: list[int] = field(default_factory=list)
    longest_gap: list[int] = field(default_factory=list)
    frames_extra_blobs: int = 0
    init_frame: int = 0
    init_how: str = ""
    repaired: list[tuple[str, str, int, int]] = field(default_factory=list)
    meetings: list[tuple[str, str, int, int]] = field(default_factory=list)
    colors: int = 0  # distinct colours of [track.colors] (0: markers alike)
    blobs_without_color: float = 0.0  # share of the blobs of none of them
    colored: list[bool] = field(default_factory=list)  # per marker: has a colour
    of_color: list[int] = field(default_factory=list)  # per marker: blobs of its colour
    # (x, y) px, share of the frames: places where a blob stays put that no marker holds
    background: list[tuple[float, float, float]] = field(default_factory=list)

    def _colours_missed(self) -> bool:
        """Whether blobs of no colour may be markers missed: a coloured marker seen in under
        half the frames while many blobs were of none of the colours."""
        seen = [s for s, c in zip(self.seen, self.colored, strict=True) if c]
        return bool(seen) and self.blobs_without_color > 0.2 and min(seen) < self.n_frames / 2

    def lines(self) -> list[str]:
        out = [f"identities from {self.init_how} at frame {self.init_frame}"]
        if self.colors:
            out.append(
                f"markers told apart by {self.colors} colours; "
                f"{100 * self.blobs_without_color:.1f} % of the blobs of none of them"
                + (
                    " (check the colours' names, the lighting, or [track] color_tolerance)"
                    if self._colours_missed()
                    else ""
                )
            )
        for m, name in enumerate(self.markers):
            out.append(
                f"{name}: seen in {self.seen[m]}/{self.n_frames} frames, lost {self.lost[m]} "
                f"times, found again {self.reacquired[m]} times, longest gap "
                f"{self.longest_gap[m]} frames"
            )
        for a, b, lo, hi in self.repaired:
            out.append(
                f"{a} and {b} exchanged in frames {lo}-{hi}: the other way round, their "
                "segments were too long for the image scale"
            )
        if self.meetings:
            out.append(
                f"{len(self.meetings)} time(s) two markers ran together for {MEETING_FRAMES} "
                "frames or more; "
                "which is which after each is the tracker's guess (check the --rrd recording; "
                "to mend a swap, add the two markers' positions in a frame after it to "
                "--labels):"
            )
            for a, b, lo, hi in self.meetings[:MEETINGS_SHOWN]:
                out.append(f"  {a} and {b}, frames {lo}-{hi}")
            if len(self.meetings) > MEETINGS_SHOWN:
                out.append(f"  ... and {len(self.meetings) - MEETINGS_SHOWN} shorter ones")
        if self.frames_extra_blobs:
            out.append(
                f"{self.frames_extra_blobs} frames had more blobs than markers (extra ignored)"
            )
        if self.background:
            spots = ", ".join(
                f"({x:.0f}, {y:.0f}) in {100 * share:.0f} % of the frames"
                for x, y, share in self.background[:MEETINGS_SHOWN]
            )
            more = len(self.background) - MEETINGS_SHOWN
            out.append(
                f"{len(self.background)} blob(s) stay put where no marker is (background, "
                f"never taken by a marker seen elsewhere while they were there): {spots}"
                + (f" and {more} more" if more > 0 else "")
            )
        return out


def detect_video(
    path: str, options: DetectorOptions, progress: Progress | None = None, color: bool = False
) -> tuple[list[Detections], float, tuple[int, int]]:
    """Detections in every frame of the video at ``path``; also its fps and (width, height).
    ``color``: read the frames in colour and keep each blob's mean colour."""
    reader = open_video(path)
    total = reader.info.n_frames
    out: list[Detections] = []
    bg = None
    for i, frame in enumerate(reader.frames(color=color)):
        gray = to_gray(frame)
        # The background level is re-estimated now and then: lighting drifts slowly.
        if i % 10 == 0:
            bg = background_level(gray)
        out.append(detect_markers(gray, options, bg, frame if frame.ndim == 3 else None))
        if progress is not None:
            progress(i + 1, max(total, i + 1))
    return out, reader.info.fps, (reader.info.width, reader.info.height)


def track_video(
    path: str,
    skeleton: Skeleton,
    options: TrackOptions | None = None,
    labels: Tracks | None = None,
    progress: Progress | None = None,
    camera: Camera | None = None,
) -> tuple[Tracks, TrackSummary]:
    """Track the skeleton's markers through the video at ``path``.

    Returns :class:`Tracks` in raw pixels (undistortion happens in the solve), ``time`` from
    the video's frame rate and ``weight`` the detection quality, with a summary. ``camera``:
    the config's, checked against the video's size (:func:`camera_size_mismatch`).
    """
    opts = options or TrackOptions()
    dets, fps, size = detect_video(path, opts.detector(), progress, color=bool(opts.colors))
    if camera is not None:
        mismatch = camera_size_mismatch(camera, size)
        if mismatch:
            log.warning("%s", mismatch)
    if not any(len(d) for d in dets):
        raise InputError(
            "no markers found in any frame: check [track] polarity (dark/light) and threshold "
            f"(now {opts.polarity}, {opts.threshold:g} grey levels)",
            path=path,
        )
    tracks, summary = associate(dets, skeleton, opts, labels)
    colored = summary.colored or [False] * len(summary.seen)
    unseen = [m for m, (n, c) in enumerate(zip(summary.seen, colored, strict=True)) if c and not n]
    # A colour that no blob has is a wrong colour (or lighting); a marker never found among
    # blobs of its colour is one the camera never showed apart from its likes.
    never = [m for m in unseen if summary.of_color[m] > 0]
    for m in never:
        log.warning(
            "%s was never found: no blob of its colour (%s) could be told from the other "
            "markers of that colour, or it was hidden throughout; label it in a frame that "
            "shows it",
            skeleton.markers[m],
            _color_name(opts.colors[m]),
        )
    unseen = [m for m in unseen if m not in never]
    if unseen:
        names = ", ".join(f"{skeleton.markers[m]} ({_color_name(opts.colors[m])})" for m in unseen)
        raise InputError(
            f"{names} matched no blob in any frame: check [track.colors] (and the lighting, or "
            f"[track] color_tolerance, now {opts.color_tolerance:g} degrees of hue)",
            path=path,
        )
    if skeleton.segments and summary.seen[0] < summary.n_frames / 2:
        # every result is relative to the root: one found in few frames is most often not
        # the root at all (a pendulum's pivot above the frame, its place taken by a smudge)
        log.warning(
            "the root %s was found in only %d of %d frames: check it in the --rrd recording; "
            "a root out of view (a pivot above the frame) is tracked with a config without "
            "it and added as rows at its pixel position (docs/video.md)",
            skeleton.root,
            summary.seen[0],
            summary.n_frames,
        )
    time = tracks.frames / fps
    return (
        Tracks(tracks.markers, tracks.frames, tracks.uv, tracks.weight, time, str(path)),
        summary,
    )


def camera_size_mismatch(camera: Camera, size: tuple[int, int]) -> str | None:
    """What is wrong with a pinhole ``camera``'s intrinsics for a video of ``size`` (width,
    height) px, or None: calibrated at another size (1280x720 intrinsics on a 640x360 video
    put an arm 168 mm off, unsaid), or its principal point outside the frame."""
    if camera.model != "pinhole":
        return None
    w, h = size
    if camera.image_size is not None and tuple(camera.image_size) != (w, h):
        cw, ch = camera.image_size
        ratio = w / cw
        fix = (
            f" or multiply fx, fy, cx, cy by {ratio:g} (distortion unchanged) and set "
            f"image_size = [{w}, {h}]"
            if abs(h / ch - ratio) < 1e-9
            else ""
        )
        return (
            f"[camera] is calibrated for {cw}x{ch} px images (image_size) but this video is "
            f"{w}x{h} px: solving its tracks with these intrinsics would be wrong; calibrate "
            f"at the video's size{fix}"
        )
    if not (0 <= camera.cx <= w and 0 <= camera.cy <= h):
        return (
            f"[camera] cx, cy = {camera.cx:g}, {camera.cy:g} px lie outside this {w}x{h} px "
            "video: intrinsics calibrated at another image size, or cx and cy swapped? "
            "Solving its tracks with them would be wrong"
        )
    if abs(camera.cx - w / 2) > CENTRE_OFF * w or abs(camera.cy - h / 2) > CENTRE_OFF * h:
        return (
            f"[camera] cx, cy = {camera.cx:g}, {camera.cy:g} px are far from the centre of "
            f"this {w}x{h} px video ({w / 2:g}, {h / 2:g}), where a camera's principal point "
            "lies within a few per cent: cx and cy swapped, or intrinsics for other images?"
        )
    return None


CENTRE_OFF = 0.25  # a principal point farther than this share of the size from the centre


def associate(
    dets: Sequence[Detections],
    skeleton: Skeleton,
    options: TrackOptions | None = None,
    labels: Tracks | None = None,
) -> tuple[Tracks, TrackSummary]:
    """Give the per-frame detections ``dets`` the skeleton's identities (see module doc)."""
    opts = options or TrackOptions()
    markers = skeleton.markers
    M, F = len(markers), len(dets)
    marker_cls, blob_cls = _color_classes(dets, opts, M)
    if labels is not None:
        anchors, how = _init_from_labels(dets, skeleton, labels, opts, marker_cls)
    else:
        f0, start, how = _init_auto(dets, skeleton, marker_cls, blob_cls)
        anchors = [(f0, start)]
    uv = np.full((F, M, 2), np.nan)
    weight = np.zeros((F, M))
    spots, spot_xy = fixed_spots(dets)
    tracker = Tracker(
        dets,
        np.concatenate([[-1], skeleton.parents]).astype(int),
        opts,
        marker_cls,
        blob_cls,
        np.concatenate([[np.nan], skeleton.lengths]),
        spots,
        spot_xy,
    )
    # A labelled frame that places every marker starts the identities afresh up to the next
    # such frame; one that places some markers puts those on their spots and lets the others
    # carry on. So a user mends a swap (markers alike, crossing side-on) by labelling the two
    # markers in a frame after it.
    passes = [i for i, (_, start) in enumerate(anchors) if i == 0 or np.isfinite(start).all()]
    for n, i in enumerate(passes):
        end = anchors[passes[n + 1]][0] if n + 1 < len(passes) else F
        later = passes[n + 1] if n + 1 < len(passes) else len(anchors)
        placed = {f: start for f, start in anchors[i + 1 : later]}
        tracker.run(list(range(anchors[i][0], end)), anchors[i][1], uv, weight, placed)
    f0, start = anchors[0]
    tracker.run(list(range(f0, -1, -1)), start, uv, weight)
    squashed = tracker.squashed.copy()
    repaired: list[tuple[int, int, int, int]] = []
    if opts.repair:
        pinned = np.zeros((F, M), bool)
        for f, start in anchors if labels is not None else []:
            pinned[f] = np.isfinite(start[:, 0])
        uv, repaired = repair_identities(uv, skeleton, pinned=pinned, classes=marker_cls)
        for a, b, lo, hi in repaired:
            weight[lo : hi + 1, [a, b]] = weight[lo : hi + 1, [b, a]]
            squashed[lo : hi + 1, [a, b]] = squashed[lo : hi + 1, [b, a]]
    # a blob much less round than the marker's usual is no observation (its centre is off)
    uv[squashed] = np.nan
    weight[squashed] = 0.0
    summary = _summarise(markers, uv, dets)
    summary.background = _background(spots, spot_xy, uv)
    summary.init_frame, summary.init_how = f0, how
    if opts.colors:
        every = np.concatenate(blob_cls) if blob_cls else np.zeros(0)
        summary.colors = int(marker_cls.max()) + 1
        summary.colored = [bool(c >= 0) for c in marker_cls]
        summary.of_color = [int((every == c).sum()) if c >= 0 else 0 for c in marker_cls]
        summary.blobs_without_color = float((every < 0).mean()) if every.size else 0.0
    summary.repaired = [(markers[a], markers[b], lo, hi) for a, b, lo, hi in repaired]
    summary.meetings = [(markers[a], markers[b], lo, hi) for a, b, lo, hi in long_meetings(uv)]
    return Tracks(markers, np.arange(F), uv, weight), summary


def _color_name(bgr: tuple[int, int, int]) -> str:
    """A configured colour as the user named it: its name, else "#rrggbb"."""
    b, g, r = bgr
    for name, rgb in NAMED.items():
        if rgb == (r, g, b):
            return name
    return f"#{r:02x}{g:02x}{b:02x}"


def _color_classes(
    dets: Sequence[Detections], opts: TrackOptions, M: int
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Each marker's colour class (M,) and each frame's blobs' classes (-1: none); all -1
    without ``colors``, or for frames detected in grey."""
    if not opts.colors:
        return np.full(M, -1), [np.full(len(d), -1) for d in dets]
    marker_cls, palette = marker_classes(np.array(opts.colors, int))
    blob_cls = [
        np.full(len(d), -1)
        if d.color is None
        else blob_classes(d.color, palette, opts.color_tolerance)
        for d in dets
    ]
    return marker_cls, blob_cls


def _init_from_labels(
    dets: Sequence[Detections],
    skeleton: Skeleton,
    labels: Tracks,
    opts: TrackOptions,
    marker_cls: np.ndarray,
) -> tuple[list[tuple[int, np.ndarray]], str]:
    """(frame, start (M, 2) px) for every frame of the labels, in frame order; how.
    ``marker_cls`` (M,): the markers' colour classes (-1: none); a coloured marker other
    than the root may be placed in no frame (it is looked for by its colour near its
    parent: :meth:`Tracker._acquire`)."""
    markers = skeleton.markers
    absent = [m for m in markers if m not in labels.markers]
    if absent:
        raise InputError(
            f"the labels do not place marker(s) {', '.join(absent)} "
            f"(they name: {', '.join(labels.markers)})",
            path=labels.source,
        )
    unused = [m for m in labels.markers if m not in markers]
    if unused:
        log.warning("the labels name marker(s) not in the config, ignored: %s", ", ".join(unused))
    sel = labels.select(markers)
    seen = sel.observed
    rows = np.flatnonzero(seen.any(axis=1))
    if len(rows) == 0:
        raise InputError("the labels file has no positions", path=labels.source)
    unplaced = [m for m, ok in zip(markers, seen.any(axis=0), strict=True) if not ok]
    sought = [m for m in unplaced if m != markers[0] and marker_cls[markers.index(m)] >= 0]
    nowhere = [m for m in unplaced if m not in sought]
    if nowhere:
        raise InputError(
            f"the labels place marker(s) {', '.join(nowhere)} in no frame: give each marker's "
            "position in at least one labelled frame (one the camera does not see there may "
            "be placed where it would be: it is then missing until it is found near where it "
            "is expected), or give it a colour ([track.colors]) and it is looked for by its "
            "colour near its parent",
            path=labels.source,
        )
    for m in sought:
        parent = skeleton.segments[skeleton.segment_of(m)].parent
        log.warning(
            "marker %s is in no labelled frame: it is looked for by its colour within its "
            "segment's reach of %s",
            m,
            parent,
        )
    anchors = []
    for row in rows[np.argsort(sel.frames[rows])]:
        f = int(sel.frames[row])
        if f >= len(dets):
            raise InputError(
                f"the labels are at frame {f} but the video has {len(dets)} frames",
                path=labels.source,
            )
        # The labelled positions are approximate: snap each to its detection, within the
        # gate (a label left unmatched, e.g. on a merged blob, starts from the clicked spot).
        start = np.where(seen[row][:, None], sel.uv[row], np.nan)
        d = dets[f]
        if len(d):
            cost = np.nan_to_num(np.linalg.norm(start[:, None] - d.xy[None], axis=-1), nan=1e9)
            r, c = linear_sum_assignment(np.where(cost <= opts.gate, cost, 1e9))
            for m, k in zip(r, c, strict=True):
                if cost[m, k] <= opts.gate:
                    start[m] = d.xy[k]
        snapped = np.zeros(len(markers), dtype=bool)
        if len(d):
            snapped = (np.abs(start[:, None] - d.xy[None]).max(axis=-1) < 1e-9).any(axis=1)
        loose = [m for m in range(len(markers)) if seen[row, m] and not snapped[m]]
        if loose:
            # right for a marker hidden there; a slip (a label off the image, or on another
            # marker's blob) leaves that marker missing until it is found near the spot
            log.warning(
                "labels at frame %d: %s matched no blob within %g px (%s): started there as "
                "missing, which is right only for a marker hidden in that frame",
                f,
                ", ".join(markers[m] for m in loose),
                opts.gate,
                ", ".join(f"{sel.uv[row, m, 0]:.0f},{sel.uv[row, m, 1]:.0f}" for m in loose),
            )
        close = [
            (markers[a], markers[b])
            for a in range(len(markers))
            for b in range(a + 1, len(markers))
            if seen[row, a]
            and seen[row, b]
            and np.linalg.norm(sel.uv[row, a] - sel.uv[row, b]) < 1.0
        ]
        if close:
            log.warning(
                "labels at frame %d put %s on one spot: which is which is then a guess",
                f,
                "; ".join(f"{a} and {b}" for a, b in close),
            )
        anchors.append((f, start))
    how = "the labels file"
    if len(anchors) > 1:
        how += f" (again at frame {', '.join(str(f) for f, _ in anchors[1:])})"
    return anchors, how


def _init_auto(
    dets: Sequence[Detections],
    skeleton: Skeleton,
    marker_cls: np.ndarray | None = None,
    blob_cls: Sequence[np.ndarray] | None = None,
) -> tuple[int, np.ndarray, str]:
    """Identities without labels, where the skeleton (or the colours) make them unambiguous:
    - every marker a colour of its own (``marker_cls`` (M,), ``blob_cls`` per frame): the
      first frame with exactly one blob of each colour, any skeleton;
    - one marker: the largest blob of the first frame that has any;
    - a chain (no marker with two children) of up to 8 markers: the first frame with exactly
      M blobs; the blobs are ordered along the shortest path through all of them, and the end
      that makes the image lengths most nearly proportional to the segment lengths is the root
      (if the lengths cannot tell, the upper end: smaller y).
    """
    M = skeleton.n_markers
    if (
        marker_cls is not None
        and blob_cls is not None
        and M > 1
        and (marker_cls >= 0).all()
        and len(set(marker_cls.tolist())) == M
    ):
        for f, (d, cls) in enumerate(zip(dets, blob_cls, strict=True)):
            hits = [np.flatnonzero(cls == c) for c in marker_cls]
            if all(len(h) == 1 for h in hits):
                return f, d.xy[[int(h[0]) for h in hits]].copy(), "their colours"
        raise InputError(
            "no frame shows exactly one blob of each marker's colour, so the markers cannot be "
            "told apart automatically: give --labels (or check [track.colors])"
        )
    if M == 1:
        f0 = next(f for f, d in enumerate(dets) if len(d))
        d = dets[f0]
        if len(d) > 1:
            log.warning("frame %d: %d blobs for one marker: taking the largest", f0, len(d))
        return f0, d.xy[[int(np.argmax(d.area))]].copy(), "the largest blob (one marker)"
    parents = skeleton.parents
    is_chain = all(p == k for k, p in enumerate(parents)) and M <= 8
    if not is_chain:
        raise InputError(
            "cannot tell the markers apart automatically for a branching skeleton: "
            "give --labels (a tracks CSV placing every marker in one frame), or a colour of "
            "its own to each marker ([track.colors])"
        )
    frames = [f for f, d in enumerate(dets) if len(d) == M]
    if not frames:
        raise InputError(
            f"no frame shows exactly {M} blobs, so the markers cannot be told apart "
            "automatically: give --labels"
        )
    f0 = frames[0]
    xy = dets[f0].xy
    best = min(permutations(range(M)), key=lambda p: _path_length(xy[list(p)]))
    order = list(best)
    lengths = skeleton.lengths
    fwd = _ratio_misfit(xy[order], lengths)
    back = _ratio_misfit(xy[order[::-1]], lengths)
    if abs(fwd - back) < 0.05:
        if xy[order[-1], 1] < xy[order[0], 1]:
            order = order[::-1]
        how = "chain order, root at the upper end"
    else:
        order = order if fwd < back else order[::-1]
        how = "chain order, root by segment length ratios"
    return f0, xy[order].copy(), how


def _path_length(pts: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def _ratio_misfit(pts: np.ndarray, lengths: np.ndarray) -> float:
    """How far the image lengths along the chain are from proportional to ``lengths``."""
    img = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    return float(np.abs(img / img.sum() - lengths / lengths.sum()).sum())


def _background(
    spots: Sequence[np.ndarray], spot_xy: np.ndarray, uv: np.ndarray
) -> list[tuple[float, float, float]]:
    """(x, y, share of the frames) of the spots where blobs stay put (``spots``, ``spot_xy``
    as :func:`posefit.video.fixtures.fixed_spots` gives them) that no tracked marker (``uv``
    (F, M, 2) px) holds in most of the frames they have a blob: the background's."""
    out = []
    F = len(spots)
    for s, xy in enumerate(spot_xy):
        frames = [f for f in range(F) if (spots[f] == s).any()]
        if not frames:
            continue
        held = np.linalg.norm(uv[frames] - xy, axis=-1) <= 2 * CELL
        if held.any(axis=1).mean() < 0.5:
            out.append((float(xy[0]), float(xy[1]), len(frames) / F))
    return out


def _summarise(markers: tuple[str, ...], uv: np.ndarray, dets: Sequence[Detections]):
    seen = np.isfinite(uv[..., 0])
    s = TrackSummary(markers, uv.shape[0])
    for m in range(len(markers)):
        col = seen[:, m]
        s.seen.append(int(col.sum()))
        first = np.flatnonzero(col)
        lost = found = longest = run = 0
        if len(first):
            inner = col[first[0] : first[-1] + 1]
            for prev, cur in pairwise(inner):
                if prev and not cur:
                    lost += 1
                if cur and not prev:
                    found += 1
            lost += int(first[-1] < len(col) - 1)
            for v in col:
                run = 0 if v else run + 1
                longest = max(longest, run)
        else:
            longest = len(col)
        s.lost.append(lost)
        s.reacquired.append(found)
        s.longest_gap.append(longest)
    s.frames_extra_blobs = int(sum(len(d) > len(markers) for d in dets))
    return s
