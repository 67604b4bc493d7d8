rule body_model:
    # One rigid-body model per subject (Anny mesh, or the corpus's SMPL-family model), 985 kg/m^3.
    # It depends on the clips its bodies are built on and the subjects table, through the
    # listing file listing/body.tsv; the manifest and motion stores are ancient() so that a
    # clip edited elsewhere in the corpus does not rebuild every body (and rerun every shard).
    input:
        listing=f"{RESULTS}/{{corpus}}/listing/body.tsv",
        manifest=ancient(f"{RESULTS}/{{corpus}}/manifest.parquet"),
        rejected=ancient(f"{RESULTS}/{{corpus}}/rejected_clips.parquet"),
        stores=lambda w: [ancient(p) for p in motion_stores(w.corpus)],
    output:
        table=f"{RESULTS}/{{corpus}}/body/segments.parquet",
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
        body=config["body"],
        strict=config["strict"],
    conda:
        "../../environment.yml"
    log:
        f"{RESULTS}/logs/{{corpus}}/body_model.log",
    benchmark:
        f"{RESULTS}/benchmarks/{{corpus}}/body_model.tsv"
    script:
        "../scripts/body_model.py"
