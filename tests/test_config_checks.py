"""Config mistakes stop the workflow at start-up with a message naming the key."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from torquelimits.ingest.corpus import corpus_config_problems

REPO = Path(__file__).resolve().parents[1]
DEMO = {"name": "demo", "path": "results/demo_corpus", "format": "bvh", "subjects": "results/demo_corpus/subjects.csv",
        "shards": 2}


def test_corpus_config_problems(tmp_path):
    folder = tmp_path / "clips"
    folder.mkdir()
    other = {"name": "demo", "path": str(folder), "format": "bvh", "shards": 1}
    assert corpus_config_problems([DEMO], generated=["results/demo_corpus"]) == []
    assert corpus_config_problems([DEMO, other], generated=["results/demo_corpus"]) == [
        "corpora: the name 'demo' is used by 2 corpora; names must be unique"]
    amass = {"name": "a", "path": str(folder), "format": "amass", "body_model": None, "shards": 1}
    assert corpus_config_problems([amass]) == ["corpora[0] (a): format amass needs body_model (an SMPL-family model file)"]
    amass["body_model"] = str(tmp_path / "smplh.npz")
    assert corpus_config_problems([amass]) == [f"corpora[0] (a): body_model {tmp_path / 'smplh.npz'} does not exist"]
    missing = dict(other, name="m", subjects=str(tmp_path / "nope.csv"), path=str(tmp_path / "gone"))
    assert corpus_config_problems([missing]) == [f"corpora[0] (m): subjects table {tmp_path / 'nope.csv'} does not exist",
                                                 f"corpora[0] (m): path {tmp_path / 'gone'} is not a folder"]


@pytest.mark.slow  # runs Snakemake (a dry run) once per case
@pytest.mark.parametrize("change,message", [
    (lambda c, d: c["corpora"].append(dict(c["corpora"][0], path=str(d))), "the name 'demo' is used by 2 corpora"),
    (lambda c, d: c["corpora"].append(dict(c["corpora"][0], name="am", path=str(d), format="amass", subjects=None)),
     "corpora[1] (am): format amass needs body_model"),
    (lambda c, d: c["corpora"].append(dict(c["corpora"][0], name="s", path=str(d), subjects=str(d / "x.csv"))),
     "corpora[1] (s): subjects table"),
])
def test_config_mistakes_stop_the_workflow_at_start_up(tmp_path, change, message):
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    change(config, tmp_path)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    result = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--directory",
                             str(tmp_path), "--configfile", str(tmp_path / "config.yaml"), "-n"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode != 0
    assert message in result.stdout + result.stderr
    assert not (tmp_path / "results").exists()  # stopped before doing anything
