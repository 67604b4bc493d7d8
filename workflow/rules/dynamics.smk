rule dynamics:
    # Contact forces and joint torques for every frame of one shard of a corpus.
    input:
        store=f"{RESULTS}/{{corpus}}/motions/shard{{shard}}.arrow",
        manifest=f"{RESULTS}/{{corpus}}/motions/shard{{shard}}_manifest.parquet",
        body=f"{RESULTS}/{{corpus}}/body/segments.parquet",
        # The digests their writers recorded: the job checks both files against them first.
        store_sha256=f"{RESULTS}/{{corpus}}/motions/shard{{shard}}.arrow.sha256",
        body_sha256=f"{RESULTS}/{{corpus}}/body/segments.parquet.sha256",
    output:
        samples=f"{RESULTS}/{{corpus}}/samples/shard{{shard}}.parquet",
        # The samples file's size, SHA-256 and writer (core.digests.write_hash_record).
        samples_sha256=f"{RESULTS}/{{corpus}}/samples/shard{{shard}}.parquet.sha256",
        clips=f"{RESULTS}/{{corpus}}/samples/shard{{shard}}_clips.parquet",
        rejected=f"{RESULTS}/{{corpus}}/samples/shard{{shard}}_rejected.parquet",
    params:
        corpus=lambda w: CORPORA[w.corpus],
        dynamics=config["dynamics"],
        contacts=config["contacts"],
        qp=config["qp"],
        strict=config["strict"],
    # One thread per shard: two shard processes beat one process with a 2-thread QP map
    # (benchmarks/bench_dynamics.py: about 1.9x against 1x on 2 cores).
    threads: 1
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/dynamics_shard{{shard}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/{{corpus}}/dynamics_shard{{shard}}.tsv"
    script:
        "../scripts/dynamics.py"


rule clip_summary:
    # Per-clip residuals and contact fractions of all shards, plus every rejected clip.
    input:
        clips=lambda w: expand(f"{RESULTS}/{w.corpus}/samples/shard{{s}}_clips.parquet", s=corpus_shards(w.corpus)),
        rejected=lambda w: expand(
            f"{RESULTS}/{w.corpus}/samples/shard{{s}}_rejected.parquet", s=corpus_shards(w.corpus)
        ),
        manifest_rejected=f"{RESULTS}/{{corpus}}/rejected_clips.parquet",
        body_rejected=f"{RESULTS}/{{corpus}}/body/rejected_clips.parquet",
    output:
        summary=f"{RESULTS}/{{corpus}}/clip_summary.parquet",
        rejected=f"{RESULTS}/{{corpus}}/all_rejected_clips.parquet",
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/clip_summary.log",
    benchmark:
        f"{RESULTS}/benchmarks/{{corpus}}/clip_summary.tsv"
    script:
        "../scripts/clip_summary.py"
