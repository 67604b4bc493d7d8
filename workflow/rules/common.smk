# Names shared by the rules: where results go, the corpora by name, their shards.
RESULTS = config["results"]
CORPORA = {c["name"]: c for c in config["corpora"]}


wildcard_constraints:
    corpus="|".join(CORPORA),
    shard=r"\d+",
    joint=r"[A-Za-z0-9_-]+",


def corpus_shards(corpus):
    return list(range(CORPORA[corpus]["shards"]))


def model_receipt():
    m = config["model"]
    return f"{RESULTS}/models/{m['name']}/{m['version']}.receipt.json"


def model_joints():
    """Model joints of the limits stage, in config order: one limits_joint job each."""
    joints = config["limits"].get("joints")
    if joints is None:
        from torquelimits.limits.coordinates import DEFAULT_JOINTS

        joints = DEFAULT_JOINTS
    return list(joints)


def samples_files():
    """Every samples file, corpus by corpus in config order, shards in order."""
    return [f"{RESULTS}/{c}/samples/shard{s}.parquet" for c in CORPORA for s in corpus_shards(c)]


def samples_by_corpus():
    return {c: [f"{RESULTS}/{c}/samples/shard{s}.parquet" for s in corpus_shards(c)] for c in CORPORA}
