"""Limit grids, training samples, networks and ONNX bytes of every modelled joint side.

:func:`fit_limit_models` is the limits stage's computation from the joint-coordinate table;
the package stage writes its results. :func:`resolve_limits_config` completes a ``limits``
config section.
"""

from __future__ import annotations

import copy
import json
import zlib
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import pandas as pd

from torquelimits.limits import coordinates as jc
from torquelimits.limits import grids as lg
from torquelimits.limits import networks as ln


class LimitsConfigError(ValueError):
    """A ``limits`` config section or a joint without samples; the message names the key."""


#: Defaults of the ``limits`` config section (see docstring of :func:`resolve_limits_config`).
DEFAULT_LIMITS_CONFIG: dict[str, Any] = {
    # None: taken from the full config, model.name / model.version and
    # <results>/models (see build_and_publish).
    "package_name": None,
    "package_version": None,
    "models_dir": None,
    "qp_status_used": list(jc.DEFAULT_QP_STATUS_USED),
    "pool_mirrored_sides": False,
    "joints": copy.deepcopy(jc.DEFAULT_JOINTS),
    "grid": {
        "angle_bins": 29,
        "velocity_bins": 24,
        "range_percentiles": [0.5, 99.5],
        "explicit_ranges": {},
        "top_fraction": 0.1,
        "count_threshold": 100,
        "top_k": 10,
    },
    "training": {
        "samples_per_cell": 100,
        "validation_fraction": 0.2,
        "seed": 0,
        "hidden_upper": [10, 10, 10, 10],
        "hidden_lower": [10, 5],
        "hidden_magnitude": [10, 10, 10, 10],
        "learning_rate": 0.02,
        "batch_size": 1024,
        "max_epochs": 30,
        "patience": 5,
        "lr_decay_factor": 0.5,
        "lr_decay_patience": 2,
        "onnx_opset": ln.DEFAULT_OPSET,
        "onnx_tolerance_nm": 1e-4,
    },
    "plots": {"max_points": 4000, "dpi": 100},
}


def resolve_limits_config(limits: Mapping[str, Any] | None) -> dict[str, Any]:
    """Merge a ``limits`` config section over :data:`DEFAULT_LIMITS_CONFIG`.

    Nested sections merge key by key, except ``joints`` and ``explicit_ranges``,
    which replace the default entirely when given (a joint list is a whole choice).
    Unknown keys raise, so a typo cannot silently fall back to a default.

    Parameters
    ----------
    limits : mapping or None

    Returns
    -------
    dict
        Complete limits configuration.
    """
    resolved = copy.deepcopy(DEFAULT_LIMITS_CONFIG)
    for key, value in (limits or {}).items():
        if key not in resolved:
            raise LimitsConfigError(f"limits config: unknown key {key!r}")
        if isinstance(resolved[key], dict) and key != "joints":
            if not isinstance(value, Mapping):
                raise LimitsConfigError(f"limits config: {key!r} must be a mapping")
            for sub, sub_value in value.items():
                if sub not in resolved[key]:
                    raise LimitsConfigError(f"limits config: unknown key {key}.{sub}")
                resolved[key][sub] = copy.deepcopy(sub_value)
        else:
            resolved[key] = copy.deepcopy(value)
    jc.parse_joint_config(resolved["joints"])
    return json.loads(json.dumps(resolved))  # plain JSON types, e.g. tuples -> lists


@dataclass
class FittedLimit:
    """One exported limit network with its grid."""

    grid: lg.LimitGrid
    limit: str
    action: str
    result: ln.TrainingResult
    onnx_bytes: bytes
    filename: str
    summary: dict[str, Any]


