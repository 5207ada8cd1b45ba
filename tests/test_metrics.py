"""Metrics against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from posefit.metrics import (
    align,
    failed_fraction,
    joint_errors_mm,
    mpjpe_mm,
    mpjpe_per_marker_mm,
    mpjpe_reflected_mm,
    near_plane_fraction,
    score,
    sign_changes_per_second,
    smoothness,
    wrong_sign_fraction,
)
from posefit.model import Poses


def _two_frames():
    truth = np.zeros((2, 3, 3))
    truth[:, 1] = [0.0, 0.3, 0.4]
    truth[:, 2] = [0.5, 0.3, 0.4]
    est = truth.copy()
    est[0, 1] += [0.003, 0.004, 0.0]  # 5 mm
    est[:, 2, 2] += 0.010  # 10 mm in both frames
    return truth, est


def test_mpjpe_hand_computed():
    truth, est = _two_frames()
    assert joint_errors_mm(truth, est)[0, 1] == pytest.approx(5.0)
    assert mpjpe_mm(truth, est) == pytest.approx((5 + 0 + 10 + 10) / 4)
    per = mpjpe_per_marker_mm(truth, est)
    assert np.isnan(per[0])
    assert per[1:] == pytest.approx([2.5, 10.0])


def test_mpjpe_skips_missing_and_root():
    truth, est = _two_frames()
    est[1, 2] = np.nan
    est[:, 0] = [1.0, 0.0, 0.0]  # a root error is not a joint error
    assert mpjpe_mm(truth, est) == pytest.approx((5 + 0 + 10) / 3)
    est[:] = np.nan
    assert np.isnan(mpjpe_mm(truth, est))


def test_mpjpe_reflected_takes_the_mirror():
    truth = np.zeros((1, 2, 3))
    truth[0, 1] = [0.0, 0.3, 0.4]
    est = truth.copy()
    est[0, 1, 2] = -0.4
    assert mpjpe_mm(truth, est) == pytest.approx(800.0)
    assert mpjpe_reflected_mm(truth, est) == pytest.approx(0.0)
    # the plain error when it is the smaller one
    est2 = truth.copy()
    est2[0, 1, 0] = 0.002
    assert mpjpe_reflected_mm(truth, est2) == pytest.approx(2.0)


def test_wrong_sign_counts_and_near_plane_exclusion():
    # chain root -> a -> b; parents of markers 1, 2 are 0, 1
    parents = np.array([0, 1])
    truth = np.zeros((3, 3, 3))
    est = np.zeros((3, 3, 3))
    # frame 0: a clearly away (dz = 0.4 of L = 0.5), b nearly in the image plane (dz 0.01)
    truth[0, 1] = [0.0, 0.3, 0.4]
    truth[0, 2] = truth[0, 1] + [0.5, 0.0, 0.01]
    est[0, 1] = [0.0, 0.3, -0.4]  # wrong
    est[0, 2] = est[0, 1] + [0.5, 0.0, -0.01]  # near plane: not scored
    # frame 1: a in the image plane (dz 0), b away by its whole length
    truth[1, 1] = [0.3, 0.4, 0.0]
    truth[1, 2] = truth[1, 1] + [0.0, 0.0, 0.5]
    est[1] = truth[1]  # right
    # frame 2: a toward and right, b missing in the estimate
    truth[2, 1] = [0.0, 0.3, -0.4]
    truth[2, 2] = truth[2, 1] + [0.0, 0.0, 0.5]
    est[2, 1] = truth[2, 1]
    est[2, 2] = np.nan
    s = wrong_sign_fraction(truth, est, parents)
    assert (s.counted, s.wrong, s.near_plane, s.missing) == (3, 1, 2, 1)
    assert s.fraction == pytest.approx(1 / 3)
    # a looser threshold scores b at frame 0 too (and it is wrong there), not a at frame 1
    s2 = wrong_sign_fraction(truth, est, parents, near=0.01)
    assert (s2.counted, s2.wrong) == (4, 2)


def test_wrong_sign_zero_depth_estimate_is_wrong():
    truth = np.zeros((1, 2, 3))
    truth[0, 1] = [0.0, 0.3, 0.4]
    est = truth.copy()
    est[0, 1] = [0.0, 0.5, 0.0]
    assert wrong_sign_fraction(truth, est, np.array([0])).wrong == 1


def test_failed_fraction():
    est = np.zeros((4, 3, 3))
    est[2, 1, 0] = np.nan
    assert failed_fraction(est) == 0.25


def test_smoothness_of_constant_acceleration():
    # marker 1 at x = t^2 m (t in frames): second difference 2 m/frame^2, squared 4;
    # marker 0 at rest: mean over the two markers is 2
    t = np.arange(5.0)
    xyz = np.zeros((5, 2, 3))
    xyz[:, 1, 0] = t**2
    assert smoothness(xyz) == pytest.approx(2.0)
    # at 10 fps: x = 100 t_s^2, a = 200 m/s^2, a^2 = 40000, mean 20000
    assert smoothness(xyz, fps=10.0) == pytest.approx(20000.0)
    xyz[2, 1, 0] = np.nan  # kills marker 1's three triplets: marker 0 at rest is left
    assert smoothness(xyz) == 0.0
    xyz[2, 0, 0] = np.nan
    assert np.isnan(smoothness(xyz))


def test_align_by_names_and_frames():
    markers = ("pelvis", "right_shoulder", "right_elbow")
    xyz = np.zeros((3, 3, 3))
    xyz[:, 1] = [0.2, -0.5, 0.0]
    xyz[:, 2] = [0.2, -0.2, 0.1]
    truth = Poses(markers, np.array([0, 1, 2]), xyz)
    est_xyz = np.zeros((3, 2, 3))
    est_xyz[:, 1] = [0.0, 0.3, 0.1]
    est = Poses(("right_shoulder", "right_elbow"), np.array([1, 2, 5]), est_xyz)
    a = align(truth, est)
    assert a.markers == ("right_shoulder", "right_elbow")
    assert list(a.frames) == [0, 1, 2]
    assert np.isnan(a.estimate[0]).all()  # frame 0 not in the estimate: failed
    assert a.truth[1, 1] == pytest.approx([0.0, 0.3, 0.1])  # re-rooted at the shoulder
    assert mpjpe_mm(a.truth, a.estimate) == pytest.approx(0.0)
    assert failed_fraction(a.estimate) == pytest.approx(1 / 3)
    with pytest.raises(ValueError, match="left_wrist"):
        align(truth, Poses(("pelvis", "left_wrist"), np.array([0]), np.zeros((1, 2, 3))))


def test_score_and_shape_checks():
    truth, est = _two_frames()
    s = score(truth, est, np.array([0, 1]))
    assert s["mpjpe_mm"] == pytest.approx(6.25)
    assert s["failed_fraction"] == 0.0
    with pytest.raises(ValueError, match="shape"):
        mpjpe_mm(truth, est[:, :2])


def test_sign_changes_and_near_plane_share():
    # one segment of length 1 whose depth goes 0.5, 0.05, -0.5, -0.5, 0.5: two flips in
    # 4 frames = 4/30 s at 30 fps -> 15 flips per second; one frame of five within 0.1 L
    dz = np.array([0.5, 0.05, -0.5, -0.5, 0.5])
    xyz = np.zeros((5, 2, 3))
    xyz[:, 1, 2] = dz
    xyz[:, 1, 0] = np.sqrt(1 - dz**2)
    assert sign_changes_per_second(xyz, np.array([0]), 30.0) == pytest.approx(15.0)
    assert near_plane_fraction(xyz, np.array([0])) == pytest.approx(0.2)
    xyz[1, 1] = [1.0, 0.0, 0.0]  # exactly in the plane between + and -: still one flip
    assert sign_changes_per_second(xyz, np.array([0]), 30.0) == pytest.approx(15.0)
