"""Snakemake script: gather the per-clip summaries and rejected clips of a corpus."""

import logging

import pandas as pd

logging.basicConfig(filename=snakemake.log[0], level=logging.INFO, format="%(asctime)s %(message)s")
summary = pd.concat([pd.read_parquet(p) for p in snakemake.input.clips], ignore_index=True)
rejected = pd.concat([pd.read_parquet(p).assign(stage=stage) for stage, paths in
                      (("manifest", [snakemake.input.manifest_rejected]), ("body", [snakemake.input.body_rejected]),
                       ("dynamics", snakemake.input.rejected))
                      for p in paths], ignore_index=True)
summary.sort_values("clip").to_parquet(snakemake.output.summary, index=False)
rejected.to_parquet(snakemake.output.rejected, index=False)
if len(summary):
    logging.info("%d clips: residual force median %.1f %% BW (p95 %.1f %%), contact in %.0f %% of frames",
                 len(summary), summary["residual_force_median_pct_bw"].median(),
                 summary["residual_force_p95_pct_bw"].median(), 100 * summary["contact_fraction"].mean())
logging.info("%d clips rejected", len(rejected))
