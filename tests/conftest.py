"""Shared fixtures: where the repo and the data beside it live."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("POSEFIT_SHARED", REPO.parent / "shared"))
SEED = SHARED / "seed"


@pytest.fixture
def seed_dir() -> Path:
    if not (SEED / "tour_jump_tracks.csv").exists():
        pytest.skip(f"seed data not found at {SEED}")
    return SEED


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture
def mocap_dir() -> Path:
    """../shared/mocap (or $POSEFIT_MOCAP): the CMU clips; the test skips without them."""
    folder = Path(os.environ.get("POSEFIT_MOCAP", SHARED / "mocap"))
    if not (folder / "scaled_131_01.bvh").exists():
        pytest.skip(f"CMU clips not found in {folder}")
    return folder
