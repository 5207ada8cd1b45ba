"""Which way two markers leave a blob they shared: the pairing with the smoother paths.

While two markers run together in the image, the tracker only has the halves of their merged
blob, and at every frame of the merge which half is which is a guess; where they pass within
a pixel or two, motion alone hardly tells them apart. Where they come apart, both pairings
are followed a few frames on, and each is scored by how smoothly the two markers run through
the whole episode: before, inside (where the order of the two positions is free: a small
dynamic programme picks the smoothest order frame by frame) and after. Smoothness is the
mean squared acceleration, px²/frame⁴, of the two paths and of their image distances to
their skeleton neighbours (parent and children): a segment turns and foreshortens smoothly,
so a swap shows as a jump in a neighbour distance even where the paths themselves cross
smoothly (a wrist passing over the pelvis, both moving alike). The programme takes any
number k of markers (k! orders per frame); the tracker settles pairs (settling three markers
at once, tried on the walk bench, did worse than pair by pair).
"""

from __future__ import annotations

from itertools import permutations

import numpy as np


def orders(k: int) -> list[tuple[int, ...]]:
    """The orders ``smoothest`` can take ``k`` markers' positions in; the first is as given."""
    return list(permutations(range(k)))


def smoothest(
    times: np.ndarray, pos: np.ndarray, free: np.ndarray, anchors: np.ndarray | None = None
) -> tuple[float, np.ndarray]:
    """The least mean squared acceleration of k paths through the samples, and the order
    (K,) int (an index into ``orders(k)``; 0: as given) that achieves it.

    ``times``: (K,) frame numbers, increasing; ``pos``: (K, k, 2) px, the k markers'
    positions at each time; ``free``: (K,) bool, where they may be taken in any order (the
    parts of a blob they shared); ``anchors``: (K, k, A, 2) px, each marker's skeleton
    neighbours (NaN where unknown), whose distances to the marker must change smoothly too.
    Order j of ``orders(k)`` gives marker i the position given for marker ``order[i]``.
    The cost is inf with fewer than 3 samples.
    """
    K, k = pos.shape[:2]
    if K < 3:
        return float("inf"), np.zeros(K, int)
    perms = np.array(orders(k))
    P = len(perms)
    both = pos[:, perms]  # (K, P orders, k markers, 2)
    if anchors is None:
        anchors = np.full((K, k, 0, 2), np.nan)
    # dist[t, o, j, a]: marker j's distance to its anchor a at time t with order o.
    dist = np.linalg.norm(both[:, :, :, None, :] - anchors[:, None], axis=-1)
    allowed = np.zeros((K, P), bool)
    allowed[:, 0] = True
    allowed[free, 1:] = True
    # best[o1, o2]: the least cost of a path whose last two samples have orders o1, o2.
    best = np.where(allowed[0][:, None] & allowed[1][None, :], 0.0, np.inf)
    back = np.zeros((K, P, P), int)  # back[t, o1, o2]: the best order o0 at t - 2
    for t in range(2, K):
        t0, t1, t2 = times[t - 2], times[t - 1], times[t]
        # c[o0, o1, o2]: the cost of the triple with orders o0, o1, o2.
        acc = _second(
            both[t - 2][:, None, None], both[t - 1][None, :, None], both[t][None, None, :],
            t0, t1, t2,
        )  # fmt: skip
        c = np.sum(acc * acc, axis=(-2, -1))
        la = _second(
            dist[t - 2][:, None, None], dist[t - 1][None, :, None], dist[t][None, None, :],
            t0, t1, t2,
        )  # fmt: skip
        c = c + np.nansum(la * la, axis=(-2, -1))
        total = best[:, :, None] + c  # (o0, o1, o2)
        total[:, :, ~allowed[t]] = np.inf
        back[t] = np.argmin(total, axis=0)
        best = np.min(total, axis=0)
    o1, o2 = np.unravel_index(int(np.argmin(best)), best.shape)
    order = np.zeros(K, int)
    order[K - 2], order[K - 1] = o1, o2
    for t in range(K - 1, 1, -1):
        order[t - 2] = back[t, order[t - 1], order[t]]
    return float(best[o1, o2]) / (K - 2), order


def _second(x0, x1, x2, t0: float, t1: float, t2: float):
    """The second derivative through three samples at uneven times."""
    return 2 * ((x2 - x1) / (t2 - t1) - (x1 - x0) / (t1 - t0)) / (t2 - t0)
