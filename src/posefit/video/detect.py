"""Round contrasting markers in one frame: threshold, connected blobs, subpixel centroids.

A marker is a blob darker (``dark``) or lighter (``light``) than the background by more than
``threshold`` grey levels. Its centre is the contrast-weighted centroid over the blob grown by
``grow`` pixels, so that the anti-aliased rim counts by how much of each pixel the marker
covers: for a uniform disc on a uniform background this is unbiased to a small fraction of a
pixel, where a binary mask's centroid is off by up to half a pixel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

Polarity = Literal["auto", "dark", "light", "both"]


@dataclass(frozen=True)
class DetectorOptions:
    """Settings of :func:`detect_markers` (also the keys of a config's ``[track]`` table).

    ``polarity``: "dark" markers on a light background, "light" on dark, "both", or "auto"
    (dark if the background is brighter than mid-grey); ``threshold``: grey levels (0..255)
    between background and a marker pixel; ``min_area``/``max_area``: blob size in px²;
    ``min_roundness``: the smallest ratio of the blob's minor to major axis (1 is a disc);
    ``grow``: px added around the blob for the weighted centroid; ``fill_holes``: treat
    holes in a blob (a specular highlight on a ball) as marker, weighted at full contrast.
    """

    polarity: Polarity = "auto"
    threshold: float = 40.0
    min_area: float = 8.0
    max_area: float = 50000.0
    min_roundness: float = 0.3
    grow: int = 2
    fill_holes: bool = True


@dataclass(frozen=True)
class Detections:
    """Blobs found in one frame. ``xy``: (N, 2) px subpixel centres (x right, y down);
    ``area``: (N,) px²; ``roundness``: (N,) minor/major axis ratio in 0..1; ``contrast``: (N,)
    grey levels; ``quality``: (N,) 0..1, roundness times how clearly the blob stands out;
    ``spread``: (N, 3) px², the blob's second central moments (xx, xy, yy) per pixel, or
    None (they let the tracker split two markers' blobs run together); ``color``: (N, 3)
    the mean BGR of the blob's pixels in a colour frame, or None (a grey frame)."""

    xy: np.ndarray
    area: np.ndarray
    roundness: np.ndarray
    contrast: np.ndarray
    quality: np.ndarray
    spread: np.ndarray | None = None
    color: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    @staticmethod
    def empty() -> Detections:
        z = np.zeros(0)
        return Detections(np.zeros((0, 2)), z, z, z, z, np.zeros((0, 3)))


def background_level(gray: np.ndarray) -> float:
    """The background's grey level: the median of a sparse sample of the frame (markers are
    a small part of any frame worth tracking). ``gray``: (H, W) uint8."""
    return float(np.median(gray[::4, ::4]))


def detect_markers(
    gray: np.ndarray,
    options: DetectorOptions | None = None,
    background: float | None = None,
    color: np.ndarray | None = None,
) -> Detections:
    """Find markers in ``gray`` (H, W) uint8. ``background``: its grey level, else estimated;
    ``color``: the same frame in colour (H, W, 3) BGR, whose blobs' mean colours are kept."""
    opts = options or DetectorOptions()
    bg = background_level(gray) if background is None else background
    polarity = opts.polarity
    if polarity == "auto":
        polarity = "dark" if bg >= 128 else "light"
    parts = []
    if polarity in ("dark", "both"):
        parts.append(_detect_one(gray, bg, opts, dark=True, color=color))
    if polarity in ("light", "both"):
        parts.append(_detect_one(gray, bg, opts, dark=False, color=color))
    if len(parts) == 1:
        return parts[0]
    fields = _FIELDS + (("color",) if color is not None else ())
    return Detections(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in fields})


_FIELDS = ("xy", "area", "roundness", "contrast", "quality", "spread")


def _detect_one(
    gray: np.ndarray, bg: float, opts: DetectorOptions, dark: bool, color: np.ndarray | None
) -> Detections:
    empty = Detections.empty()
    if color is not None:
        empty = Detections(*(getattr(empty, f) for f in _FIELDS), color=np.zeros((0, 3)))
    level = bg - opts.threshold if dark else bg + opts.threshold
    if not 0 <= level <= 255:
        return empty
    kind = cv2.THRESH_BINARY_INV if dark else cv2.THRESH_BINARY
    _, mask = cv2.threshold(gray, level, 1, kind)
    if np.count_nonzero(mask[::4, ::4]) > SPECKLE_SHARE * mask[::4, ::4].size:
        mask = _without_specks(mask, opts.min_area)
    # Outer contours are some 20 times faster than labelling every pixel of a 1280x720 frame
    # (connectedComponentsWithStats), and filling one gives the blob with its holes closed.
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    h, w = gray.shape
    g = opts.grow
    out: list[tuple[float, ...]] = []
    colors: list[np.ndarray] = []
    for contour in contours:
        x0, y0, bw, bh = cv2.boundingRect(contour)
        if bw * bh < opts.min_area:
            continue
        xa, ya = max(x0 - g, 0), max(y0 - g, 0)
        xb, yb = min(x0 + bw + g, w), min(y0 + bh + g, h)
        filled = np.zeros((yb - ya, xb - xa), np.uint8)
        cv2.drawContours(filled, [contour], -1, 1, thickness=cv2.FILLED, offset=(-xa, -ya))
        raw = filled & mask[ya:yb, xa:xb]
        area = int(raw.sum())
        if area < opts.min_area or area > opts.max_area:
            continue
        blob = filled if opts.fill_holes else raw
        roi = gray[ya:yb, xa:xb].astype(np.float32)
        contrast = (bg - roi) if dark else (roi - bg)
        peak = float(np.percentile(contrast[raw > 0], 90))
        if peak <= 0:
            continue
        weight = np.clip(contrast, 0.0, peak)
        if opts.fill_holes:
            weight[blob > 0] = np.maximum(weight[blob > 0], _holes_weight(blob, weight, peak))
        if g > 0:
            support = cv2.dilate(blob, np.ones((2 * g + 1, 2 * g + 1), np.uint8))
            weight *= support
        else:
            weight *= blob
        total = float(weight.sum())
        if total <= 0:
            continue
        ys, xs = np.mgrid[ya:yb, xa:xb]
        cx = float((weight * xs).sum() / total)
        cy = float((weight * ys).sum() / total)
        roundness, spread = _shape(blob)
        if roundness < opts.min_roundness:
            continue
        clarity = min(1.0, peak / (2.0 * opts.threshold))
        out.append((cx, cy, float(area), roundness, peak, roundness * clarity, *spread))
        if color is not None:
            # the blob's most contrasting half: its rim is partly background
            core = (raw > 0) & (contrast >= np.median(contrast[raw > 0]))
            colors.append(color[ya:yb, xa:xb][core].mean(axis=0))
    if not out:
        return empty
    a = np.array(out)
    return Detections(
        a[:, :2].copy(),
        a[:, 2],
        a[:, 3],
        a[:, 4],
        a[:, 5],
        a[:, 6:9].copy(),
        np.array(colors, float) if color is not None else None,
    )


# A mask with more than this share of its pixels set is mostly noise past the threshold
# (grain of 20 grey levels against a threshold of 40: some 57,000 specks a 1280x720 frame,
# each a contour the loop below visited: 9 frames/s). Its specks smaller than a marker can
# be are cleared first, by connected components in C.
SPECKLE_SHARE = 0.01


def _without_specks(mask: np.ndarray, min_area: float) -> np.ndarray:
    """``mask`` (H, W) uint8 0/1 with its 8-connected components under ``min_area`` px
    cleared (a marker's blob is never that small, so the blobs kept are unchanged)."""
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    keep = (stats[:, cv2.CC_STAT_AREA] >= min_area).astype(np.uint8)
    keep[0] = 0
    return keep[labels]


def _holes_weight(blob: np.ndarray, weight: np.ndarray, peak: float) -> np.ndarray:
    """Weight for the blob's pixels: full contrast inside, so that a highlight does not pull
    the centroid away from it; the rim keeps its coverage weight."""
    inner = cv2.erode(blob, np.ones((3, 3), np.uint8))
    return np.where(inner[blob > 0] > 0, peak, weight[blob > 0])


def _shape(blob: np.ndarray) -> tuple[float, tuple[float, float, float]]:
    """Roundness sqrt(λmin/λmax) of the blob's second moments (1 for a disc, 0 for a line)
    and the moments (xx, xy, yy) px² themselves."""
    m = cv2.moments(blob, binaryImage=True)
    if m["m00"] <= 0:
        return 0.0, (0.0, 0.0, 0.0)
    a, b, c = m["mu20"] / m["m00"], m["mu11"] / m["m00"], m["mu02"] / m["m00"]
    common = np.sqrt(((a - c) / 2) ** 2 + b**2)
    lmax, lmin = (a + c) / 2 + common, (a + c) / 2 - common
    if lmax <= 0:
        return 0.0, (a, b, c)
    return float(np.sqrt(max(lmin, 0.0) / lmax)), (a, b, c)
