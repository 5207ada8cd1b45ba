"""BVH reader: a hand-computable file, malformed files, and the CMU clips when present."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from posefit.errors import InputError
from posefit.io.bvh import parse_bvh, read_bvh


def mocap_dir() -> Path:
    env = os.environ.get("POSEFIT_MOCAP")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1].parent / "shared" / "mocap"


# root at (1, 2, 3) turned 90 degrees about Z; A one metre along the root's x; A turns
# Z then X by 90 degrees each (intrinsic: R = Rz Rx); its end site one metre along A's x.
TINY = """HIERARCHY
ROOT Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT A
  {
    OFFSET 1 0 0
    CHANNELS 2 Zrotation Xrotation
    End Site
    {
      OFFSET 1 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 90 0 0 90 90
0 0 0 0 0 0 0 0
"""


def test_tiny_positions_by_hand():
    bvh = parse_bvh(TINY)
    assert bvh.names == ("Root", "A", "A_End")
    assert list(bvh.parents) == [-1, 0, 1]
    assert bvh.fps == 2.0
    p = bvh.positions()
    # frame 0: A = (1,2,3) + Rz90 (1,0,0) = (1,3,3); A's global rotation Rz90 Rz90 Rx90:
    # Rx90 (1,0,0) = (1,0,0), Rz180 (1,0,0) = (-1,0,0): the end site at (0,3,3).
    assert p[0, 0] == pytest.approx([1, 2, 3])
    assert p[0, 1] == pytest.approx([1, 3, 3])
    assert p[0, 2] == pytest.approx([0, 3, 3])
    # frame 1: rest pose
    assert p[1] == pytest.approx(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]]))


def test_channel_order_is_intrinsic_in_listed_order():
    # Z then X by 90 each applied to (0, 1, 0): Rz (Rx (0,1,0)) = Rz (0,0,1) = (0,0,1);
    # X then Z would give Rx (Rz (0,1,0)) = Rx (-1,0,0) = (-1,0,0).
    text = TINY.replace("OFFSET 1 0 0\n    }", "OFFSET 0 1 0\n    }")
    text = text.replace("1 2 3 90 0 0 90 90", "0 0 0 0 0 0 90 90")
    p = parse_bvh(text).positions()
    assert p[0, 2] - p[0, 1] == pytest.approx([0, 0, 1])
    swapped = text.replace("CHANNELS 2 Zrotation Xrotation", "CHANNELS 2 Xrotation Zrotation")
    q = parse_bvh(swapped).positions()
    assert q[0, 2] - q[0, 1] == pytest.approx([-1, 0, 0])


def test_scale_applies_to_offsets_and_positions():
    p = parse_bvh(TINY, scale=0.01).positions()
    assert p[0, 1] == pytest.approx([0.01, 0.03, 0.03])


@pytest.mark.parametrize(
    ("old", "new", "line", "words"),
    [
        ("HIERARCHY", "HIERARCH", "1", "HIERARCHY"),
        ("OFFSET 1 0 0\n    CHANNELS", "OFFSET 1 x 0\n    CHANNELS", "8", "number"),
        ("CHANNELS 2 Zrotation", "CHANNELS 2 Wrotation", "9", "Wrotation"),
        ("0 0 0 0 0 0 0 0\n", "0 0 0 0 0 0 0\n", "20", "7 values"),
        ("0 0 0 0 0 0 0 0\n", "0 0 0 0 0 0 0 zz\n", "20", "'zz'"),
        ("Frames: 2", "Frames: 3", "20", "ends after 2 frames"),
        ("Frame Time: 0.5", "Frame Time: -1", "18", "positive"),
        ("MOTION\n", "", "16", "expected MOTION"),
        ("  }\n}\nMOTION", "  }\nMOTION", "15", "ends early"),
    ],
)
def test_malformed_names_the_line(old, new, line, words):
    assert old in TINY
    with pytest.raises(InputError) as info:
        parse_bvh(TINY.replace(old, new), source="x.bvh")
    message = str(info.value)
    assert message.startswith(f"x.bvh:{line}: ")
    assert words in message


def test_missing_file():
    with pytest.raises(InputError, match="no such file"):
        read_bvh("/nonexistent/clip.bvh")


@pytest.mark.parametrize(
    ("name", "frames"), [("scaled_131_01.bvh", 995), ("scaled_131_02.bvh", 1248)]
)
def test_cmu_clips(name, frames):
    path = mocap_dir() / name
    if not path.exists():
        pytest.skip(f"{path} not present")
    bvh = read_bvh(path)
    assert bvh.n_frames == frames
    assert bvh.fps == pytest.approx(120.0, rel=1e-3)
    p = bvh.positions()
    assert p.shape == (frames, len(bvh.names), 3)
    # the bones' lengths are their offsets' lengths in every frame
    for j in range(1, len(bvh.names)):
        bone = np.linalg.norm(p[:, j] - p[:, bvh.parents[j]], axis=-1)
        assert bone == pytest.approx(np.linalg.norm(bvh.offsets[j]), abs=1e-9)
    i = bvh.index
    # Y is up: the head is above the pelvis, the pelvis above the ankles, every frame
    assert (p[:, i("Head_End"), 1] > p[:, i("Hips"), 1]).all()
    assert (p[:, i("Hips"), 1] > p[:, i("LeftAnkle"), 1]).all()
    # walking forward the toes point where the body goes (+Z here) and the knees bend forward
    travel = p[-1, i("Hips")] - p[0, i("Hips")]
    assert travel[2] > 1.0
    foot = p[:, i("LeftToe")] - p[:, i("LeftAnkle")]
    assert np.median(foot[:, 2]) > 0
