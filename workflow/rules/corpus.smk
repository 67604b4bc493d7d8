# The corpus stage: listing files, one ingest job per shard into the motion store, the manifest.
# A shard's ingest depends on its listing file, which changes only when one of its clips does
# (torquelimits.ingest.listing), so an edited or added clip reruns only its shard.


rule listing_shard:
    # A shard's listing file when it does not exist yet (a corpus made by an earlier rule, such
    # as the demo); afterwards the start-up listing (common.smk) keeps it up to date.
    # ancient(): a folder's mtime says nothing about its clips (a subfolder's edit leaves it).
    input:
        corpus=lambda w: ancient(CORPORA[w.corpus]["path"]),
    output:
        stamp=f"{RESULTS}/{{corpus}}/listing/shard{{shard}}.tsv",
    params:
        corpus=lambda w: CORPORA[w.corpus],
        only=lambda w: int(w.shard),
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/listing_shard{{shard}}.log",
    script:
        "../scripts/listing.py"


rule listing_body:
    # The clips the body models depend on (each subject's first usable clip), as above.
    input:
        corpus=lambda w: ancient(CORPORA[w.corpus]["path"]),
    output:
        stamp=f"{RESULTS}/{{corpus}}/listing/body.tsv",
    params:
        corpus=lambda w: CORPORA[w.corpus],
        only="body",
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/listing_body.log",
    script:
        "../scripts/listing.py"


rule ingest:
    # Every clip of a shard read once, checked against its listed hash, written to the shard's
    # motion store; bad clips and duplicates go to the shard's rejected table, not the DAG.
    input:
        corpus=lambda w: ancient(CORPORA[w.corpus]["path"]),
        listing=f"{RESULTS}/{{corpus}}/listing/shard{{shard}}.tsv",
    output:
        store=f"{RESULTS}/{{corpus}}/motions/shard{{shard}}.arrow",
        # The store's size, SHA-256 and writer, checked by every job that reads it (core.digests).
        store_sha256=f"{RESULTS}/{{corpus}}/motions/shard{{shard}}.arrow.sha256",
        manifest=f"{RESULTS}/{{corpus}}/motions/shard{{shard}}_manifest.parquet",
        rejected=f"{RESULTS}/{{corpus}}/motions/shard{{shard}}_rejected.parquet",
        record=f"{RESULTS}/{{corpus}}/motions/shard{{shard}}_listing.tsv",
    params:
        corpus=lambda w: CORPORA[w.corpus],
        strict=config["strict"],
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/ingest_shard{{shard}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/{{corpus}}/ingest_shard{{shard}}.tsv"
    script:
        "../scripts/ingest.py"


rule manifest:
    # The corpus manifest and rejected clips: the shards' tables, by clip id.
    input:
        manifests=lambda w: expand(f"{RESULTS}/{w.corpus}/motions/shard{{s}}_manifest.parquet", s=corpus_shards(w.corpus)),
        rejected=lambda w: expand(f"{RESULTS}/{w.corpus}/motions/shard{{s}}_rejected.parquet", s=corpus_shards(w.corpus)),
    output:
        manifest=f"{RESULTS}/{{corpus}}/manifest.parquet",
        rejected=f"{RESULTS}/{{corpus}}/rejected_clips.parquet",
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/manifest.log",
    benchmark:
        f"{RESULTS}/benchmarks/{{corpus}}/manifest.tsv"
    script:
        "../scripts/manifest.py"
