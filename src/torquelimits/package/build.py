"""Build, publish and verify versioned torque-limit model packages (issue 5).

A package lives in ``<models_dir>/<name>/<version>/`` and holds one ONNX file per
joint, side and limit, ``grids.parquet``, ``samples_summary.parquet``,
``manifest.json``, ``MODEL_CARD.md`` and one Figure-3-style PNG per joint side.

Publishing is atomic: the package is written into a temporary sibling directory and
renamed into place.  A version is never overwritten.  If it already exists, its
*content identity* is compared with the new one: every field of the manifest except
``created_at``, ``git`` and ``versions`` (the file hashes, the full config, the
input-corpus hashes and row counts).  Equal identity is a no-op; a difference raises
:class:`PackageVersionConflict`.  The git commit and library versions are provenance
of the first publication, not content: a rerun after an unrelated commit that
reproduces every byte must not fail, and a library change that alters any byte is
caught by the file hashes.
"""
from __future__ import annotations

import copy
import datetime as _dt
import hashlib
import json
import os
import platform
import shutil
import subprocess
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from torquelimits.limits import coordinates as jc
from torquelimits.limits import grids as lg
from torquelimits.limits import networks as ln

PACKAGE_FORMAT = 1
IDENTITY_EXCLUDED = ("created_at", "git", "versions")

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


class PackageError(ValueError):
    """Base class of package errors."""


class PackageVersionConflict(PackageError):
    """The version exists with different content."""


class PackageIntegrityError(PackageError):
    """A package's files do not match its manifest."""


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
            raise PackageError(f"limits config: unknown key {key!r}")
        if isinstance(resolved[key], dict) and key != "joints":
            if not isinstance(value, Mapping):
                raise PackageError(f"limits config: {key!r} must be a mapping")
            for sub, sub_value in value.items():
                if sub not in resolved[key]:
                    raise PackageError(f"limits config: unknown key {key}.{sub}")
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
                raise PackageError(f"joint {spec.name!r} side {side!r}: no samples")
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


