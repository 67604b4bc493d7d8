"""Config mistakes stop the workflow at start-up with a message naming the key: one line per
problem (key, value, what is allowed), corpora that overlap by folder or by content."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from torquelimits.ingest.corpus import corpus_config_problems
from torquelimits.ingest.listing import list_corpus
from torquelimits.ingest.overlap import shared_clip_problems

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


def test_corpora_in_one_folder_or_nested_are_refused(tmp_path):
    folder = tmp_path / "clips"
    (folder / "inner").mkdir(parents=True)
    (tmp_path / "link").symlink_to(folder)
    one = {"name": "one", "path": str(folder), "format": "bvh", "shards": 1}
    for same in (str(folder) + "/", str(tmp_path / "link"), str(folder / "inner" / "..")):
        assert corpus_config_problems([one, dict(one, name="two", path=same)]) == [
            f"corpora[0] (one) and corpora[1] (two): the same folder {folder}; each clip would be counted twice: "
            "list the folder once"]
    inner = dict(one, name="inner", path=str(folder / "inner"))
    for pair, outer_index in (([one, inner], 0), ([inner, one], 1)):
        (problem,) = corpus_config_problems(pair)
        assert problem == (f"corpora[{1 - outer_index}] (inner): folder {folder / 'inner'} is inside the folder "
                           f"{folder} of corpora[{outer_index}] (one); its clips would be counted twice: "
                           "list only one of them")
    sibling = tmp_path / "clips2"  # a name that starts like the other folder's is not inside it
    sibling.mkdir()
    assert corpus_config_problems([one, dict(one, name="two", path=str(sibling))]) == []


def test_a_clip_in_two_corpora_is_refused_with_both_files(tmp_path):
    corpora = {}
    for name, files in (("a", {"01_01.bvh": b"walk", "01_02.bvh": b"run", "empty_1.bvh": b""}),
                        ("b", {"x/02_01.bvh": b"walk", "02_02.bvh": b"jump", "empty_2.bvh": b""}),
                        ("c", {"03_01.bvh": b"hop"})):
        for rel, data in files.items():
            (tmp_path / name / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / name / rel).write_bytes(data)
        corpus = {"name": name, "path": str(tmp_path / name), "format": "bvh", "shards": 2}
        corpora[name] = (corpus, list_corpus(corpus))
    assert shared_clip_problems(corpora) == [
        f"corpora a and b share 1 clip(s) by content ({tmp_path / 'a' / '01_01.bvh'} = {tmp_path / 'b' / 'x' / '02_01.bvh'}); "
        "a clip in two corpora would be counted twice: remove it from one of them"]
    del corpora["b"]
    assert shared_clip_problems(corpora) == []  # empty files are not compared


def _failed_dry_run(folder):
    """Stdout and stderr of ``snakemake -n`` on ``folder/config.yaml``, which must fail."""
    result = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--directory",
                             str(folder), "--configfile", str(folder / "config.yaml"), "-n"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode != 0
    return result.stdout + result.stderr


@pytest.mark.slow  # runs Snakemake (a dry run) once per case
@pytest.mark.parametrize("change,message", [
    (lambda c, d: c["corpora"].append(dict(c["corpora"][0], path=str(d))), "the name 'demo' is used by 2 corpora"),
    (lambda c, d: c["corpora"].append(dict(c["corpora"][0], name="am", path=str(d), format="amass", subjects=None)),
     "corpora[1] (am): format amass needs body_model"),
    (lambda c, d: c["corpora"].append(dict(c["corpora"][0], name="s", path=str(d), subjects=str(d / "x.csv"))),
     "corpora[1] (s): subjects table"),
    (lambda c, d: c["corpora"].append(dict(c["corpora"][0], name="again", path=c["corpora"][0]["path"] + "/")),
     "corpora[0] (demo) and corpora[1] (again): the same folder"),
    (lambda c, d: c["corpora"][0].update(lenght_unit=c["corpora"][0].pop("length_unit")),
     "config: unknown key corpora[0].lenght_unit = 0.056444 (did you mean length_unit?); allowed in corpora[0]: name,"),
])
def test_config_mistakes_stop_the_workflow_at_start_up(tmp_path, change, message):
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    change(config, tmp_path)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    output = _failed_dry_run(tmp_path)
    assert message in output
    assert "Failed validating" not in output and len(output.splitlines()) < 10  # no schema dump
    assert not (tmp_path / "results").exists()  # stopped before doing anything


@pytest.mark.slow  # runs Snakemake (a dry run)
def test_corpora_that_share_a_clip_stop_the_workflow_at_start_up(tmp_path):
    for name, data in (("a", b"one"), ("b", b"one")):
        (tmp_path / name).mkdir()
        (tmp_path / name / f"{name}_01.bvh").write_bytes(data)
    config = {"corpora": [{"name": n, "path": str(tmp_path / n)} for n in "ab"]}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    output = _failed_dry_run(tmp_path)
    assert (f"corpora a and b share 1 clip(s) by content ({tmp_path / 'a' / 'a_01.bvh'} = {tmp_path / 'b' / 'b_01.bvh'})"
            in output), output[-2000:]
    assert not (tmp_path / "results" / "a" / "listing" / "shard0.tsv").exists()  # no stamp written
    assert not (tmp_path / "results" / "run.lock").exists()  # the lock ended with the refused run
