rule body_model:
    # One rigid-body model per subject of body part {part} (Anny mesh, or the corpus's
    # SMPL-family model), 985 kg/m^3; a subject takes seconds, so a corpus of many subjects
    # spreads them over one job per shard. It depends on the clips its bodies are built on and
    # the subjects table, through the listing file listing/body.tsv; the manifest and motion
    # stores are ancient() so that a clip edited elsewhere in the corpus does not rebuild every
    # body (and rerun every shard).
    input:
        listing=f"{RESULTS}/{{corpus}}/listing/body.tsv",
        manifest=ancient(f"{RESULTS}/{{corpus}}/manifest.parquet"),
        rejected=ancient(f"{RESULTS}/{{corpus}}/rejected_clips.parquet"),
        stores=lambda w: [ancient(p) for p in motion_stores(w.corpus)],
        # Their recorded digests: the job checks the stores against them before reading.
        stores_sha256=lambda w: [ancient(f"{p}.sha256") for p in motion_stores(w.corpus)],
    output:
        table=f"{RESULTS}/{{corpus}}/body/part{{part}}/segments.parquet",
        table_sha256=f"{RESULTS}/{{corpus}}/body/part{{part}}/segments.parquet.sha256",
        plots=directory(f"{RESULTS}/{{corpus}}/body/part{{part}}/plots"),
        rejected=f"{RESULTS}/{{corpus}}/body/part{{part}}/rejected_clips.parquet",
    params:
        corpus=lambda w: CORPORA[w.corpus],
        body=config["body"],
        strict=config["strict"],
        part=lambda w: int(w.part),
        parts=lambda w: len(body_parts(w.corpus)),
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/body_model_part{{part}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/{{corpus}}/body_model_part{{part}}.tsv"
    script:
        "../scripts/body_model.py"


rule body_merge:
    # The corpus's body table, plots and rejected clips from its body parts, in subject order,
    # and the record of the clips the bodies were built on (change detection, listing.py).
    input:
        tables=lambda w: expand(f"{RESULTS}/{w.corpus}/body/part{{p}}/segments.parquet", p=body_parts(w.corpus)),
        tables_sha256=lambda w: expand(f"{RESULTS}/{w.corpus}/body/part{{p}}/segments.parquet.sha256",
                                       p=body_parts(w.corpus)),
        plots=lambda w: expand(f"{RESULTS}/{w.corpus}/body/part{{p}}/plots", p=body_parts(w.corpus)),
        rejected_parts=lambda w: expand(f"{RESULTS}/{w.corpus}/body/part{{p}}/rejected_clips.parquet",
                                        p=body_parts(w.corpus)),
        manifest=ancient(f"{RESULTS}/{{corpus}}/manifest.parquet"),
        rejected=ancient(f"{RESULTS}/{{corpus}}/rejected_clips.parquet"),
    output:
        table=f"{RESULTS}/{{corpus}}/body/segments.parquet",
        # Its size, SHA-256 and writer, checked by the dynamics and limits jobs that read it.
        table_sha256=f"{RESULTS}/{{corpus}}/body/segments.parquet.sha256",
        plots=report(
            directory(f"{RESULTS}/{{corpus}}/body/plots"),
            patterns=["{subject}.png"],
            caption="../report/body.rst",
            category="2 Body models",
        ),
        record=f"{RESULTS}/{{corpus}}/body/clips.json",
        rejected=f"{RESULTS}/{{corpus}}/body/rejected_clips.parquet",
    params:
        corpus=lambda w: CORPORA[w.corpus],
        logs=lambda w: expand(f"{RESULTS}/logs/{w.corpus}/body_model_part{{p}}.log", p=body_parts(w.corpus)),
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/body_merge.log",
    script:
        "../scripts/body_merge.py"
