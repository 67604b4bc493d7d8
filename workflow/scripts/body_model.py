"""Snakemake script: one rigid-body model per subject of a corpus (torquelimits.body.subjects).

Inputs: ``snakemake.input.manifest``. Params: ``corpus`` (the corpus config entry) and ``body``
(density, cache_dir, anny_data_dir, optional voxel_size). Outputs: ``table`` (Parquet) and
``plots`` (a directory with one PNG per subject); log: one summary line per subject.
"""

import logging
from pathlib import Path

import pandas as pd

from torquelimits.body.files import plot_segments, write_body_table
from torquelimits.body.subjects import build_subject_models

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
models, reports = build_subject_models(pd.read_parquet(snakemake.input.manifest), snakemake.params.corpus,
                                       snakemake.params.body)
plots = Path(snakemake.output.plots)
plots.mkdir(parents=True, exist_ok=True)
for model, report in zip(models, reports):
    for bone in report.bones.itertuples():
        logging.info("subject %s bone %s: mesh %.3f m, skeleton %.3f m, ratio %.3f, mass %.3f kg",
                     model.subject, bone.segment, bone.mesh_length, bone.skeleton_length, bone.length_ratio,
                     bone.mass)
    plot_segments(report.mesh, plots / f"{model.subject}.png",
                  title=f"subject {model.subject}: {model.total_mass:.1f} kg, {model.height:.2f} m")
    logging.info("subject %s: total mass %.2f kg, height %.3f m, BMI %.1f (body %s, skeleton of %s, "
                 "voxel volume factor %.4f)", model.subject, model.total_mass, model.height, model.bmi,
                 report.body_source, report.clip, report.volume_factor)
write_body_table(models, snakemake.output.table)
