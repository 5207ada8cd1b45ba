"""Markers told apart by colour: ``[track.colors]`` names each marker's colour.

Markers alike can swap names where they meet in the image (side-on, the left and right hips
overlap and part again and again, and which is which is then a guess). Markers of different
colours cannot: a marker given a colour takes only blobs of that colour, so two markers of
different colours never exchange blobs, nor names in the settling and the repair after.

A blob's colour is the mean of its pixels (BGR), read in CIE Lab (OpenCV's 8-bit Lab) as
lightness, chroma and hue. Lighting and shade change a marker's lightness and chroma far
more than its hue (the real red ball of ``../shared/realvideo`` reads BGR (5, 2, 98), ΔE 83
from a bright red but 2 degrees of hue from it), so a blob with chroma is of the named
colour nearest in hue, when that is within ``tolerance`` degrees and clearly nearer than
the next one; a blob without chroma (black, white, grey markers) is of the achromatic named
colour nearest in lightness. Otherwise it is of no colour, and only markers without a
colour may take it (a blob of two colours run together, a marker in shadow).
Markers without a colour take any blob.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError

NAMED = {  # RGB
    "black": (0, 0, 0),
    "white": (255, 255, 255),
    "red": (220, 30, 30),
    "green": (30, 160, 50),
    "blue": (30, 60, 220),
    "yellow": (235, 210, 30),
    "orange": (240, 130, 20),
    "magenta": (210, 40, 180),
    "cyan": (30, 190, 210),
}
TOLERANCE = 30.0  # degrees of hue a blob may be off its colour
MARGIN = 0.8  # the nearest colour must be nearer than this share of the second nearest
CHROMA = 15.0  # Lab chroma (8-bit scale) below which a colour is black, white or grey
LIGHTNESS = 100.0  # the farthest (8-bit Lab lightness) an achromatic blob may be off its colour


def parse_colors(table: Any, markers: tuple[str, ...], source: str | None = None) -> np.ndarray:
    """(M, 3) int BGR (0..255) per marker of ``markers`` from a ``[track.colors]`` table (marker =
    a colour name or "#rrggbb"); -1 rows for markers it does not name. Errors name
    ``track.colors.MARKER``."""
    out = np.full((len(markers), 3), -1, dtype=int)
    if table is None:
        return out
    if not isinstance(table, Mapping):
        raise ConfigError(
            'must be a table of marker = colour, e.g. left_hip = "red"',
            path=source,
            where="track.colors",
        )
    for name, value in table.items():
        where = f"track.colors.{name}"
        if name not in markers:
            raise ConfigError("not a marker of the skeleton", path=source, where=where)
        out[markers.index(name)] = _bgr(value, source, where)
    return out


def _bgr(value: Any, source: str | None, where: str) -> tuple[int, int, int]:
    if isinstance(value, str) and value.lower() in NAMED:
        r, g, b = NAMED[value.lower()]
        return b, g, r
    if isinstance(value, str) and len(value) == 7 and value.startswith("#"):
        try:
            r, g, b = (int(value[i : i + 2], 16) for i in (1, 3, 5))
        except ValueError:
            pass
        else:
            return b, g, r
    raise ConfigError(
        f'expected a colour name ({", ".join(NAMED)}) or "#rrggbb", got {value!r}',
        path=source,
        where=where,
    )


def _lab(bgr: np.ndarray) -> np.ndarray:
    """(N, 3) float Lab (OpenCV's 8-bit scale) of (N, 3) BGR values 0..255."""
    px = np.clip(np.asarray(bgr, float), 0, 255).astype(np.uint8).reshape(-1, 1, 3)
    return cv2.cvtColor(px, cv2.COLOR_BGR2Lab).reshape(-1, 3).astype(float)


def _lch(bgr: np.ndarray) -> np.ndarray:
    """(N, 3): Lab lightness (0..255), chroma and hue (degrees) of (N, 3) BGR values."""
    lab = _lab(bgr)
    a, b = lab[:, 1] - 128.0, lab[:, 2] - 128.0
    return np.stack([lab[:, 0], np.hypot(a, b), np.degrees(np.arctan2(b, a))], axis=1)


def marker_classes(colors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """From per-marker colours (M, 3) (-1 rows: none): each marker's class (M,) int (-1:
    none) and the palette (C, 3) lightness, chroma, hue, one entry per distinct colour."""
    named = colors[:, 0] >= 0
    palette_bgr, cls = np.unique(colors[named], axis=0, return_inverse=True)
    out = np.full(len(colors), -1)
    out[named] = cls.ravel()
    return out, _lch(palette_bgr) if len(palette_bgr) else np.zeros((0, 3))


def blob_classes(mean_bgr: np.ndarray, palette: np.ndarray, tolerance: float) -> np.ndarray:
    """(N,) int: each blob's colour class (see the module doc), -1 where it has none.
    ``mean_bgr``: (N, 3) the blobs' mean colours (BGR); ``palette``: (C, 3) from
    :func:`marker_classes`; ``tolerance``: degrees of hue."""
    if len(palette) == 0 or len(mean_bgr) == 0:
        return np.full(len(mean_bgr), -1)
    blob = _lch(mean_bgr)
    vivid = palette[:, 1] >= CHROMA
    hue = np.abs((blob[:, None, 2] - palette[None, :, 2] + 180.0) % 360.0 - 180.0)
    light = np.abs(blob[:, None, 0] - palette[None, :, 0])
    # a blob with chroma is compared in hue with the vivid colours, one without in
    # lightness with the black, white and grey ones
    coloured = blob[:, 1] >= CHROMA
    dist = np.where(coloured[:, None], np.where(vivid, hue, np.inf), np.where(vivid, np.inf, light))
    limit = np.where(coloured, tolerance, LIGHTNESS)
    best = np.argmin(dist, axis=1)
    near = dist[np.arange(len(dist)), best]
    second = np.sort(dist, axis=1)[:, 1] if len(palette) > 1 else np.full(len(dist), np.inf)
    ok = (near <= limit) & (near < MARGIN * second)
    return np.where(ok, best, -1)


def compatible(marker_cls: np.ndarray, blob_cls: np.ndarray) -> np.ndarray:
    """(m, k) bool: which blobs each marker may take. ``marker_cls`` (m,), ``blob_cls``
    (k,): a marker without a colour takes any blob, one with a colour only blobs of it."""
    return (marker_cls[:, None] < 0) | (marker_cls[:, None] == blob_cls[None, :])


def distinct(marker_cls: np.ndarray) -> np.ndarray:
    """(M, M) bool: the pairs of markers their colours tell apart (both have a colour, and
    they differ): never exchanged by the tracker's settling or the repair."""
    c = np.asarray(marker_cls)
    return (c[:, None] >= 0) & (c[None, :] >= 0) & (c[:, None] != c[None, :])
