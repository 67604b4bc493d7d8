"""Snakemake script: the corpus manifest and rejected clips from the shards' tables."""

import logging

import pandas as pd

from torquelimits.core.atomic import write_parquet

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(message)s")
manifest = pd.concat([pd.read_parquet(p) for p in snakemake.input.manifests], ignore_index=True)
rejected = pd.concat([pd.read_parquet(p) for p in snakemake.input.rejected], ignore_index=True)
manifest = manifest.sort_values("clip_id", ignore_index=True)
rejected = rejected.sort_values("clip_id", ignore_index=True)
for row in rejected.itertuples():
    logging.warning("rejected %s: %s", row.clip_id, row.reason)
write_parquet(manifest, snakemake.output.manifest)
write_parquet(rejected, snakemake.output.rejected)
logging.info("%d clips, %d frames, %d rejected", len(manifest), manifest["frames"].sum(), len(rejected))
