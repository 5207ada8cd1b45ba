"""A wrist passing over the pelvis: identities where two markers share a blob and part."""

from __future__ import annotations

import numpy as np
import pytest

from posefit.model import Segment, Tracks
from posefit.skeleton import make_skeleton
from posefit.video.detect import Detections
from posefit.video.separation import orders, smoothest
from posefit.video.track import TrackOptions, associate

AREA = 50.0  # px², one marker's disc
R2 = AREA / np.pi


def _frame(points: np.ndarray, merge_px: float = 8.0) -> Detections:
    """What a detector sees of discs of ``AREA`` at ``points`` (M, 2) px: two discs closer
    than ``merge_px`` are one blob (the area of their union, the moments of two discs side
    by side), so that a disc almost wholly over another looks like one marker."""
    n_pts = len(points)
    used: set[int] = set()
    xy, area, spread = [], [], []
    r = np.sqrt(R2)
    for i in range(n_pts):
        if i in used:
            continue
        partner = next(
            (
                j
                for j in range(i + 1, n_pts)
                if j not in used and np.linalg.norm(points[i] - points[j]) < merge_px
            ),
            None,
        )
        if partner is None:
            xy.append(points[i])
            area.append(AREA)
            spread.append((R2 / 4, 0.0, R2 / 4))
            used.add(i)
            continue
        s = points[partner] - points[i]
        L = float(np.linalg.norm(s))
        u = s / L if L > 1e-9 else np.array([1.0, 0.0])
        cov = (R2 / 4 + (L / 2) ** 2) * np.outer(u, u) + R2 / 4 * (np.eye(2) - np.outer(u, u))
        lens = 2 * R2 * np.arccos(min(L / (2 * r), 1.0)) - L / 2 * np.sqrt(max(4 * R2 - L * L, 0))
        xy.append((points[i] + points[partner]) / 2)
        area.append(2 * AREA - lens)
        spread.append((cov[0, 0], cov[0, 1], cov[1, 1]))
        used |= {i, partner}
    n = len(xy)
    one = np.ones(n)
    return Detections(np.array(xy), np.array(area), one, 100 * one, 0.9 * one, np.array(spread))


SKELETON = make_skeleton(
    "pelvis",
    [
        Segment("pelvis", "hip", 0.1),
        Segment("pelvis", "elbow", 0.5),
        Segment("elbow", "wrist", 0.25),
    ],
)


def _walk(v_rel: float, acc: float, t_cross: float, n_frames: int = 40) -> np.ndarray:
    """(F, 4, 2) px: a pelvis walking right with a rigid hip below it; the wrist rides along
    the pelvis, passes over it at ``t_cross`` and swings away, accelerating."""
    t = np.arange(n_frames, dtype=float)
    tc = t - t_cross
    pelvis = np.stack([100 + 5 * t, 200 + 0 * t], 1)
    hip = pelvis + np.array([0.0, 25.0])
    swing = np.where(tc > 0, acc * tc**2 / 2, 0.0)
    wrist = pelvis + np.stack([v_rel * tc + swing, 0.6 * tc + swing], 1)
    elbow = wrist + np.array([-30.0, -30.0]) + np.stack([0 * t, 0.5 * t], 1)
    return np.stack([pelvis, hip, elbow, wrist], 1)


def _swapped(uv: np.ndarray, truth: np.ndarray, tol: float = 1.0) -> int:
    """Marker-frames where a track sits on another marker's true spot, not its own."""
    d = np.linalg.norm(uv[:, :, None] - truth[:, None], axis=-1)  # (F, track, true marker)
    own = np.einsum("fmm->fm", d).copy()
    np.einsum("fmm->fm", d)[:] = np.inf
    return int(np.sum((own > tol) & (np.nanmin(d, axis=2) < tol)))


@pytest.mark.parametrize(("v_rel", "acc", "t_cross"), [(0.3, 3.0, 20.3), (0.3, 1.0, 20.0)])
def test_wrist_over_pelvis_keeps_identities_where_frame_by_frame_swapped(v_rel, acc, t_cross):
    truth = _walk(v_rel, acc, t_cross)
    dets = [_frame(p) for p in truth]
    labels = Tracks(SKELETON.markers, np.array([0]), truth[:1], np.ones((1, 4)))
    old, _ = associate(dets, SKELETON, TrackOptions(window=0), labels)
    new, _ = associate(dets, SKELETON, TrackOptions(), labels)
    # Frame by frame (window = 0), the pelvis leaves on the wrist's path and vice versa.
    assert _swapped(old.uv, truth) > 10
    assert _swapped(new.uv, truth) == 0
    ok = np.isfinite(new.uv[..., 0])
    after = slice(int(t_cross) + 4, None)  # clear of the crossing: each on its own path
    assert (ok[after].mean(axis=0) > 0.8).all()
    err = np.linalg.norm(new.uv[after] - truth[after], axis=-1)
    assert (err[ok[after]] < 0.5).all()
    assert ok.sum() >= np.isfinite(old.uv[..., 0]).sum()  # no frame lost for it


