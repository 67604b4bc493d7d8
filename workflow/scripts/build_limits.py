"""Snakemake script: samples Parquet files -> published torque-limit package (issue 5).

Inputs: ``snakemake.input.samples`` (list of samples Parquet files, possibly several
corpora), ``snakemake.input.manifests`` (corpus manifests with clip_id, path,
sha256) and optionally ``snakemake.input.bodies`` (each corpus's body table, in the order of
``snakemake.params.corpora``: subject masses and heights for the normalised limits).
Params: ``snakemake.params.limits`` (the ``limits`` config section) and
``snakemake.params.config`` (the full config).  Output: ``snakemake.output.receipt``,
a small JSON file.  The package directory itself is not a Snakemake output, because
Snakemake deletes outputs before a rerun and a published version must never vanish;
it is published atomically by :func:`torquelimits.package.publish.build_and_publish`.
No ``from __future__`` import: Snakemake prepends a preamble to this file.
"""

import json
import logging
from pathlib import Path

import pandas as pd
import torch

from torquelimits.limits.coordinates import REQUIRED_COLUMNS, parse_joint_config
from torquelimits.limits.fit import resolve_limits_config
from torquelimits.core.atomic import write_json
from torquelimits.package.normalised import subject_sizes
from torquelimits.package.provenance import git_state
from torquelimits.package.publish import build_and_publish


def main(snakemake) -> None:  # noqa: ANN001 - the object Snakemake injects
    logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
    torch.set_num_threads(1)  # one thread per process: determinism and a fair share of the CPU
    samples_files = [Path(p) for p in snakemake.input.samples]
    manifest_files = [Path(p) for p in snakemake.input.manifests]
    if not samples_files:
        raise ValueError("build_limits: snakemake.input.samples is empty")
    # Only the modelled joints' rows and the columns the limits use: memory scales with those.
    joints = sorted({name for spec in parse_joint_config(resolve_limits_config(snakemake.params.limits)["joints"])
                     for name in spec.sides.values()})
    samples = pd.concat([pd.read_parquet(p, columns=list(REQUIRED_COLUMNS), filters=[("joint", "in", joints)])
                         for p in samples_files], ignore_index=True)
    manifests = [pd.read_parquet(p) for p in manifest_files]
    bodies = list(getattr(snakemake.input, "bodies", []) or [])
    sizes = (subject_sizes({corpus: pd.read_parquet(p, columns=["subject", "total_mass", "height"])
                            for corpus, p in zip(snakemake.params.corpora, bodies, strict=True)})
             if bodies else None)
    # The checkout that ran the workflow, not the one torquelimits was imported from.
    workflow_dir = getattr(snakemake.params, "workflow_dir", None)
    receipt = build_and_publish(samples, manifests, dict(snakemake.params.limits),
                                dict(snakemake.params.config), input_files=samples_files,
                                git=git_state(Path(workflow_dir)) if workflow_dir else None,
                                subject_sizes=sizes)
    write_json(snakemake.output.receipt, receipt)
    logging.info("limits from %d samples rows: %s", len(samples), json.dumps(receipt, sort_keys=True))


if "snakemake" in globals():  # run by Snakemake's script directive
    main(snakemake)  # type: ignore[name-defined]  # noqa: F821
