"""Snakemake script: list a corpus into a sharded manifest and a rejected-clips table."""

import logging

from torquelimits.core.tables import MANIFEST, REJECTED_CLIPS, write_table
from torquelimits.ingest.corpus import build_manifest

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
corpus = snakemake.params.corpus
manifest, rejected = build_manifest(corpus, corpus["shards"], strict=snakemake.params.strict)
for row in rejected.itertuples():
    logging.warning("rejected %s: %s", row.clip_id, row.reason)
logging.info("corpus %s: %d clips, %d frames, %d rejected", corpus["name"], len(manifest),
             manifest["frames"].sum(), len(rejected))
write_table(manifest, MANIFEST, snakemake.output.manifest)
write_table(rejected, REJECTED_CLIPS, snakemake.output.rejected)