def test_smoothest_reorders_the_free_samples_of_two_crossing_paths():
    t = np.arange(10.0)
    a = np.stack([t * 4, 0 * t], 1)
    b = np.stack([40 - t * 4, 0.5 * t], 1)
    pos = np.stack([a, b], 1)
    free = (t >= 4) & (t <= 6)
    pos[5] = pos[5, ::-1]  # a guessed order, wrong at one frame of the crossing
    cost, order = smoothest(t, pos, free)
    assert order.tolist() == [0, 0, 0, 0, 0, 1, 0, 0, 0, 0]
    assert cost == pytest.approx(0.0, abs=1e-9)
    # Nothing free: the wrong order must be paid for.
    cost_fixed, order_fixed = smoothest(t, pos, np.zeros(10, bool))
    assert not order_fixed.any() and cost_fixed > 5  # a 2.5 px kink in both paths


def test_smoothest_counts_a_jump_in_a_neighbour_distance():
    t = np.arange(8.0)
    # Two markers at rest side by side, 6 px apart, one anchored to a neighbour 20 px away.
    pos = np.tile(np.array([[[0.0, 0.0], [6.0, 0.0]]]), (8, 1, 1))
    anchors = np.full((8, 2, 1, 2), np.nan)
    anchors[:, 0, 0] = [0.0, 20.0]
    swapped = pos.copy()
    swapped[4:] = swapped[4:, ::-1]
    no_free = np.zeros(8, bool)
    keep, _ = smoothest(t, pos, no_free, anchors)
    swap, _ = smoothest(t, swapped, no_free, anchors)
    assert keep == pytest.approx(0.0, abs=1e-9) and swap > keep + 1


def test_smoothest_reorders_three_paths_at_a_free_frame():
    t = np.arange(9.0)
    paths = np.stack(
        [
            np.stack([4 * t, 0 * t], 1),
            np.stack([40 - 4 * t, t], 1),
            np.stack([0 * t + 16, 2 * t], 1),
        ],
        axis=1,
    )  # (9, 3, 2)
    pos = paths.copy()
    pos[4] = paths[4, [2, 0, 1]]  # recorded as a cycle of the three at one frame
    free = np.zeros(9, bool)
    free[3:6] = True
    cost, order = smoothest(t, pos, free)
    perm = orders(3)[order[4]]
    assert np.allclose(pos[4, list(perm)], paths[4])  # that frame put back in order
    assert (order[np.arange(9) != 4] == 0).all()
    assert cost == pytest.approx(0.0, abs=1e-9)


def test_a_lost_marker_is_not_found_again_beyond_its_segments_reach():
    # 100 px per metre: the hip 10 px below the pelvis, the shoulder 45 px above it. The
    # shoulder is lost at frame 3 and the walk carries it out of its own gate; the hip is
    # lost from frame 25; at frame 30 only the shoulder's disc comes back, within the hip's
    # gate and its allowed change of distance to the pelvis, but 4.5 hip lengths from it.
    skeleton = make_skeleton(
        "pelvis", [Segment("pelvis", "hip", 0.1), Segment("pelvis", "shoulder", 0.45)]
    )
    t = np.arange(40.0)
    pelvis = np.stack([100 + 10 * t, 200 + 0 * t], 1)
    below, above = np.array([0.0, 10.0]), np.array([0.0, -45.0])
    truth = np.stack([pelvis, pelvis + below, pelvis + above], 1)
    dets = []
    for f, pts in enumerate(truth):
        seen = [0] + ([1] if f < 25 else []) + ([2] if f < 3 or f >= 30 else [])
        dets.append(_frame(pts[seen]))
    labels = Tracks(skeleton.markers, np.array([0]), truth[:1], np.ones((1, 3)))
    tracks, _ = associate(dets, skeleton, TrackOptions(), labels)
    hip = tracks.uv[30:, 1]
    assert np.isnan(hip).all() or np.nanmax(np.linalg.norm(hip - truth[30:, 1], axis=-1)) < 1
    assert np.isfinite(tracks.uv[:25, 1, 0]).all()  # seen while it was in view
