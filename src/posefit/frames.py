"""Frame numbers as messages name them."""

from __future__ import annotations

import numpy as np

MOST_RUNS = 4  # runs a message lists before it says how many more there are


def frame_runs(frames: np.ndarray, mask: np.ndarray, most: int = MOST_RUNS) -> str:
    """The frame numbers of ``frames`` (F,) where ``mask`` (F,) holds, as runs of adjacent
    rows: "0..9, 11, 20..34", the first ``most`` of them and then "and N more runs". Rows,
    not numbers, make a run: tracks numbered 0, 2, 4, ... have no frame 1 to miss."""
    idx = np.flatnonzero(np.asarray(mask, dtype=bool))
    if idx.size == 0:
        return ""
    cut = np.flatnonzero(np.diff(idx) > 1)
    firsts = np.concatenate([[idx[0]], idx[cut + 1]])
    lasts = np.concatenate([idx[cut], [idx[-1]]])
    runs = [
        f"{int(frames[a])}" if a == b else f"{int(frames[a])}..{int(frames[b])}"
        for a, b in zip(firsts, lasts, strict=True)
    ]
    more = len(runs) - most
    return ", ".join(runs[:most]) + (f" and {more} more run(s)" if more > 0 else "")
