"""Snakemake script: one rigid-body model per subject of a corpus (torquelimits.body.subjects).

Inputs: ``snakemake.input.manifest`` (and ``rejected``, the manifest stage's rejected clips).
Params: ``corpus`` (the corpus config entry), ``body`` (density, cache_dir, anny_data_dir,
optional voxel_size) and ``strict``. Outputs: ``table`` (Parquet), ``plots`` (one PNG per
subject) and ``rejected`` (clips of subjects whose body could not be built, with the reason).
A corpus left without a clip stops the run with one sentence; every traceback goes to the log.
"""

import logging
import sys
from pathlib import Path

import pandas as pd

from torquelimits.body.segments import plot_segments, write_body_table
from torquelimits.body.subjects import build_subject_models
from torquelimits.core.tables import REJECTED_CLIPS, write_table

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
corpus = snakemake.params.corpus


def fail(message: str) -> None:
    logging.error(message)
    sys.exit(f"error: {message}")


try:
    manifest = pd.read_parquet(snakemake.input.manifest)
    if manifest.empty:
        rejected = pd.read_parquet(snakemake.input.rejected)
        fail(f"corpus {corpus['name']!r} has no usable clip left: all {len(rejected)} clips were rejected "
             f"(reasons in {snakemake.input.rejected})")
    failures = []

    def on_error(subject, error):
        if snakemake.params.strict:
            raise error
        logging.error("subject %s: %s", subject, error, exc_info=error)
        failures.append((subject, str(error)))

    models, reports = build_subject_models(manifest, corpus, snakemake.params.body, on_error=on_error)
    reasons = dict(failures)
    lost = manifest[manifest["subject"].astype(str).isin(reasons)]
    rejected = pd.DataFrame({"clip_id": lost["clip_id"], "path": lost["path"],
                             "reason": [reasons[str(s)] for s in lost["subject"]]},
                            columns=["clip_id", "path", "reason"])
    if not models:
        fail(f"corpus {corpus['name']!r} has no usable clip left: no subject's body could be built "
             f"({len(rejected)} clips rejected, reasons in {snakemake.output.rejected} and {snakemake.log[0]})")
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
    write_table(rejected, REJECTED_CLIPS, snakemake.output.rejected)
except SystemExit:
    raise
except Exception:
    logging.exception("body model of corpus %s failed", corpus["name"])
    raise
