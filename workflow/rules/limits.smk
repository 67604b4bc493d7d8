rule limits:
    # Grids, networks and the published package, from the samples of every corpus. The
    # package folder is published atomically by the script and is deliberately not an output
    # (Snakemake deletes outputs before a rerun; a published version must never vanish).
    input:
        samples=[f"{RESULTS}/{c}/samples/shard{s}.parquet" for c in CORPORA for s in corpus_shards(c)],
        manifests=[f"{RESULTS}/{c}/manifest.parquet" for c in CORPORA],
        # Body mass and height per subject: the normalised limits and the Anderson bound.
        bodies=[f"{RESULTS}/{c}/body/segments.parquet" for c in CORPORA],
    output:
        receipt=model_receipt(),
    params:
        limits=config["limits"],
        config=config,
        corpora=list(CORPORA),
        workflow_dir=WORKFLOW_DIR,  # its git commit goes into the package manifest
    threads: 1
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/limits.log",
    benchmark:
        f"{RESULTS}/benchmarks/limits.tsv"
    script:
        "../scripts/build_limits.py"
