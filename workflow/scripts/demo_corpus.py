"""Snakemake script: write the built-in demo corpus (synthetic CMU-style BVH + subjects.csv)."""

import logging

from torquelimits.demo.corpus import write_demo_corpus

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
demo = snakemake.params.demo
paths = write_demo_corpus(snakemake.output.corpus, seed=demo["seed"], frame_rate=demo["frame_rate"],
                          duration_s=demo["duration_s"])
logging.info("demo corpus: %d clips written to %s", len(paths), snakemake.output.corpus)
