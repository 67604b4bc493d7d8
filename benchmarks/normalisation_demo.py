"""Do normalised limits (N m/(kg m)) agree better across subjects than absolute ones?

Usage: ``python benchmarks/normalisation_demo.py WORKDIR`` where WORKDIR holds a finished run
(``config.yaml`` and ``results/``; e.g. ``snakemake --cores 2`` on the demo corpus). For every
joint side of the package it builds each subject's own grids on the package's cells, once from
absolute torques and once from torque / (mass x height) rescaled to the mean mass x height,
and prints the mean |subject 1 - subject 2| over the cells both fill (N m).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

import torquelimits
from torquelimits.core.config import complete_config
from torquelimits.limits import grids as lg
from torquelimits.limits.coordinates import joint_coordinate_table
from torquelimits.limits.fit import resolve_limits_config
from torquelimits.package.load import joint_key


def main(workdir: Path) -> None:
    config = complete_config(yaml.safe_load((workdir / "config.yaml").read_text()))
    limits_config = resolve_limits_config(config["limits"])
    results = workdir / config["results"]
    package = torquelimits.load(results / "models" / config["model"]["name"] / config["model"]["version"])
    corpus = config["corpora"][0]["name"]
    samples = pd.concat([pd.read_parquet(p) for p in sorted((results / corpus / "samples").glob("shard*[0-9].parquet"))])
    sizes = pd.read_parquet(results / corpus / "body" / "segments.parquet").groupby("subject")[["total_mass", "height"]].first()
    if len(sizes) != 2:
        raise SystemExit(f"needs exactly two subjects, found {list(sizes.index)}")
    factor = sizes["total_mass"] * sizes["height"]
    coords, _, _ = joint_coordinate_table(samples, limits_config["joints"], limits_config["qp_status_used"])
    g = limits_config["grid"]
    rule = lg.GridRule(angle_bins=g["angle_bins"], velocity_bins=g["velocity_bins"], top_fraction=g["top_fraction"],
                       count_threshold=g["count_threshold"], top_k=g["top_k"])
    print(f"subjects: " + ", ".join(f"{s} {r.total_mass:.1f} kg {r.height:.2f} m" for s, r in sizes.iterrows()))
    print(f"{'joint':<20} {'cells':>5} {'absolute N m':>13} {'normalised N m':>15}")
    total = {"absolute": 0.0, "normalised": 0.0}
    first, second = sizes.index
    for (joint, side), rows in coords.groupby(["model_joint", "side"], sort=False):
        pooled = package.grid(joint_key(joint, side))
        own = {}
        for subject, subject_rows in rows.groupby("subject"):
            for kind, scale in (("absolute", 1.0), ("normalised", factor.mean() / factor[subject])):
                own[subject, kind] = lg.build_limit_grid(
                    subject_rows["angle"].to_numpy(), subject_rows["velocity"].to_numpy(),
                    subject_rows["torque"].to_numpy() * scale, joint=joint, side=side, kind=pooled.kind, rule=rule,
                    angle_range=(pooled.angle_edges[0], pooled.angle_edges[-1]),
                    velocity_range=(pooled.velocity_edges[0], pooled.velocity_edges[-1]))
        both = ~own[first, "absolute"].filled & ~own[second, "absolute"].filled
        gap = {kind: float(np.mean([np.abs(own[first, kind].limits[k] - own[second, kind].limits[k])[both].mean()
                                    for k in own[first, kind].limits])) for kind in total}
        for kind in total:
            total[kind] += gap[kind]
        print(f"{joint_key(joint, side):<20} {int(both.sum()):>5} {gap['absolute']:>13.2f} {gap['normalised']:>15.2f}")
    print(f"{'sum':<20} {'':>5} {total['absolute']:>13.2f} {total['normalised']:>15.2f}")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
