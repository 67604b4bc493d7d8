"""Snakemake script: one rigid-body model per subject of a corpus (torquelimits.body.subjects).

Inputs: ``manifest``, ``rejected`` (the corpus's tables), ``stores`` (motion stores by shard).
Params: ``corpus`` (the corpus config entry), ``body`` (density, cache_dir, anny_data_dir,
optional voxel_size) and ``strict``. Outputs: ``table`` (Parquet), ``plots`` (a directory with
one PNG per subject), ``record`` (the clips the bodies were built on, for the change detection
of torquelimits.ingest.listing) and ``rejected`` (the clips of subjects whose body could not be
built, with the reason); log: one summary line per subject, and every traceback. A corpus left
without a clip stops the run with one sentence. Outputs are written under temporary names and
renamed.
"""

import logging
import re
import sys

import pandas as pd

from torquelimits.body.files import plot_segments, write_body_table
from torquelimits.body.subjects import build_subject_models
from torquelimits.core.atomic import atomic_directory, atomic_path, write_text
from torquelimits.core.tables import REJECTED_CLIPS, write_table
from torquelimits.ingest.listing import body_clip_walk, body_record_json, body_stamp_text, subjects_sha256
from torquelimits.ingest.motion_store import MotionStore

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(message)s")
corpus = snakemake.params.corpus


def fail(message: str) -> None:
    logging.error(message)
    sys.exit(f"error: {message}")


try:
    manifest = pd.read_parquet(snakemake.input.manifest)
    rejected = pd.read_parquet(snakemake.input.rejected)
    if manifest.empty:
        fail(f"corpus {corpus['name']!r} has no usable clip left: all {len(rejected)} clips were rejected "
             f"(reasons in {snakemake.input.rejected})")
    stores = {int(re.search(r"shard(\d+)\.arrow$", p).group(1)): MotionStore(p) for p in snakemake.input.stores}
    failures = []

    def on_error(subject, error):
        if snakemake.params.strict:
            raise error
        logging.error("subject %s: %s", subject, error, exc_info=error)
        failures.append((subject, str(error)))

    models, reports = build_subject_models(manifest, corpus, snakemake.params.body, stores, on_error=on_error)
    reasons = dict(failures)
    lost = manifest[manifest["subject"].astype(str).isin(reasons)]
    body_rejected = pd.DataFrame({"clip_id": lost["clip_id"], "path": lost["path"],
                                  "reason": [reasons[str(s)] for s in lost["subject"]]},
                                 columns=["clip_id", "path", "reason"])
    if not models:
        fail(f"corpus {corpus['name']!r} has no usable clip left: no subject's body could be built "
             f"({len(body_rejected)} clips rejected, reasons in {snakemake.log[0]})")
    with atomic_directory(snakemake.output.plots) as plots:
        for model, report in zip(models, reports):
            for bone in report.bones.itertuples():
                logging.info("subject %s bone %s: mesh %.3f m, skeleton %.3f m, ratio %.3f, mass %.3f kg",
                             model.subject, bone.segment, bone.mesh_length, bone.skeleton_length,
                             bone.length_ratio, bone.mass)
            plot_segments(report.mesh, plots / f"{model.subject}.png",
                          title=f"subject {model.subject}: {model.total_mass:.1f} kg, {model.height:.2f} m")
            logging.info("subject %s: total mass %.2f kg, height %.3f m, BMI %.1f (body %s, skeleton of %s, "
                         "voxel volume factor %.4f)", model.subject, model.total_mass, model.height, model.bmi,
                         report.body_source, report.clip, report.volume_factor)
    with atomic_path(snakemake.output.table) as tmp:
        write_body_table(models, tmp)
    write_table(body_rejected, REJECTED_CLIPS, snakemake.output.rejected)
    # What these bodies were built from: each subject's clips up to its first good one.
    bad = rejected[rejected["duplicate_of"].fillna("") == ""]
    bad_set = set(zip(bad["clip_id"], bad["sha256"].fillna("")))
    clips = list(zip(manifest["subject"], manifest["clip_id"], manifest["sha256"]))
    clips += list(zip(bad["subject"], bad["clip_id"], bad["sha256"].fillna("")))
    walk = body_clip_walk(clips, bad_set)
    write_text(snakemake.output.record, body_record_json(body_stamp_text(walk, subjects_sha256(corpus)),
                                                         [(c, h) for _, c, h in walk if (c, h) in bad_set]))
except SystemExit:
    raise
except Exception:
    logging.exception("body model of corpus %s failed", corpus["name"])
    raise
