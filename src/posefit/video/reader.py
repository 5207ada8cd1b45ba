"""Frames in: a video file through OpenCV, or a folder/glob of still images."""

from __future__ import annotations

import glob
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

# FFmpeg's own errors ("[mov,mp4,...] moov atom not found") went to stderr beside posefit's
# one line about an undecodable file; only its fatal ones now (read at the first capture;
# a value set by the user wins)
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "8")

import cv2
import numpy as np

from ..errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
LIST_SUFFIXES = (".txt", ".lst", ".list")  # a text file of image paths, one a line


@dataclass
class VideoInfo:
    """What the container says: ``fps`` frames per second, ``n_frames`` (an estimate for some
    codecs), frame ``width`` x ``height`` pixels."""

    path: str
    fps: float
    n_frames: int
    width: int
    height: int


class VideoReader:
    """Iterate over a video's frames as 8-bit grayscale (H, W) arrays, or BGR with ``color``."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise InputError("no such video file", path=self.path)
        if self.path.is_dir():
            raise InputError("is a directory, not a video file", path=self.path)
        cap = cv2.VideoCapture(str(self.path))
        ok, first = cap.read() if cap.isOpened() else (False, None)
        if not ok or first is None:
            cap.release()
            raise InputError("cannot decode as a video (unknown format or corrupt)", path=path)
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        if not np.isfinite(fps) or fps <= 0:
            raise InputError("the video does not state its frame rate", path=path)
        self.info = VideoInfo(
            str(self.path),
            fps,
            int(cap.get(cv2.CAP_PROP_FRAME_COUNT)),
            first.shape[1],
            first.shape[0],
        )
        self._cap = cap
        self._first: np.ndarray | None = first

    def frames(self, color: bool = False) -> Iterator[np.ndarray]:
        """Yield every frame once, in order: (H, W) uint8 gray, or (H, W, 3) BGR."""
        while True:
            if self._first is not None:
                frame, self._first = self._first, None
            else:
                ok, frame = self._cap.read()
                if not ok:
                    break
            yield frame if color else to_gray(frame)
        self._cap.release()

    def close(self) -> None:
        self._cap.release()


def open_video(path: str | Path) -> VideoReader:
    """Open ``path`` for reading; :class:`InputError` if it is missing or undecodable."""
    return VideoReader(path)


def to_gray(frame: np.ndarray) -> np.ndarray:
    """(H, W) uint8 of a decoded frame, grey already (H, W) or BGR (H, W, 3)."""
    return frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)


def image_files(source: str | Path) -> list[Path] | None:
    """The image files ``source`` names: a folder's images, a glob's matches, one image, or
    the paths listed in a text file (``.txt``, one a line, relative to the list's folder;
    blank lines and ``#`` comments skipped); None where ``source`` is a video.
    :class:`InputError` if it names no image, or the list an image that does not exist."""
    text = str(source)
    path = Path(text)
    if path.suffix.lower() in LIST_SUFFIXES and not path.is_dir():
        files = _listed_images(path)
    elif any(ch in text for ch in "*?["):
        files = sorted(Path(p) for p in glob.glob(text))
    elif path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    elif path.suffix.lower() in IMAGE_SUFFIXES:
        files = [path] if path.exists() else []
    else:
        return None
    if not files:
        raise InputError("no images found (expected .png/.jpg/... files)", path=text)
    return files


def _listed_images(path: Path) -> list[Path]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("no such file", path=path) from None
    except UnicodeDecodeError:
        raise InputError("not a text list of image paths (not UTF-8 text)", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    files = []
    for n, line in enumerate(text.splitlines(), start=1):
        name = line.strip()
        if not name or name.startswith("#"):
            continue
        image = path.parent / name  # an absolute name stays as it is
        if not image.is_file():
            raise InputError(f"no such image: {name}", path=path, where=f"line {n}")
        files.append(image)
    return files


def read_images(source: str | Path, max_frames: int = 40) -> tuple[list[np.ndarray], list[str]]:
    """Grayscale images from a folder, a glob pattern, a single image, a text list of image
    paths (:func:`image_files`), or a video (then up to ``max_frames`` frames evenly spaced
    over it). Returns the images and a name for each."""
    files = image_files(source)
    if files is None:
        return _sample_video(Path(source), max_frames)
    images, names = [], []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError("cannot read as an image", path=f)
        images.append(img)
        names.append(str(f))
    return images, names


def _sample_video(path: Path, max_frames: int) -> tuple[list[np.ndarray], list[str]]:
    reader = open_video(path)
    # The container's frame count can be an estimate: it only sets the spacing.
    step = max(1, int(np.ceil(max(reader.info.n_frames, 1) / max_frames)))
    images, names = [], []
    for i, frame in enumerate(reader.frames()):
        if i % step == 0:
            images.append(frame)
            names.append(f"{path}#frame{i}")
    return images, names
