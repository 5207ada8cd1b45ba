"""CMU skeleton -> body17 / arm markers, segment length statistics, configs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import posefit
from posefit.io.bvh import parse_bvh
from posefit.mocap import (
    ARM,
    BODY17,
    BODY17_DISTANCES,
    BODY17_HINGES,
    BODY17_PARALLELS,
    BODY17_PERPENDICULARS,
    CMU_BODY17,
    clip_config,
    clip_from_bvh,
    distance_limits,
    hinge_limits,
    length_stats,
    load_clip,
)

REPO = Path(__file__).resolve().parents[1]


def mocap_dir() -> Path:
    env = os.environ.get("POSEFIT_MOCAP")
    return Path(env) if env else REPO.parent / "shared" / "mocap"


def clip_path(name: str) -> Path:
    path = mocap_dir() / f"scaled_{name}.bvh"
    if not path.exists():
        pytest.skip(f"{path} not present")
    return path


# shoulder -> elbow 0.3 m along x, elbow -> wrist 0.4 m along x, the elbow bending about Z
ARM_BVH = """HIERARCHY
ROOT Sh
{
  OFFSET 0 0 0
  CHANNELS 3 Xposition Yposition Zposition
  JOINT El
  {
    OFFSET 0.3 0 0
    CHANNELS 1 Zrotation
    End Site
    {
      OFFSET 0.4 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.01
0 0 0 0
1 1 1 90
"""


def test_body17_config_matches_the_code():
    config = posefit.load_config(REPO / "configs" / "body17.toml")
    assert config.skeleton.root == "pelvis"
    assert config.skeleton.n_markers == 17
    assert {(s.parent, s.child) for s in config.skeleton.segments} == set(BODY17)
    assert set(CMU_BODY17) == set(config.skeleton.markers)
    hinges = [x for x in config.options["limits"] if x.get("type", "hinge") == "hinge"]
    assert hinges == list(BODY17_HINGES)
    distances = [x for x in config.options["limits"] if x.get("type") == "distance"]
    assert [tuple(x["between"]) for x in distances] == list(BODY17_DISTANCES)
    perpendiculars = [x for x in config.options["limits"] if x.get("type") == "perpendicular"]
    assert perpendiculars == list(BODY17_PERPENDICULARS)
    parallels = [x for x in config.options["limits"] if x.get("type") == "parallel"]
    assert parallels == list(BODY17_PARALLELS)


def test_hinge_limits_keep_only_what_the_markers_allow():
    assert hinge_limits(CMU_BODY17) == list(BODY17_HINGES)
    # the right arm alone has no left shoulder for the elbow's axis
    assert hinge_limits(["right_shoulder", "right_elbow", "right_wrist"]) == []


@pytest.mark.parametrize("name", ["131_01", "131_02"])
def test_cmu_walks_obey_the_hinges(name):
    """The hinge signs of configs/body17.toml hold on real motion: where a limb bends the
    other way at all it is held straight (131_01's left knee standing still at the end,
    |triple| < 1e-3; its right elbow up to sin 13°, beyond sin 6° in 2 % of frames)."""
    from posefit.solvers.limits import Hinge, hinge_cost

    _, sk, d, hinges = _clip_limits(name, Hinge)
    assert len(hinges) == 4
    for hinge in hinges:
        bend_the_wrong_way = np.sqrt(hinge_cost(hinge, sk, d) / hinge.weight)  # sin of it
        assert (bend_the_wrong_way > 0.1).mean() < 0.05, hinge.name
        assert bend_the_wrong_way.max() < 0.3, hinge.name


@pytest.mark.parametrize("name", ["131_01", "131_02"])
def test_cmu_walks_obey_the_trunk_perpendiculars(name):
    """configs/body17.toml's trunk perpendiculars hold on real motion, every frame: the lower
    back within 11 deg of perpendicular to the hips' line, the upper back within 10 deg of
    the shoulders' (the tolerance is 15)."""
    from posefit.solvers.limits import Perpendicular

    clip, sk, d, limits = _clip_limits(name, Perpendicular)
    assert len(limits) == 2
    for limit in limits:
        a, b = limit.axis_markers
        axis = (
            clip.world[:, clip.markers.index(sk.markers[b])]
            - clip.world[:, clip.markers.index(sk.markers[a])]
        )
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        off = np.degrees(np.arcsin(np.abs(np.einsum("fi,fi->f", d[:, limit.seg], axis))))
        assert off.max() < 12.0, limit.name


@pytest.mark.parametrize("name", ["131_01", "131_02"])
def test_cmu_walks_keep_the_shoulders_near_parallel_to_the_hips(name):
    """configs/body17.toml's trunk twist limit holds on real motion, every frame (the two lines
    within 33 deg, the tolerance is 45), and the shoulders turned against the hips break it."""
    from posefit.solvers.limits import Parallel, limit_cost

    clip, sk, d, (limit,) = _clip_limits(name, Parallel)
    assert (limit_cost(limit, sk, d) == 0).all()
    # the shoulders' segments reflected across the hips' line's own plane of symmetry...
    hips = (
        clip.world[:, clip.markers.index("right_hip")]
        - clip.world[:, clip.markers.index("left_hip")]
    )
    hips /= np.linalg.norm(hips, axis=-1, keepdims=True)
    mirrored = d.copy()
    for m in ("left_shoulder", "right_shoulder"):
        k = sk.markers.index(m) - 1
        along = np.einsum("fi,fi->f", d[:, k], hips)[:, None] * hips
        mirrored[:, k] = d[:, k] - 2 * along  # ...turn the shoulders' line against the hips'
    assert (limit_cost(limit, sk, mirrored) > 0).mean() > 0.9


def _clip_limits(name, kind):
    """A CMU clip, its config's skeleton, the truth's unit segment directions and the
    config's limits of ``kind``."""
    from posefit.solvers.limits import parse_limits

    clip = load_clip(clip_path(name))
    config = clip_config(clip)
    sk = config.skeleton
    limits = [x for x in parse_limits(config.options["limits"], sk) if isinstance(x, kind)]
    return clip, sk, _truth_directions(clip, sk), limits


def _truth_directions(clip, sk):
    order = [clip.markers.index(m) for m in sk.markers]
    xyz = clip.world[:, order] - clip.world[:, order[:1]]
    seg = xyz[:, 1:] - xyz[:, sk.parents]
    return seg / np.linalg.norm(seg, axis=-1, keepdims=True)


@pytest.mark.parametrize("name", ["131_01", "131_02"])
def test_cmu_walks_keep_the_hip_and_shoulder_distances(name):
    """The distance limits are body facts on real motion: the hip joints and the shoulders
    keep their clip-mean distance in every frame, through the skeleton's mean segment
    lengths too (what the fit sees), and reflecting one hip in depth breaks it."""
    from posefit.solvers.limits import Distance, limit_cost, parse_limits

    clip = load_clip(clip_path(name))
    tables = distance_limits(clip.world, clip.markers)
    assert [tuple(t["between"]) for t in tables] == list(BODY17_DISTANCES)
    for t in tables:
        a, b = (clip.markers.index(m) for m in t["between"])
        gap = np.linalg.norm(clip.world[:, a] - clip.world[:, b], axis=-1)
        assert gap.std() / gap.mean() < 0.005, t["between"]
        assert 0.1 < t["distance"] < 0.4  # metres: a pelvis, a shoulder girdle
    sk = clip_config(clip).skeleton
    d = _truth_directions(clip, sk)
    limits = [x for x in parse_limits(tables, sk) if isinstance(x, Distance)]
    assert len(limits) == 2
    for limit in limits:
        off = np.sqrt(limit_cost(limit, sk, d) / limit.weight)  # relative distance error
        assert off.max() < 0.01, limit.name
    left, right = (sk.markers.index(m) - 1 for m in ("left_hip", "right_hip"))
    mirrored = d.copy()
    mirrored[:, right, 2] *= -1
    off = np.sqrt(limit_cost(limits[0], sk, mirrored) / limits[0].weight)
    # the distance moves by 4 L_l L_r z_l z_r / D² (relative, squared): both hips tilted
    tilted = np.abs(d[:, left, 2] * d[:, right, 2]) > 0.1
    assert tilted.sum() > 50
    assert (off[tilted] > 0.05).all()


def test_arm_from_a_hand_written_bvh():
    mapping = {"right_shoulder": "Sh", "right_elbow": "El", "right_wrist": "El_End"}
    clip = clip_from_bvh(parse_bvh(ARM_BVH), "arm", mapping=mapping)
    assert clip.markers == ("right_shoulder", "right_elbow", "right_wrist")
    assert clip.fps == pytest.approx(100.0)
    # frame 1: shoulder moved to (1,1,1), forearm turned 90 degrees about Z: wrist (1.3,1.4,1)
    assert clip.world[1] == pytest.approx(np.array([[1, 1, 1], [1.3, 1, 1], [1.3, 1.4, 1]]))
    stats = length_stats(clip)
    assert [(s.mean, s.variation) for s in stats] == [
        pytest.approx((0.3, 0.0)),
        pytest.approx((0.4, 0.0)),
    ]
    config = clip_config(clip, posefit.Camera(scale=500.0))
    assert config.skeleton.lengths == pytest.approx([0.3, 0.4])
    assert config.scale.source == "given"
    with pytest.raises(ValueError, match="no joint"):
        clip_from_bvh(parse_bvh(ARM_BVH), "arm")


@pytest.mark.parametrize("name", ["131_01", "131_02"])
def test_cmu_body17_lengths(name):
    clip = load_clip(clip_path(name))
    assert len(clip.markers) == 17 and len(clip.pairs) == 16
    stats = {(s.parent, s.child): s for s in length_stats(clip)}
    # one BVH bone each: rigid, and as long as the file's OFFSET
    # (RightElbow OFFSET 0 -0.251781 0, LeftKnee OFFSET 0.140731 -0.386656 0)
    assert stats["right_shoulder", "right_elbow"].mean == pytest.approx(0.251781, abs=1e-6)
    assert stats["left_hip", "left_knee"].mean == pytest.approx(np.hypot(0.140731, 0.386656))
    for pair in [("pelvis", "left_hip"), ("left_knee", "left_ankle"), ("neck", "head")]:
        assert stats[pair].variation < 1e-9
    # across the collar: not rigid (the issue measured up to 8 %)
    for side in ("left", "right"):
        dev = stats["thorax", f"{side}_shoulder"].max_deviation
        assert 0.04 < dev < 0.09
    config = clip_config(clip)
    assert config.skeleton.markers == clip.markers
    assert config.scale.source == "min_feasible"


def test_cmu_arm():
    clip = load_clip(clip_path("131_01"), "arm")
    assert clip.pairs == ARM
    assert clip.world.shape == (995, 3, 3)


def test_cmu_rigid_mapping_has_rigid_segments():
    clip = load_clip(clip_path("131_02"), mapping="rigid")
    stats = length_stats(clip)
    assert len(stats) == 16
    assert max(s.variation for s in stats) < 1e-9
    # thorax = Chest2, so thorax-left_shoulder is the LeftShoulder OFFSET
    shoulder = next(s for s in stats if s.child == "left_shoulder")
    assert shoulder.mean == pytest.approx(np.linalg.norm([0.172369, 0.083022, -0.000958]))
    with pytest.raises(ValueError, match="mapping"):
        load_clip(clip_path("131_02"), mapping="nope")
