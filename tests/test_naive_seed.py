"""The naive method reproduces the seed paper's own tables (../shared/seed)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import posefit
from posefit.model import Camera, ScaleSpec
from posefit.solvers.naive import solve_naive


def _table(path):
    return np.genfromtxt(path, delimiter=",", names=True)


@pytest.fixture
def jump(seed_dir, repo):
    tracks = posefit.load_tracks(seed_dir / "tour_jump_tracks.csv")
    config = posefit.load_config(repo / "configs" / "tour_jump.toml")
    return tracks, config


def _cos(result, config, child):
    return result.info["cos_alpha"][:, config.skeleton.segment_of(child)]


def test_bundled_example_is_the_seed_data(seed_dir, repo):
    assert (repo / "examples/tour_jump/tracks.csv").read_bytes() == (
        seed_dir / "tour_jump_tracks.csv"
    ).read_bytes()


def test_table3_cosines_and_angles_with_widest_shoulder_scale(jump, seed_dir):
    tracks, config = jump
    result = posefit.solve(tracks, config, method="naive")
    t3 = _table(seed_dir / "tour_jump_naive_angles.csv")
    # Table 3 was computed from the precise coordinates; Table 1 rounds them to 0.01 px,
    # which moves a cosine by up to ~2e-4 (seed README).
    np.testing.assert_allclose(
        _cos(result, config, "right_wrist"), t3["right_forearm_cos"], atol=3e-4
    )
    np.testing.assert_allclose(
        _cos(result, config, "right_elbow"), t3["right_upper_arm_cos"], atol=3e-4
    )
    alpha = result.info["alpha_deg"][:, config.skeleton.segment_of("right_elbow")]
    np.testing.assert_allclose(alpha, t3["right_upper_arm_deg"], atol=0.03)
    assert result.scale_source == "widest_segment"
    assert "frame 17" in result.info["scale_detail"]  # the seed README: max width at frame 17


def test_table4_z_from_precise_coordinates(jump, seed_dir):
    tracks, config = jump
    # The scale the seed program used: widest shoulder line (frame 17) of the Table 1 data.
    s = posefit.solve(tracks, config, method="naive").scale
    precise = posefit.load_tracks(seed_dir / "tour_jump_right_arm_precise.csv")
    arm = posefit.parse_config(
        {
            "root": "right_shoulder",
            "segments": [
                {"parent": "right_shoulder", "child": "right_elbow", "length": 0.31},
                {"parent": "right_elbow", "child": "right_wrist", "length": 0.23},
            ],
            "camera": {"scale": s},
        }
    )
    result = posefit.solve(precise, arm, method="naive")
    t4 = _table(seed_dir / "tour_jump_naive_z.csv")
    z_px = -result.poses.xyz[..., 2] * s  # the paper's z is a height: toward the camera
    np.testing.assert_allclose(
        z_px[:, arm.skeleton.index("right_elbow")], t4["right_elbow_z_px"], atol=4e-3
    )
    np.testing.assert_allclose(
        z_px[:, arm.skeleton.index("right_wrist")], t4["right_wrist_z_px"], atol=4e-3
    )
    # With the lengths fitted exactly to the paper's pixel-equivalents (88.68130 px for the
    # upper arm at 0.31 m) the match is at the print precision.
    exact = dataclasses.replace(arm, camera=Camera(scale=88.68130 / 0.31))
    z_px = -posefit.solve(precise, exact, method="naive").poses.xyz[..., 2] * (88.68130 / 0.31)
    np.testing.assert_allclose(z_px[:, 1], t4["right_elbow_z_px"], atol=2e-4)
    np.testing.assert_allclose(z_px[:, 2], t4["right_wrist_z_px"], atol=2e-4)


def test_fig7_failure_pattern_with_first_frame_scale(jump, seed_dir):
    tracks, config = jump
    first = dataclasses.replace(
        config, scale=ScaleSpec("segment_in_plane", ("right_shoulder", "left_shoulder"), 0)
    )
    result = posefit.solve(tracks, first, method="naive")
    fig7 = _table(seed_dir / "tour_jump_fig7_failure.csv")
    sk = config.skeleton
    for child, col in (
        ("right_wrist", "right_forearm"),
        ("right_elbow", "right_upper_arm"),
        ("left_shoulder", "shoulder_width"),
    ):
        k = sk.segment_of(child)
        np.testing.assert_allclose(result.info["cos_alpha"][:, k], fig7[f"{col}_cos"], atol=3e-4)
        np.testing.assert_array_equal(result.cos_failures[:, k], np.isnan(fig7[f"{col}_deg"]))
        # NaN in the paper's spreadsheet is an empty result here, never an invented number.
        assert np.isnan(result.poses.xyz[result.cos_failures[:, k], k + 1]).all()
    # The forearm fails in all 20 frames (seed README).
    assert result.cos_failures[:, sk.segment_of("right_wrist")].all()


def test_clamp_fills_failures_with_in_plane_segments(jump):
    tracks, config = jump
    first = dataclasses.replace(
        config, scale=ScaleSpec("segment_in_plane", ("right_shoulder", "left_shoulder"), 0)
    )
    result = solve_naive(posefit.prepare_tracks(tracks, first), first, clamp=True)
    assert np.isfinite(result.poses.xyz).all()
    k = first.skeleton.segment_of("right_wrist")
    dz = result.poses.xyz[:, k + 1, 2] - result.poses.xyz[:, first.skeleton.parents[k], 2]
    np.testing.assert_array_equal(dz[result.cos_failures[:, k]], 0.0)


def test_signs_default_override_and_hints(jump):
    tracks, config = jump
    sk = config.skeleton
    config = dataclasses.replace(config, hints=())  # the sign rule alone
    base = posefit.solve(tracks, config, method="naive")
    e, w = sk.index("right_elbow"), sk.index("right_wrist")
    # Seed formulas 1.5/1.6: the elbow is raised toward the (overhead) camera, the wrist
    # taken back from the elbow.
    assert (base.poses.xyz[:, e, 2] < 0).all()
    assert (base.poses.xyz[:, w, 2] > base.poses.xyz[:, e, 2]).all()
    hinted = dataclasses.replace(config, hints=(posefit.Hint(5, "right_elbow", "away"),))
    flipped = posefit.solve(tracks, hinted, method="naive")
    np.testing.assert_allclose(flipped.poses.xyz[:, e, 2], -base.poses.xyz[:, e, 2])
    two = dataclasses.replace(
        config,
        hints=(posefit.Hint(0, "right_elbow", "away"), posefit.Hint(10, "right_elbow", "toward")),
    )
    r = posefit.solve(tracks, two, method="naive")
    assert (r.signs[:10, e - 1] == -1).all() and (r.signs[10:, e - 1] == 1).all()
    per_segment = dict(config.options)
    per_segment["naive"] = {"signs": {"right_elbow": "away"}}
    no_hints = dataclasses.replace(config, options=per_segment, hints=())
    r = posefit.solve(tracks, no_hints, method="naive")
    assert (r.signs[:, e - 1] == -1).all()


def test_scale_setting_segment_is_not_a_failure(jump):
    tracks, config = jump
    result = posefit.solve(tracks, config, method="naive")
    k = config.skeleton.segment_of("left_shoulder")
    i = int(np.flatnonzero(tracks.frames == 17)[0])
    assert result.info["cos_alpha"][i, k] == pytest.approx(1.0, abs=1e-12)
    assert not result.cos_failures.any()  # Table 3's scale keeps every cosine within range
    assert np.isfinite(result.poses.xyz).all()


def test_bundled_hints_state_the_papers_signs(jump):
    """configs/tour_jump.toml's hints say what the naive sign rule does (formulas 1.5, 1.6),
    so the fit reconstructs the same branch as the seed, at the seed's scale (the raw widest
    frame: ``scale_smoothing = 0``). At the fit's own reading of the rule (the smoothed,
    noise-lowered peak, 2.4 % smaller here) the right forearm reads near the image plane in
    frames 11-18 and the fit may judge a crossing there, which the seed's rule never does."""
    tracks, config = jump
    hinted = posefit.solve(tracks, config, method="naive")
    rule = posefit.solve(tracks, dataclasses.replace(config, hints=()), method="naive")
    np.testing.assert_array_equal(hinted.signs, rule.signs)
    fit = posefit.solve(tracks, config, scale_smoothing=0)
    np.testing.assert_array_equal(fit.signs, rule.signs)
