"""Blobs that stay in place: a spot on the wall, a light switch, a marker that never moves.

A spot is a place where a blob sits in a good share of the video's frames. Whether a
marker may take the blob there is the tracker's business (:mod:`posefit.video.tracker`): a
marker seen elsewhere while the spot had a blob no marker took is not the spot's blob, so
a ball swinging past a red disc on the wall does not stop on it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import ndimage

from .detect import Detections

CELL = 2.0  # px: the grid on which blob centres are counted (a spot's blob jitters within)
# a spot holds a blob in at least this share of the frames (and MIN_FRAMES of them): a
# marker moving through a cell stays a few frames, a still one (a pivot) all of them
SHARE = 0.25
MIN_FRAMES = 10


def fixed_spots(dets: Sequence[Detections]) -> tuple[list[np.ndarray], np.ndarray]:
    """Each frame's blobs' spots, (N,) int per frame (-1: none), and the spots' centres
    (S, 2) px (the mean of their blobs)."""
    F = len(dets)
    sizes = [len(d) for d in dets]
    none = ([np.full(n, -1) for n in sizes], np.zeros((0, 2)))
    if F == 0 or not sum(sizes):
        return none
    xy = np.concatenate([d.xy for d in dets if len(d)])
    frame = np.repeat(np.arange(F), sizes)
    ok = np.isfinite(xy).all(axis=1)
    cell = np.full((len(xy), 2), -1, int)
    cell[ok] = np.floor(xy[ok] / CELL).astype(int)
    lo = cell[ok].min(axis=0)
    shape = tuple(cell[ok].max(axis=0) - lo + 3)  # a cell of margin either side
    idx = np.where(ok[:, None], cell - lo + 1, 0)
    # frames with a blob in each cell, each frame counted once per cell
    flat = np.ravel_multi_index((idx[ok, 0], idx[ok, 1]), shape)
    pairs = np.unique(flat * F + frame[ok])
    counts = np.bincount(pairs // F, minlength=int(np.prod(shape))).reshape(shape)
    # a blob on a cell's edge jitters across it: count the cell and its neighbours
    near = ndimage.uniform_filter(counts.astype(float), size=3, mode="constant") * 9
    need = max(MIN_FRAMES, SHARE * F)
    labels, S = ndimage.label(near >= need - 0.5)
    if not S:
        return none
    spot = np.full(len(xy), -1)
    spot[ok] = labels[idx[ok, 0], idx[ok, 1]] - 1
    # a neighbourhood can reach the threshold from two blobs' cells: a spot is kept only
    # where its own blobs sit in enough frames
    keep = np.zeros(S, bool)
    for s in range(S):
        frames_here = np.unique(frame[spot == s])
        keep[s] = len(frames_here) >= need
    renum = np.where(keep, np.cumsum(keep) - 1, -1)
    spot = np.where(spot >= 0, renum[np.maximum(spot, 0)], -1)
    n = int(keep.sum())
    centres = np.array([xy[spot == s].mean(axis=0) for s in range(n)]).reshape(n, 2)
    return list(np.split(spot, np.cumsum(sizes)[:-1])), centres
