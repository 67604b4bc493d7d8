# Names shared by the rules, the start-up checks of the config, and the corpus listings.
from pathlib import Path

from torquelimits.ingest.listing import listing_paths, write_stamps

RESULTS = config["results"]
# The checkout that runs the workflow (its git commit goes into the package manifest).
WORKFLOW_DIR = str(Path(workflow.basedir).resolve())


def config_problems(config):
    """What is wrong with a config beyond its schema: each problem names the key."""
    problems = []
    names = [c["name"] for c in config["corpora"]]
    for name in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"corpora: the name {name!r} is used by {names.count(name)} corpora; names must be unique")
    demo_path = Path(config["demo"]["path"]).resolve()
    for i, c in enumerate(config["corpora"]):
        where = f"corpora[{i}] ({c['name']})"
        if c["format"] == "amass":
            if not c.get("body_model"):
                problems.append(f"{where}: format amass needs body_model (an SMPL-family model file)")
            elif not Path(c["body_model"]).is_file():
                problems.append(f"{where}: body_model {c['body_model']} does not exist")
        made_by_demo = Path(c["path"]).resolve() == demo_path
        if c.get("subjects") and not Path(c["subjects"]).is_file():
            if not (made_by_demo and Path(c["subjects"]).resolve().parent == demo_path):
                problems.append(f"{where}: subjects table {c['subjects']} does not exist")
        if not made_by_demo and not Path(c["path"]).is_dir():
            problems.append(f"{where}: path {c['path']} is not a folder")
    return problems


CONFIG_PROBLEMS = config_problems(config)
if CONFIG_PROBLEMS:
    raise ValueError("invalid config:\n  " + "\n  ".join(CONFIG_PROBLEMS))

CORPORA = {c["name"]: c for c in config["corpora"]}
# List every corpus that exists now (a corpus made by a rule is listed by the listing rule):
# stat every clip, hash the changed ones, rewrite a shard's listing only when it changed, so
# that exactly the shards with changed clips rerun.
for _corpus in CORPORA.values():
    if Path(_corpus["path"]).is_dir():
        write_stamps(_corpus, RESULTS)


wildcard_constraints:
    corpus="|".join(CORPORA),
    shard=r"\d+",


def corpus_shards(corpus):
    return list(range(CORPORA[corpus]["shards"]))


def listing(corpus):
    return listing_paths(RESULTS, CORPORA[corpus])


def motion_stores(corpus):
    return [f"{RESULTS}/{corpus}/motions/shard{k}.arrow" for k in corpus_shards(corpus)]


def model_receipt():
    m = config["model"]
    return f"{RESULTS}/models/{m['name']}/{m['version']}.receipt.json"
