rule body_model:
    # One rigid-body model per subject (Anny mesh, or the corpus's SMPL-family model), 985 kg/m^3.
    input:
        manifest=f"{RESULTS}/{{corpus}}/manifest.parquet",
        rejected=f"{RESULTS}/{{corpus}}/rejected_clips.parquet",
    output:
        table=f"{RESULTS}/{{corpus}}/body/segments.parquet",
        plots=directory(f"{RESULTS}/{{corpus}}/body/plots"),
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
