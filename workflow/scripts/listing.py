"""Snakemake script: write a listing file of a corpus that has none yet (torquelimits.ingest.listing)."""

import logging

from torquelimits.ingest.listing import write_stamps

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(message)s")
written = write_stamps(snakemake.params.corpus, snakemake.params.results, only=snakemake.params.only)
logging.info("corpus %s: wrote %s", snakemake.params.corpus["name"], ", ".join(map(str, written)) or "nothing")
