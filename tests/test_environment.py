"""The two ways to install (pip lock file, conda environment) list the same pins."""

from __future__ import annotations

from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def test_environment_yml_has_exactly_the_lock_file_pins():
    lock = {line.strip() for line in (REPO / "requirements.lock").read_text().splitlines()
            if line.strip() and not line.startswith("#")}
    env = yaml.safe_load((REPO / "environment.yml").read_text())
    pip = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict))
    assert {p for p in pip if not p.startswith("-e")} == lock
    assert "python=3.11" in env["dependencies"]
    assert any(p.startswith("torch==2.13.0") for p in lock), "the CPU build on disk"
