"""Shared fixtures: real scenes from ../shared/data (or $SPLATFIELD_DATA), skipped when absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import splatfield  # noqa: F401  (first: its OpenMP wait policy must be set before torch loads libgomp)

REPO = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    env = os.environ.get("SPLATFIELD_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def scene_path(name: str) -> Path:
    """Path of a shared scene; skips the calling test with the reason when the file is absent."""
    path = data_dir() / "scenes" / name
    if not path.exists():
        pytest.skip(f"shared scene {name} not found at {path} (set SPLATFIELD_DATA to the data folder)")
    return path


def multiview_path(name: str) -> Path:
    """Path of a shared multi-view folder (photos + cameras); skips the calling test when it is absent."""
    path = data_dir() / "multiview" / name
    if not path.is_dir():
        pytest.skip(f"shared multi-view data {name} not found at {path} (set SPLATFIELD_DATA to the data folder)")
    return path


@pytest.fixture
def shared_scene():
    return scene_path


@pytest.fixture(scope="module")
def temple_dir() -> Path:
    """The shared templeSparseRing folder (Middlebury), or skip."""
    return multiview_path("templeSparseRing")


@pytest.fixture
def splat_transform() -> Path:
    """The @playcanvas/splat-transform CLI installed by `make test` (npm), or skip."""
    exe = REPO / "node_modules" / ".bin" / "splat-transform"
    if not exe.exists():
        pytest.skip("@playcanvas/splat-transform not installed (run `npm install` in the repository root)")
    return exe
