"""End to end: the Snakemake workflow on a small demo corpus in a temporary folder.

Checks what a user relies on: the DAG runs from an empty folder, every modelled joint gets its
limits (both for hinges, the magnitude limit for 3-DoF joints), the lower limit lies below the
upper limit on every filled cell, the package's hashes verify, a rerun with the same content
is a no-op, and different content under the same version is refused.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml

from torquelimits.core import tables
from torquelimits.limits.coordinates import parse_joint_config
from torquelimits.limits.fit import resolve_limits_config
from torquelimits.package.publish import verify_package

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake"]


def run_workflow(workdir: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([*SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
                           "--configfile", str(workdir / "config.yaml"), "--cores", "2", "--quiet", *extra],
                          capture_output=True, text=True, timeout=1200)


@pytest.fixture(scope="module")
def workflow_run(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("workflow")
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    config.setdefault("demo", {})["duration_s"] = 4.0
    config.setdefault("limits", {}).setdefault("training", {}).update(max_epochs=3, samples_per_cell=20)
    config.setdefault("body", {})["cache_dir"] = str(workdir / "cache")
    (workdir / "config.yaml").write_text(yaml.safe_dump(config))
    result = run_workflow(workdir)
    assert result.returncode == 0, result.stderr[-4000:]
    return workdir, config


@pytest.mark.slow
def test_workflow_publishes_a_complete_verified_package(workflow_run):
    workdir, config = workflow_run
    package = workdir / "results" / "models" / config["model"]["name"] / config["model"]["version"]
    manifest = verify_package(package)
    assert manifest["version"] == config["model"]["version"]
    grids = pd.read_parquet(package / "grids.parquet")
    specs = parse_joint_config(resolve_limits_config(config["limits"])["joints"])
    for spec in specs:
        for side in spec.sides:
            limits = set(grids.loc[(grids["joint"] == spec.name) & (grids["side"] == side), "limit"])
            assert limits == ({"upper", "lower"} if spec.kind == "hinge" else {"upper"}), (spec.name, side)
            onnx = [p for p in package.glob(f"{spec.name}_{side}_*.onnx")]
            assert len(onnx) == len(limits)
    key = ["joint", "side", "angle_index", "velocity_index"]
    hinge = grids.pivot_table(index=key, columns="limit", values="value").dropna()
    # A cell of exactly top_k samples averages the same samples on both sides: equal up to rounding.
    assert (hinge["lower"] <= hinge["upper"] + 1e-9 * hinge["upper"].abs()).all()
    assert (package / "MODEL_CARD.md").is_file()
    summary = pd.read_parquet(workdir / "results" / "demo" / "clip_summary.parquet")
    assert len(summary) == 10 and (summary["frames_failed"] == 0).all()


@pytest.mark.slow
def test_every_table_between_stages_matches_its_schema(workflow_run):
    workdir, _ = workflow_run
    corpus = workdir / "results" / "demo"
    samples = sorted(corpus.glob("samples/shard*.parquet"))
    files = [(tables.MANIFEST, [corpus / "manifest.parquet", *corpus.glob("motions/shard*_manifest.parquet")]),
             (tables.INGEST_REJECTED, [corpus / "rejected_clips.parquet", *corpus.glob("motions/shard*_rejected.parquet")]),
             (tables.REJECTED_CLIPS, [*corpus.glob("samples/shard*_rejected.parquet")]),
             (tables.BODY_SEGMENTS, [corpus / "body" / "segments.parquet"]),
             (tables.SAMPLES, [p for p in samples if p.stem.removeprefix("shard").isdigit()]),
             (tables.CLIP_SUMMARY, [corpus / "clip_summary.parquet", *corpus.glob("samples/shard*_clips.parquet")]),
             (tables.ALL_REJECTED, [corpus / "all_rejected_clips.parquet"])]
    assert sum(len(paths) for _, paths in files) == 3 + 3 + 2 + 1 + 2 + 3 + 1
    for schema, paths in files:
        for path in paths:
            assert pq.read_schema(path).remove_metadata().equals(schema), path


@pytest.mark.slow
def test_rerun_is_a_no_op_and_changed_content_is_refused(workflow_run):
    workdir, config = workflow_run
    package = workdir / "results" / "models" / config["model"]["name"] / config["model"]["version"]
    before = {p.name: p.read_bytes() for p in package.iterdir() if p.is_file()}
    again = run_workflow(workdir, "--forcerun", "limits")
    assert again.returncode == 0, again.stderr[-4000:]
    receipt = json.loads((package.parent / f"{config['model']['version']}.receipt.json").read_text())
    assert receipt["status"] == "unchanged"
    changed = dict(config)
    changed["limits"] = {**config["limits"], "training": {**config["limits"]["training"], "seed": 1}}
    (workdir / "config.yaml").write_text(yaml.safe_dump(changed))
    refused = run_workflow(workdir)
    assert refused.returncode != 0 and "PackageVersionConflict" in refused.stderr
    after = {p.name: p.read_bytes() for p in package.iterdir() if p.is_file()}
    assert after == before, "a published version must never be overwritten"


@pytest.mark.slow
def test_invalid_config_names_the_bad_key(tmp_path):
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    config.setdefault("qp", {})["solver"] = "cvxpy"
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    result = run_workflow(tmp_path, "-n")
    assert result.returncode != 0
    output = result.stdout + result.stderr
    assert "['qp']['solver']" in output and "cvxpy" in output


@pytest.mark.slow
def test_lint_is_clean():
    result = subprocess.run([*SNAKEMAKE, "--lint", "--snakefile", str(REPO / "Snakefile"), "--directory", str(REPO)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
