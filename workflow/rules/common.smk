# Names shared by the rules: where results go, the corpora by name, their shards.
RESULTS = config["results"]
CORPORA = {c["name"]: c for c in config["corpora"]}


wildcard_constraints:
    corpus="|".join(CORPORA),
    shard=r"\d+",


def corpus_shards(corpus):
    return list(range(CORPORA[corpus]["shards"]))


def model_receipt():
    m = config["model"]
    return f"{RESULTS}/models/{m['name']}/{m['version']}.receipt.json"