def corpus_content_hash(manifests: Sequence[pd.DataFrame]) -> str:
    """SHA-256 over the sorted (clip_id, sha256) pairs of the input corpora.

    Paths are left out: they depend on where the corpus is mounted, not on its content.

    Parameters
    ----------
    manifests : sequence of DataFrame
        Corpus manifests with columns ``clip_id`` and ``sha256``.

    Returns
    -------
    str
        Hex digest.
    """
    pairs = []
    for table in manifests:
        missing = {"clip_id", "sha256"} - set(table.columns)
        if missing:
            raise PackageError(f"corpus manifest lacks columns {sorted(missing)}")
        pairs += list(zip(table["clip_id"].astype(str), table["sha256"].astype(str)))
    digest = hashlib.sha256()
    for clip_id, sha in sorted(set(pairs)):
        digest.update(f"{clip_id}\t{sha}\n".encode())
    return digest.hexdigest()


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def write_package(directory: Path, fitted: Sequence[FittedLimit], coords: pd.DataFrame, *,
                  name: str, version: str, limits: Mapping[str, Any],
                  full_config: Mapping[str, Any], inputs: Mapping[str, Any],
                  row_counts: Mapping[str, int], hinge_axes: pd.DataFrame,
                  created_at: str | None = None, git: Mapping[str, Any] | None = None) -> dict:
    """Write every package file into an existing empty directory.

    Parameters
    ----------
    directory : Path
    fitted : sequence of FittedLimit
    coords : DataFrame
        Joint coordinates (the dots of the plots).
    name, version : str
    limits, full_config : mapping
        Resolved limits config and the pipeline's full config (stored verbatim).
    inputs : mapping
        ``corpus_sha256`` and per-file input hashes.
    row_counts : mapping
        Filter counts from :func:`torquelimits.limits.coordinates.filter_samples`.
    hinge_axes : DataFrame
    created_at : str, optional
        ISO time; now (UTC) by default.
    git : mapping, optional
        ``{"commit": ..., "dirty": ...}``; read from the working tree by default.

    Returns
    -------
    dict
        The manifest written.
    """
    directory = Path(directory)
    for item in fitted:
        (directory / item.filename).write_bytes(item.onnx_bytes)
    tables = [lg.grid_table(item.grid) for item in fitted]
    grids = pd.concat([t[t["limit"] == item.limit] for t, item in zip(tables, fitted)],
                      ignore_index=True)
    grids.to_parquet(directory / "grids.parquet", index=False)
    summary = pd.DataFrame([item.summary | {"onnx_file": item.filename} for item in fitted])
    summary.to_parquet(directory / "samples_summary.parquet", index=False)
    plot_files = write_plots(directory, fitted, coords, limits["plots"])
    (directory / "MODEL_CARD.md").write_text(
        model_card(name, version, fitted, coords, limits, full_config, inputs, hinge_axes),
        encoding="utf-8")
    files = sorted([item.filename for item in fitted] + plot_files
                   + ["grids.parquet", "samples_summary.parquet", "MODEL_CARD.md"])
    manifest = {
        "format": PACKAGE_FORMAT, "name": name, "version": version,
        "created_at": created_at or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "sign_convention": jc.SIGN_CONVENTION,
        "hinge_axes": hinge_axes.to_dict(orient="records"),
        "limits_config": limits, "config": full_config,
        "inputs": dict(inputs), "row_counts": dict(row_counts),
        "files": {f: file_sha256(directory / f) for f in files},
        "versions": library_versions(),
        "git": dict(git) if git is not None else git_state(),
    }
    (directory / "manifest.json").write_text(
        json.dumps(_jsonable(manifest), indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return manifest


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
    body = full_config.get("body", "not given in the config")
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
        "## Body model", f"- config `body`: `{json.dumps(_jsonable(body), sort_keys=True)}`", "",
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


def library_versions() -> dict[str, str]:
    """Versions of Python and the libraries that shape the package bytes."""
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for dist in ("torquelimits", "numpy", "scipy", "pandas", "pyarrow", "torch", "onnx",
                 "onnxruntime", "matplotlib"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    return versions


def git_state(repo: Path | None = None) -> dict[str, Any]:
    """Current commit and dirtiness of the source tree (read-only git calls)."""
    repo = Path(repo) if repo else Path(__file__).resolve().parents[2]

    def run(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "--no-optional-locks", "-C", str(repo), *args],
                                 capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    commit = run("rev-parse", "HEAD")
    status = run("status", "--porcelain")
    return {"commit": commit, "dirty": None if status is None else bool(status)}


def package_identity(manifest: Mapping[str, Any]) -> dict[str, Any]:
    """The manifest without the provenance fields :data:`IDENTITY_EXCLUDED`."""
    return {k: v for k, v in manifest.items() if k not in IDENTITY_EXCLUDED}


def verify_package(directory: Path) -> dict[str, Any]:
    """Check every file of a package against its manifest hashes.

    Parameters
    ----------
    directory : Path

    Returns
    -------
    dict
        The manifest.

    Raises
    ------
    PackageIntegrityError
        Missing manifest, missing or extra files, or a hash mismatch.
    """
    directory = Path(directory)
    manifest_path = directory / "manifest.json"
    if not manifest_path.is_file():
        raise PackageIntegrityError(f"{directory}: no manifest.json")
    manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    listed = set(manifest.get("files", {}))
    present = {p.name for p in directory.iterdir() if p.is_file()} - {"manifest.json"}
    problems = [f"missing {f}" for f in sorted(listed - present)]
    problems += [f"not in manifest: {f}" for f in sorted(present - listed)]
    problems += [f"hash mismatch: {f}" for f in sorted(listed & present)
                 if file_sha256(directory / f) != manifest["files"][f]]
    if problems:
        raise PackageIntegrityError(f"{directory}: " + "; ".join(problems))
    return manifest


def publish_directory(staging: Path, destination: Path) -> str:
    """Move a fully written package into place, never overwriting a version.

    Parameters
    ----------
    staging : Path
        Complete package (with manifest), on the same file system as ``destination``.
    destination : Path
        ``<models_dir>/<name>/<version>``.

    Returns
    -------
    str
        ``"published"`` or ``"unchanged"`` (an identical version existed; ``staging``
        is removed).

    Raises
    ------
    PackageVersionConflict
        The version exists with different content (``staging`` is removed).
    """
    staging, destination = Path(staging), Path(destination)
    new_manifest = verify_package(staging)
    try:
        os.rename(staging, destination)  # atomic; fails if destination exists and is not empty
        return "published"
    except OSError:
        if not destination.exists():
            raise
    try:
        old_manifest = verify_package(destination)
        if package_identity(old_manifest) != package_identity(new_manifest):
            changed = sorted(k for k in set(old_manifest) | set(new_manifest)
                             if k not in IDENTITY_EXCLUDED
                             and old_manifest.get(k) != new_manifest.get(k))
            raise PackageVersionConflict(
                f"{destination} exists with different content (fields {changed}); "
                "publish under a new version")
        return "unchanged"
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def build_and_publish(samples: pd.DataFrame, corpus_manifests: Sequence[pd.DataFrame],
                      limits_config: Mapping[str, Any] | None, full_config: Mapping[str, Any], *,
                      models_root: Path | None = None,
                      input_files: Iterable[Path] = (), created_at: str | None = None,
                      git: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Whole issue-5 stage: samples -> coordinates -> grids -> networks -> package.

    Parameters
    ----------
    samples : DataFrame
        Concatenated samples tables.
    corpus_manifests : sequence of DataFrame
        Corpus manifests (``clip_id``, ``sha256``).
    limits_config : mapping or None
        ``limits`` config section (merged over the defaults).
    full_config : mapping
        Whole pipeline config, stored in the manifest; its ``model.name`` and
        ``model.version`` name the package unless the limits config does.
    models_root : Path, optional
        Overrides ``limits.models_dir`` (default ``<config results>/models``).
    input_files : iterable of Path
        Samples files, hashed into the manifest's ``inputs``.
    created_at, git : optional
        Override provenance (tests).

    Returns
    -------
    dict
        Receipt: ``name``, ``version``, ``path``, ``status``, ``manifest_sha256``,
        ``corpus_sha256``.
    """
    limits = resolve_limits_config(limits_config)
    model = full_config.get("model", {}) or {}
    name = limits["package_name"] or model.get("name")
    version = limits["package_version"] or model.get("version")
    if name is None or version is None:
        raise PackageError("package name/version missing: set limits.package_name and "
                           "limits.package_version, or model.name and model.version")
    name, version = str(name), str(version)
    if not name or "/" in name or not version or "/" in version or version.startswith("."):
        raise PackageError(f"bad package name/version {name!r}/{version!r}")
    limits["package_name"], limits["package_version"] = name, version
    coords, axes, counts = jc.joint_coordinate_table(
        samples, limits["joints"], limits["qp_status_used"], limits["pool_mirrored_sides"])
    fitted = fit_limit_models(coords, limits, version, name, axes)
    inputs = {"corpus_sha256": corpus_content_hash(corpus_manifests),
              "samples_files": sorted(file_sha256(Path(p)) for p in input_files)}
    if models_root is None:
        models_root = limits["models_dir"] or Path(full_config.get("results", "results")) / "models"
    root = Path(models_root)
    destination = root / name / version
    destination.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{version}.staging-", dir=destination.parent))
    try:
        write_package(staging, fitted, coords, name=name, version=version, limits=limits,
                      full_config=full_config, inputs=inputs, row_counts=counts,
                      hinge_axes=axes, created_at=created_at, git=git)
        status = publish_directory(staging, destination)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    verify_package(destination)
    return {"name": name, "version": version, "path": str(destination), "status": status,
            "manifest_sha256": file_sha256(destination / "manifest.json"),
            "corpus_sha256": inputs["corpus_sha256"]}


def _jsonable(value: Any) -> Any:
    """Convert NumPy scalars/arrays and tuples for JSON."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
