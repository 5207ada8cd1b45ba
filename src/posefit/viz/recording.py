"""A rerun.io recording (.rrd) of a solve: image plane, 3D skeletons, camera, time series.

Entity layout (``<m>`` a method name, ``<seg>`` a ``parent-child`` segment name; names are
escaped as entity path parts, so a marker "r/elbow" stays one part)::

    /                                  AnnotationContext (static): one class per method and
                                       one for the observations, each with the markers as
                                       keypoints and the segments as keypoint connections
    world                              ViewCoordinates RDF (static): OpenCV camera axes,
                                       X right, Y down, Z away from the camera
    world/<m>                          Points3D per frame: root-relative pose, metres
    world/camera                       pinhole: Transform3D per frame (the camera seen from
                                       the root); orthographic: a stand-in, static
    <image>/observed                   Points2D per frame: the tracked markers, px
    <image>/<m>                        Points2D per frame: the method's reprojection, px
    plots/alpha/<m>/<seg>              Scalars: angle out of the image plane, degrees
    plots/reprojection_rms/<m>         Scalars: per-frame RMS reprojection error, px
    plots/cos_failures/<m>/<seg>       Scalars 0/1: cos α > 1 in the closed form
    plots/cos_alpha/<m>/<seg>          Scalars: the closed form's cos α (``info["cos_alpha"]``)
    plots/scale/<m>                    Scalars: px per metre (orthographic)
    plots/root_depth/<m>               Scalars: root depth, metres (pinhole)
    plots/uncertainty/<m>/<key>/<mk>   Scalars: ``Poses.extra[key]`` per marker, if any
    hints/requests                     TextLog at the frames the fit asks a user to check
                                       (``posefit solve --suggest-hints``), if any

``<image>`` is ``world/camera/image`` (under the Pinhole, so the 3D view shows it in the
frustum) for a pinhole camera and ``image`` (its own 2D space) for an orthographic one.
Everything over time is sent with ``send_columns`` on a ``frame`` timeline (and ``time``,
seconds, when the tracks have it). A frame a method did not reconstruct is an empty row of
points (the viewer shows nothing, never a stale or zero pose) and a ``Clear`` in a time
series (rerun draws a hole there).
"""

from __future__ import annotations

import colorsys
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..camera import backproject_pinhole
from ..hint_requests import result_hint_requests
from ..io.atomic import atomic_path
from ..model import Config, Result, Tracks
from .series import (
    OBSERVED_COLOR,
    alpha_deg,
    check_result,
    method_color,
    reprojection_rms_px,
    segment_names,
)

log = logging.getLogger("posefit")

APP_ID = "posefit"
HINTS_ENTITY = "hints/requests"  # text at the frames the fit asks a user to check
OBSERVED_CLASS = 0
# The fit first: it is what the camera stand-in and the 3D view are built around.
METHOD_ORDER = ("optimize", "naive")


def image_path(config: Config) -> str:
    """Where the 2D image-plane entities live for this camera model."""
    return "world/camera/image" if config.camera.model == "pinhole" else "image"


def write_recording(
    path: str | Path | None,
    tracks: Tracks,
    config: Config,
    results: dict[str, Result],
    *,
    spawn: bool = False,
) -> None:
    """Write a rerun recording of ``results`` to ``path`` (atomically).

    ``tracks``: the prepared tracks (``posefit.prepare_tracks``: markers in skeleton order,
    undistorted px), (F, M, 2); ``results``: method name -> :class:`Result` on those tracks.
    ``spawn``: afterwards open the file in a rerun viewer if one can run here; if not, log a
    warning saying how to open it later (``rerun PATH``). ``path`` None (only with
    ``spawn``): a new file in the temporary directory, kept for the viewer to read.
    """
    if path is None:
        if not spawn:
            raise ValueError("write_recording: give a path, or spawn=True")
        path = spawn_path()
    skeleton = config.skeleton
    for method, result in results.items():
        check_result(tracks, skeleton, method, result)
    methods = sorted(results, key=_method_rank)
    classes = {m: i + 1 for i, m in enumerate(methods)}
    path = Path(path)
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4(), send_properties=False)
        rec.save(tmp, default_blueprint=_blueprint(config, results, methods))
        try:
            _Writer(rec, tracks, config).write(results, methods, classes)
        finally:
            rec.flush()
            rec.disconnect()
    log.info("wrote %s (%d frames, methods: %s)", path, tracks.n_frames, ", ".join(methods))
    if spawn:
        open_viewer(path)


