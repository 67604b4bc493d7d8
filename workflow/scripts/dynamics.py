"""Snakemake script: contact forces and joint torques for one shard of a corpus."""

import logging

import pandas as pd

from torquelimits.body.segments import read_body_table
from torquelimits.core.tables import CLIP_SUMMARY, REJECTED_CLIPS, write_table
from torquelimits.dynamics.shard import DynamicsSettings, process_shard

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
shard = int(snakemake.wildcards.shard)
manifest = pd.read_parquet(snakemake.input.manifest)
settings = DynamicsSettings.from_config(
    {"dynamics": snakemake.params.dynamics, "contacts": snakemake.params.contacts, "qp": snakemake.params.qp},
    threads=snakemake.threads)
summaries, rejected = process_shard(manifest[manifest["shard"] == shard], snakemake.params.corpus,
                                    read_body_table(snakemake.input.body), settings, snakemake.output.samples,
                                    strict=snakemake.params.strict, log=logging.info)
write_table(summaries, CLIP_SUMMARY, snakemake.output.clips)
write_table(rejected, REJECTED_CLIPS, snakemake.output.rejected)
logging.info("shard %d: %d clips processed, %d rejected", shard, len(summaries), len(rejected))
