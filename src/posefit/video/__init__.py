"""Video front end: marker tracking, camera calibration (chessboard or ChArUco), synthetic footage.

Tracks stay in raw (distorted) pixels; the config's ``[camera]`` distortion is removed later,
in :func:`posefit.pipeline.prepare_tracks`, before any solve.
"""

from .boards import Charuco, Chessboard
from .calibrate import CalibrationError, CalibrationResult, calibrate_camera, find_board
from .detect import Detections, DetectorOptions, detect_markers
from .reader import open_video, read_images
from .render import (
    Occluder,
    marker_truth,
    render_charuco,
    render_chessboard,
    render_markers,
    write_video,
)
from .track import TrackOptions, TrackSummary, associate, track_video

__all__ = [
    "CalibrationError",
    "CalibrationResult",
    "Charuco",
    "Chessboard",
    "Detections",
    "DetectorOptions",
    "Occluder",
    "TrackOptions",
    "TrackSummary",
    "associate",
    "calibrate_camera",
    "detect_markers",
    "find_board",
    "marker_truth",
    "open_video",
    "read_images",
    "render_charuco",
    "render_chessboard",
    "render_markers",
    "track_video",
    "write_video",
]