def spawn_path() -> Path:
    """A new file in the temporary directory for a recording made only for the viewer."""
    return Path(tempfile.gettempdir()) / f"posefit-{uuid.uuid4().hex[:8]}.rrd"


class _Writer:
    """Logs one recording; holds what every entity shares (stream, timelines, skeleton)."""

    def __init__(self, rec: rr.RecordingStream, tracks: Tracks, config: Config):
        self.rec = rec
        self.tracks = tracks
        self.config = config
        self.skeleton = config.skeleton
        self.image = image_path(config)

    def write(self, results: dict[str, Result], methods: list[str], classes: dict[str, int]):
        self._static(methods, classes)
        ok = self.tracks.observed
        self._points(f"{self.image}/observed", self.tracks.uv, ok, OBSERVED_CLASS)
        for m in methods:
            r = results[m]
            xyz = np.asarray(r.poses.xyz, dtype=float)
            self._points(
                _path("world", m), xyz, np.isfinite(xyz).all(axis=-1), classes[m], labels=True
            )
            uv = np.asarray(r.uv_fit, dtype=float)
            self._points(_path(self.image, m), uv, np.isfinite(uv).all(axis=-1), classes[m])
            self._method_series(m, r)
        self._camera(results, methods)
        self._hint_requests(results, methods)

    def _hint_requests(self, results: dict[str, Result], methods: list[str]) -> None:
        """The frames the fit asks a user to check (:mod:`posefit.hint_requests`), as text
        at those frames: a click in the viewer's list jumps there."""
        m = "optimize" if "optimize" in results else methods[0]
        requests = result_hint_requests(results[m], self.config)
        if not requests:
            return
        rows = np.searchsorted(self.tracks.frames, [r.frame for r in requests])
        texts = [
            f"frame {r.frame}: is {r.child} nearer the camera than {r.parent}? {m} says "
            f"{r.depth} ({r.tilt:.2f} of the segment's length out of the image plane)"
            for r in requests
        ]
        self._send(HINTS_ENTITY, rows, rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)))

    # -- helpers ---------------------------------------------------------------------------

    def _index(self, rows: np.ndarray) -> list[rr.TimeColumn]:
        """Time columns for the frames selected by ``rows`` ((F,) bool or int indices)."""
        cols = [rr.TimeColumn("frame", sequence=np.asarray(self.tracks.frames)[rows])]
        if self.tracks.time is not None:
            cols.append(rr.TimeColumn("time", duration=np.asarray(self.tracks.time)[rows]))
        return cols

    def _send(self, entity: str, rows: np.ndarray, columns) -> None:
        self.rec.send_columns(entity, indexes=self._index(rows), columns=columns, strict=True)

    def _log_static(self, entity: str, *archetypes) -> None:
        self.rec.log(entity, *archetypes, static=True, strict=True)

    def _static(self, methods: list[str], classes: dict[str, int]) -> None:
        markers = self.skeleton.markers
        keypoints = [rr.AnnotationInfo(id=i, label=name) for i, name in enumerate(markers)]
        connections = [(int(p), k + 1) for k, p in enumerate(self.skeleton.parents)]

        def describe(cid: int, label: str, color) -> rr.ClassDescription:
            return rr.ClassDescription(
                info=rr.AnnotationInfo(id=cid, label=label, color=color),
                keypoint_annotations=keypoints,
                keypoint_connections=connections,
            )

        context = [describe(OBSERVED_CLASS, "observed", OBSERVED_COLOR)]
        context += [describe(classes[m], m, method_color(m)) for m in methods]
        self._log_static("/", rr.AnnotationContext(context))
        # OpenCV camera axes: X right, Y down, Z forward (away from the camera).
        self._log_static("world", rr.ViewCoordinates.RDF)

    def _points(
        self, entity: str, pts: np.ndarray, ok: np.ndarray, class_id: int, labels: bool = False
    ) -> None:
        """One row per frame holding the points where ``ok`` (F, M); a frame with none is an
        empty row, so the viewer shows a gap there rather than the previous frame.
        ``labels``: name each point after its marker (per point, since missing markers shift
        the instances)."""
        F, M = ok.shape
        keypoints = np.broadcast_to(np.arange(M), (F, M))[ok]
        arch = rr.Points3D if pts.shape[-1] == 3 else rr.Points2D
        names = np.array(self.skeleton.markers)[keypoints] if labels else None
        columns = arch.columns(
            positions=pts[ok],
            keypoint_ids=keypoints,
            class_ids=np.full(keypoints.shape, class_id),
            labels=names,
        ).partition(ok.sum(axis=1))
        self._send(entity, np.arange(F), columns)

    def _series(self, entity: str, values: np.ndarray, name: str, color, width=1.5) -> None:
        """A scalar time series with holes where ``values`` (F,) is NaN."""
        values = np.asarray(values, dtype=float)
        fin = np.isfinite(values)
        self._log_static(entity, rr.SeriesLines(names=name, colors=color, widths=width))
        if fin.any():
            self._send(entity, fin, rr.Scalars.columns(scalars=values[fin]))
        # A Clear at the first missing frame of each run breaks the line there.
        starts = ~fin & np.concatenate([[False], fin[:-1]])
        if starts.any():
            n = int(starts.sum())
            self._send(entity, starts, rr.Clear.columns(is_recursive=np.zeros(n, dtype=bool)))

    def _method_series(self, m: str, r: Result) -> None:
        names = segment_names(self.skeleton)
        colors = _palette(len(names))
        # The fit's lines drawn thicker, so the two methods stay apart in one plot.
        width = 2.5 if m == "optimize" else 1.2
        alpha = alpha_deg(self.skeleton, r.poses.xyz)
        for k, seg in enumerate(names):
            self._series(_path("plots/alpha", m, seg), alpha[:, k], f"{m}: {seg}", colors[k], width)
        rms = reprojection_rms_px(self.tracks, r)
        self._series(_path("plots/reprojection_rms", m), rms, m, method_color(m))
        if r.cos_failures is not None:
            flags = np.asarray(r.cos_failures, dtype=float)
            for k, seg in enumerate(names):
                self._series(
                    _path("plots/cos_failures", m, seg), flags[:, k], f"{m}: {seg}", colors[k]
                )
        F = self.tracks.n_frames
        cos = np.asarray(r.info.get("cos_alpha", []), dtype=float)
        if cos.shape == (F, len(names)):  # the closed form's own cos α, > 1 where it fails
            for k, seg in enumerate(names):
                self._series(_path("plots/cos_alpha", m, seg), cos[:, k], f"{m}: {seg}", colors[k])
        if r.scale is not None:
            self._series(_path("plots/scale", m), np.full(F, float(r.scale)), m, method_color(m))
        if r.root_depth is not None:
            self._series(_path("plots/root_depth", m), r.root_depth, m, method_color(m))
        marker_colors = _palette(self.skeleton.n_markers)
        for key, arr in r.poses.extra.items():
            arr = np.asarray(arr, dtype=float)
            for j, marker in enumerate(self.skeleton.markers):
                if np.isfinite(arr[:, j]).any():
                    entity = _path("plots/uncertainty", m, key, marker)
                    self._series(entity, arr[:, j], f"{m}: {key} {marker}", marker_colors[j])

    def _camera(self, results: dict[str, Result], methods: list[str]) -> None:
        if self.config.camera.model == "pinhole":
            self._pinhole(results, methods)
        else:
            self._orthographic_stand_in(results, methods)

    def _reach(self, results: dict[str, Result]) -> float:
        """Metres: how far the body extends from the root (for sizing camera drawings)."""
        extents = [np.nanmax(np.abs(r.poses.xyz)) for r in results.values() if _any(r.poses.xyz)]
        return float(max(extents)) if extents else float(self.skeleton.lengths.sum())

    def _pinhole(self, results: dict[str, Result], methods: list[str]) -> None:
        cam = self.config.camera
        depth = next(
            (results[m].root_depth for m in methods if results[m].root_depth is not None), None
        )
        if depth is None:
            given = cam.root_depth if cam.root_depth is not None else np.nan
            depth = np.full(self.tracks.n_frames, given)
        depth = np.asarray(depth, dtype=float)
        root_uv = np.asarray(self.tracks.uv[:, 0], dtype=float).copy()
        for m in methods:  # the fit's reprojected root where the root was not seen
            fill = ~np.isfinite(root_uv).all(axis=1)
            root_uv[fill] = np.asarray(results[m].uv_fit, dtype=float)[fill, 0]
        root_cam = backproject_pinhole(root_uv, depth, cam)
        ok = np.isfinite(root_cam).all(axis=1)
        plane = float(np.median(depth[ok])) if ok.any() else 3.0 * self._reach(results)
        resolution = (max(1.0, round(2 * cam.cx)), max(1.0, round(2 * cam.cy)))
        self._log_static(
            self.image,
            rr.Pinhole(
                image_from_camera=cam.matrix,
                resolution=resolution,
                image_plane_distance=plane,
            ),
        )
        if ok.any():
            # The world is root-relative camera axes, so the camera sits at minus the root.
            self._send("world/camera", ok, rr.Transform3D.columns(translation=-root_cam[ok]))
        else:
            log.warning("no root depth known: the camera frustum is drawn at %.2f m", plane)
            self._log_static("world/camera", rr.Transform3D(translation=(0.0, 0.0, -plane)))

    def _orthographic_stand_in(self, results: dict[str, Result], methods: list[str]) -> None:
        """An orthographic camera has no centre: draw the image plane's footprint in metres in
        front of the body and an arrow along the (parallel) viewing rays."""
        reach = self._reach(results)
        scale = next((results[m].scale for m in methods if results[m].scale is not None), None)
        rel = self.tracks.uv - self.tracks.uv[:, :1]
        if scale and np.isfinite(rel).any():
            lo, hi = np.nanmin(rel, axis=(0, 1)) / scale, np.nanmax(rel, axis=(0, 1)) / scale
        else:
            lo, hi = np.array([-reach, -reach]), np.array([reach, reach])
        z = -1.5 * reach  # toward the camera (-Z)
        corners = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1]), (lo[0], lo[1])]
        label = "orthographic camera: parallel rays along +Z" + (
            f", scale {scale:.2f} px/m" if scale else ""
        )
        self._log_static(
            "world/camera",
            rr.LineStrips3D([[(x, y, z) for x, y in corners]], colors=[(160, 160, 160)]),
            rr.Arrows3D(
                origins=[((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, z)],
                vectors=[(0.0, 0.0, 0.5 * reach)],
                labels=[label],
                colors=[(160, 160, 160)],
            ),
        )


def _blueprint(config: Config, results: dict[str, Result], methods: list[str]) -> rrb.Blueprint:
    image = image_path(config)
    tabs = [rrb.TimeSeriesView(origin="plots/reprojection_rms", name="Reprojection RMS (px)")]
    if any(r.cos_failures is not None for r in results.values()):
        tabs.append(rrb.TimeSeriesView(origin="plots/cos_failures", name="cos α > 1 (naive)"))
    if any("cos_alpha" in r.info for r in results.values()):
        tabs.append(rrb.TimeSeriesView(origin="plots/cos_alpha", name="cos α (naive)"))
    if any(r.scale is not None for r in results.values()):
        tabs.append(rrb.TimeSeriesView(origin="plots/scale", name="Scale (px/m)"))
    if any(r.root_depth is not None for r in results.values()):
        tabs.append(rrb.TimeSeriesView(origin="plots/root_depth", name="Root depth (m)"))
    if any(r.poses.extra for r in results.values()):
        tabs.append(rrb.TimeSeriesView(origin="plots/uncertainty", name="Uncertainty"))
    tabs.append(rrb.TextLogView(origin=HINTS_ENTITY, name="Frames to check (hints)"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin=image, name="Image plane (px)"),
                rrb.Spatial3DView(origin="world", name="3D, root-relative (m)"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/alpha", name="α out of the image plane (deg)"),
                rrb.Tabs(*tabs),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


def open_viewer(path: str | Path) -> bool:
    """Open ``path`` in a detached rerun viewer; False (with a warning) where none can run."""
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if headless or not Path(exe).exists():
        why = "no display" if headless else "no rerun viewer found"
        log.warning("cannot open a viewer (%s): open the recording with: rerun %s", why, path)
        return False
    try:
        subprocess.Popen(
            [exe, str(path)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
    except OSError as exc:
        log.warning("cannot start the rerun viewer (%s): open it with: rerun %s", exc, path)
        return False
    return True


def _path(base: str, *parts: str) -> str:
    """The entity path ``base/part/...`` with each part escaped: a marker named "r/elbow" or
    "r wrist" split the path at its "/" and made rerun print warnings about the space."""
    return "/".join([base, *(rr.escape_entity_path_part(str(p)) for p in parts)])


def _method_rank(method: str) -> tuple[int, str]:
    rank = METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER)
    return rank, method


def _palette(n: int) -> list[tuple[int, int, int]]:
    """``n`` distinct colours, evenly spaced in hue."""
    out = []
    for i in range(max(n, 1)):
        r, g, b = colorsys.hsv_to_rgb((i * 0.618034) % 1.0, 0.75, 0.9)
        out.append((int(255 * r), int(255 * g), int(255 * b)))
    return out


def _any(a: np.ndarray) -> bool:
    return bool(np.isfinite(a).any())
