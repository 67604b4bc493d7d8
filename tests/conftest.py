"""Shared test fixtures: where the shared test material lies, and a skip when it is absent."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
sys.path.insert(0, str(REPO / "src"))


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` beside the repository (test clips and reference tables)."""
    if not (SHARED / "mocap").is_dir():
        pytest.skip(f"shared test material not found at {SHARED} (only present on dev/CI machines)")
    return SHARED


@pytest.fixture(scope="session")
def cmu_walk(shared_dir: Path) -> Path:
    path = shared_dir / "mocap" / "cmu" / "02_01.bvh"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return path
