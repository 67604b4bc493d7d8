"""Human-readable parts of a package: the Figure-3-style plots and ``MODEL_CARD.md``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from torquelimits.limits import coordinates as jc
from torquelimits.limits.fit import FittedLimit
from torquelimits.package.provenance import content_config, to_jsonable


def write_plots(directory: Path, fitted: Sequence[FittedLimit], coords: pd.DataFrame,
                plots: Mapping[str, Any]) -> list[str]:
    """Figure-3-style plots: limit surfaces over (angle, velocity), samples as dots.

    One PNG per joint side; the surfaces are the (filled) grid values at the cell
    centres, the dots a deterministic subsample of at most ``max_points`` of the
    motion-capture samples inside the grid range.

    Returns
    -------
    list of str
        File names written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names: list[str] = []
    by_side: dict[tuple[str, str], list[FittedLimit]] = {}
    for item in fitted:
        by_side.setdefault((item.grid.joint, item.grid.side), []).append(item)
    colours = {"flexion": "tab:red", "extension": "tab:blue", "magnitude": "tab:red"}
    for (joint, side), items in by_side.items():
        grid = items[0].grid
        rows = coords[(coords["model_joint"] == joint) & (coords["side"] == side)]
        inside = rows[rows["angle"].between(grid.angle_edges[0], grid.angle_edges[-1])
                      & rows["velocity"].between(grid.velocity_edges[0], grid.velocity_edges[-1])]
        if len(inside) > plots["max_points"]:
            pick = np.sort(np.random.default_rng(0).choice(len(inside), plots["max_points"],
                                                           replace=False))
            inside = inside.iloc[pick]
        ga, gv = np.meshgrid(grid.angle_centres, grid.velocity_centres, indexing="ij")
        fig = plt.figure(figsize=(6.4, 5.0))
        ax = fig.add_subplot(projection="3d")
        ax.scatter(inside["angle"], inside["velocity"], inside["torque"], s=1.5, c="0.3",
                   alpha=0.35, depthshade=False, label="samples")
        for item in items:
            ax.plot_surface(ga, gv, item.grid.limits[item.limit], color=colours[item.action],
                            alpha=0.45, linewidth=0.2, edgecolor="k", label=f"{item.action} limit")
        kind = grid.kind
        ax.set_xlabel("flexion angle (rad)" if kind == jc.HINGE else "|rotation| (rad)")
        ax.set_ylabel("flexion velocity (rad/s)" if kind == jc.HINGE else "|angular velocity| (rad/s)")
        ax.set_zlabel("torque (N m)" if kind == jc.HINGE else "|torque| (N m)")
        ax.set_title(f"{joint} ({side})")
        ax.legend(loc="upper left", fontsize=7)
        name = f"{joint}_{side}.png"
        fig.savefig(directory / name, dpi=plots["dpi"], metadata={"Software": None})
        plt.close(fig)
        names.append(name)
    return names


def model_card(name: str, version: str, fitted: Sequence[FittedLimit], coords: pd.DataFrame,
               limits: Mapping[str, Any], full_config: Mapping[str, Any],
               inputs: Mapping[str, Any], hinge_axes: pd.DataFrame) -> str:
    """Text of ``MODEL_CARD.md``."""
    corpora = sorted(coords["corpus"].unique())
    n_clips = coords[["corpus", "clip"]].drop_duplicates().shape[0]
    n_frames = coords[["corpus", "clip", "frame"]].drop_duplicates().shape[0]
    subjects = sorted(coords["subject"].astype(str).unique())
    body = content_config(full_config)["body"]
    grid, train = limits["grid"], limits["training"]
    lines = [
        f"# Torque limits `{name}` version {version}", "",
        "Pose- and velocity-dependent joint torque limits after Xie, Xu, Andrews, Zordan and Kry "
        "(2023), *Too Stiff, Too Strong, Too Smart*, Section 4.", "",
        "## Data",
        f"- corpora: {', '.join(corpora)}; {n_clips} clips, {n_frames} frames, subjects "
        f"{', '.join(subjects)}; corpus content hash `{inputs.get('corpus_sha256')}`.",
        f"- rows used: qp_status in {limits['qp_status_used']}, rows with NaN dropped "
        "(counts in manifest.json `row_counts`).",
        "- torques from inverse dynamics of the motion capture with the body model below.", "",
        "## Body model", f"- config `body`: `{json.dumps(to_jsonable(body), sort_keys=True)}`", "",
        "## Conventions",
        f"- {jc.SIGN_CONVENTION}",
        "- hinge axes (segment frame, per corpus): "
        + "; ".join(f"{r.corpus}/{r.skeleton_joint}: ({r.axis_x:.3f}, {r.axis_y:.3f}, {r.axis_z:.3f})"
                    for r in hinge_axes.itertuples()),
        f"- grid: {grid['angle_bins']} angle x {grid['velocity_bins']} velocity cells over the "
        f"{grid['range_percentiles']} percentile range of the data (or explicit ranges); cell value "
        f"= mean of the top {grid['top_fraction']:.0%} torques, or of the top {grid['top_k']} when "
        f"a cell has fewer than {grid['count_threshold']} samples; cells with fewer than "
        f"{grid['top_k']} samples are filled from the nearest non-empty cell (`filled` in "
        "grids.parquet).",
        "- ONNX: input `angle_velocity` float32 [N,2] = (angle rad, velocity rad/s), output "
        f"`torque` float32 [N,1] N m, opset {train['onnx_opset']}; tanh MLPs, hidden "
        f"{train['hidden_upper']} (flexion / magnitude) and {train['hidden_lower']} (extension), "
        f"trained on {train['samples_per_cell']} bilinear samples per cell.", "",
        "## Files",
    ]
    lines += [f"- `{item.filename}`: {item.grid.joint} {item.grid.side} {item.action} limit, "
              f"grid fit RMSE {item.summary['fit_rmse_grid_nm']:.3g} N m, "
              f"{item.summary['n_cells_filled']} of {item.summary['n_cells']} cells empty, "
              "filled from the nearest non-empty cell"
              for item in fitted]
    lines += ["", "## Known limits",
              "- Limits are what the corpus shows, not maximal voluntary strength: motions that "
              "never demand high effort give low limits.",
              "- Outside the grid range and in filled cells the model extrapolates.",
              "- 3-DoF joints are limited only in torque magnitude, independent of direction.",
              "- The hinge angle zero is the skeleton's rest pose, assumed to have a straight limb.",
              "- Torques inherit the errors of the body model and of the contact-force estimate.", ""]
    return "\n".join(lines)