def fit_limit_models(coords: pd.DataFrame, limits: Mapping[str, Any], package_version: str,
                     package_name: str, hinge_axes: pd.DataFrame | None = None,
                     ) -> list[FittedLimit]:
    """Grids, training samples, networks and ONNX files of every joint side.

    Parameters
    ----------
    coords : DataFrame
        Output of :func:`torquelimits.limits.coordinates.joint_coordinate_table`.
    limits : mapping
        Resolved limits config.
    package_version, package_name : str
        Written into the ONNX metadata.
    hinge_axes : DataFrame, optional
        Hinge axes table, recorded in the ONNX metadata.

    Returns
    -------
    list of FittedLimit
        Ordered by the joint config, then side, then upper before lower.
    """
    grid_cfg, train_cfg = limits["grid"], limits["training"]
    rule = lg.GridRule(angle_bins=grid_cfg["angle_bins"], velocity_bins=grid_cfg["velocity_bins"],
                       top_fraction=grid_cfg["top_fraction"],
                       count_threshold=grid_cfg["count_threshold"], top_k=grid_cfg["top_k"])
    fitted: list[FittedLimit] = []
    for spec in jc.parse_joint_config(limits["joints"]):
        sides = ([jc.POOLED_SIDE] if limits["pool_mirrored_sides"] and len(spec.sides) > 1
                 else list(spec.sides))
        explicit = grid_cfg["explicit_ranges"].get(spec.name, {})
        for side in sides:
            rows = coords[(coords["model_joint"] == spec.name) & (coords["side"] == side)]
            if rows.empty and spec.optional:
                continue  # no corpus has this optional canonical joint
            if rows.empty:
                raise LimitsConfigError(f"joint {spec.name!r} side {side!r}: no samples")
            grid = lg.build_limit_grid(
                rows["angle"].to_numpy(), rows["velocity"].to_numpy(), rows["torque"].to_numpy(),
                joint=spec.name, side=side, kind=spec.kind, rule=rule,
                angle_range=tuple(explicit["angle"]) if "angle" in explicit else None,
                velocity_range=tuple(explicit["velocity"]) if "velocity" in explicit else None,
                range_percentiles=grid_cfg["range_percentiles"])
            # One seeded stream per joint side, independent of the order of joints.
            rng = np.random.default_rng([int(train_cfg["seed"]), zlib.crc32(f"{spec.name}/{side}".encode())])
            angle, velocity = lg.random_cell_samples(grid.angle_edges, grid.velocity_edges,
                                                     int(train_cfg["samples_per_cell"]), rng)
            _, val_index = ln.split_train_validation(len(angle), train_cfg["validation_fraction"], rng)
            inputs = np.column_stack([angle, velocity])
            centres = np.column_stack([g.ravel() for g in np.meshgrid(
                grid.angle_centres, grid.velocity_centres, indexing="ij")])
            for limit, values in grid.limits.items():
                action = lg.action_name(spec.kind, limit)
                hidden = train_cfg["hidden_magnitude" if spec.kind == jc.BALL else
                                   ("hidden_upper" if limit == lg.UPPER else "hidden_lower")]
                config = ln.TrainingConfig(
                    hidden=tuple(hidden), seed=int(train_cfg["seed"]),
                    learning_rate=float(train_cfg["learning_rate"]),
                    batch_size=int(train_cfg["batch_size"]), max_epochs=int(train_cfg["max_epochs"]),
                    patience=int(train_cfg["patience"]),
                    lr_decay_factor=float(train_cfg["lr_decay_factor"]),
                    lr_decay_patience=int(train_cfg["lr_decay_patience"]))
                targets = lg.bilinear_sample(values, grid.angle_edges, grid.velocity_edges,
                                             angle, velocity)
                result = ln.train_limit_network(
                    inputs, targets, angle_range=(grid.angle_edges[0], grid.angle_edges[-1]),
                    velocity_range=(grid.velocity_edges[0], grid.velocity_edges[-1]),
                    validation_index=val_index, config=config)
                metadata = {
                    "joint": spec.name, "side": side, "limit": limit, "action": action,
                    "kind": spec.kind,
                    "skeleton_joints": ",".join(spec.sides.values() if side == jc.POOLED_SIDE
                                                else [spec.sides[side]]),
                    "units": "input angle_velocity[:,0] angle rad, [:,1] velocity rad/s; "
                             "output torque N m",
                    "angle_range_rad": f"{grid.angle_edges[0]:.17g},{grid.angle_edges[-1]:.17g}",
                    "velocity_range_rad_s": f"{grid.velocity_edges[0]:.17g},{grid.velocity_edges[-1]:.17g}",
                    "sign_convention": jc.SIGN_CONVENTION,
                    "package_name": package_name, "package_version": package_version,
                    "opset": str(train_cfg["onnx_opset"]),
                }
                if hinge_axes is not None and spec.kind == jc.HINGE:
                    axes = hinge_axes[hinge_axes["model_joint"] == spec.name]
                    if side != jc.POOLED_SIDE:
                        axes = axes[axes["side"] == side]
                    metadata["hinge_axes_segment_frame"] = json.dumps(
                        axes[["corpus", "skeleton_joint", "axis_x", "axis_y", "axis_z"]]
                        .to_dict(orient="records"))
                onnx_bytes = ln.export_onnx(result.model, metadata, int(train_cfg["onnx_opset"]))
                onnx_diff = ln.check_onnx_agreement(result.model, onnx_bytes, grid.angle_edges,
                                                    grid.velocity_edges,
                                                    float(train_cfg["onnx_tolerance_nm"]))
                error = ln.predict(result.model, centres) - values.ravel()
                summary = {
                    "joint": spec.name, "side": side, "limit": limit, "action": action,
                    "kind": spec.kind, "n_samples": int(len(rows)),
                    "n_outside_range": int(grid.n_outside),
                    "angle_lo": float(grid.angle_edges[0]), "angle_hi": float(grid.angle_edges[-1]),
                    "velocity_lo": float(grid.velocity_edges[0]),
                    "velocity_hi": float(grid.velocity_edges[-1]),
                    "torque_min": float(rows["torque"].min()), "torque_max": float(rows["torque"].max()),
                    "n_cells": int(grid.count.size), "n_cells_filled": int(grid.filled.sum()),
                    "fit_rmse_grid_nm": float(np.sqrt(np.mean(error ** 2))),
                    "fit_max_abs_grid_nm": float(np.max(np.abs(error))),
                    "validation_rmse_nm": float(result.validation_rmse),
                    "epochs": int(result.epochs), "onnx_max_abs_diff_nm": onnx_diff,
                }
                fitted.append(FittedLimit(grid, limit, action, result, onnx_bytes,
                                          f"{spec.name}_{side}_{action}.onnx", summary))
    return fitted
