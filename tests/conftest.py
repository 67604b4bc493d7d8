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


@pytest.fixture(scope="session")
def anny_cmu_body():
    """Build an Anny body on a CMU skeleton (the first build on a machine takes about a minute)."""
    from torquelimits.anny_body import anny_body_mesh, fit_anny_phenotype
    from torquelimits.body import CMU_ANNY_SEGMENT_MAP, build_body_model

    def build(skeleton, height=None, mass=None):
        phenotype = fit_anny_phenotype(skeleton, height=height, mass=mass)
        model, _ = build_body_model(anny_body_mesh(phenotype), skeleton, CMU_ANNY_SEGMENT_MAP, subject="cmu")
        return model

    return build
