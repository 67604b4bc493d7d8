rule manifest:
    # Every clip read and checked once; bad clips go to the rejected table, not the DAG.
    input:
        corpus=lambda w: CORPORA[w.corpus]["path"],
    output:
        manifest=f"{RESULTS}/{{corpus}}/manifest.parquet",
        rejected=f"{RESULTS}/{{corpus}}/rejected_clips.parquet",
    params:
        corpus=lambda w: CORPORA[w.corpus],
        strict=config["strict"],
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/manifest.log",
    benchmark:
        f"{RESULTS}/benchmarks/{{corpus}}/manifest.tsv"
    script:
        "../scripts/manifest.py"
