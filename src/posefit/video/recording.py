"""A rerun recording of a tracking run: a downscaled subset of the frames with the raw
detections and the named tracks drawn over them (timeline ``frame``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..io.atomic import atomic_path
from ..model import Tracks
from .detect import DetectorOptions, detect_markers
from .reader import open_video, to_gray


def record_tracking(
    path: str | Path,
    video: str | Path,
    tracks: Tracks,
    options: DetectorOptions | None = None,
    max_frames: int = 300,
    max_width: int = 640,
    color: bool = False,
) -> int:
    """Write ``path`` (.rrd): at most ``max_frames`` frames evenly spaced, scaled to at most
    ``max_width`` px wide (positions scaled alike), in colour with ``color`` (markers told
    apart by colour). Returns the number of frames logged."""
    import rerun as rr

    reader = open_video(video)
    n = max(reader.info.n_frames, tracks.n_frames, 1)
    step = max(1, int(np.ceil(n / max_frames)))
    scale = min(1.0, max_width / reader.info.width)
    row_of = {int(f): i for i, f in enumerate(tracks.frames)}
    logged = 0
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream("posefit_track")
        rec.save(tmp)
        for f, frame in enumerate(reader.frames(color=color)):
            if f % step:
                continue
            rec.set_time("frame", sequence=f)
            small = frame if scale == 1.0 else cv2.resize(frame, None, fx=scale, fy=scale)
            if small.ndim == 3:
                small = cv2.cvtColor(small, cv2.COLOR_BGR2RGB)
            gray = to_gray(frame)
            rec.log("video", rr.Image(small).compress(jpeg_quality=80))
            dets = detect_markers(gray, options)
            # Pixel centres: rerun puts pixel (i, j)'s centre at (i + 0.5, j + 0.5).
            rec.log(
                "video/detections",
                rr.Points2D((dets.xy + 0.5) * scale, radii=3.0, colors=[255, 200, 0]),
            )
            if f in row_of:
                uv = tracks.uv[row_of[f]]
                ok = np.isfinite(uv).all(axis=1)
                names = [m for m, k in zip(tracks.markers, ok, strict=True) if k]
                rec.log(
                    "video/tracks",
                    rr.Points2D(
                        (uv[ok] + 0.5) * scale, radii=5.0, colors=[0, 160, 255], labels=names
                    ),
                )
            logged += 1
        rec.flush()
        rec.disconnect()
    return logged
