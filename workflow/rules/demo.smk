rule demo_corpus:
    # The built-in demo corpus: synthetic BVH clips made by the package, from a seed.
    output:
        corpus=directory(config["demo"]["path"]),
    params:
        demo=config["demo"],
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/demo_corpus.log",
    script:
        "../scripts/demo_corpus.py"
