"""A small torque-limit package built by the tests (synthetic samples, few cells and epochs)."""
from __future__ import annotations

import json
import os
import runpy
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd

from torquelimits.core.digests import write_hash_record

SCRIPTS = Path(__file__).resolve().parents[1] / "workflow" / "scripts"
JOINTS = {"knee": {"kind": "hinge", "sides": {"left": "knee_left", "right": "knee_right"}},
          "hip": {"kind": "ball", "sides": {"left": "LeftUpLeg"}}}
#: Two subjects of different size: (mass kg, height m) of s01 (clip c1) and s02 (clip c2).
SUBJECT_SIZES = {"s01": (55.0, 1.60), "s02": (95.0, 1.90)}


def small_limits(models_dir: Path, seed: int = 0) -> dict:
    """Small but complete limits config: few cells and epochs keep the test fast."""
    return {"package_name": "synthetic", "package_version": "1.0.0", "models_dir": str(models_dir),
            "joints": JOINTS,
            "grid": {"angle_bins": 8, "velocity_bins": 6},
            "training": {"samples_per_cell": 20, "max_epochs": 3, "seed": seed},
            "plots": {"max_points": 500, "dpi": 50}}


def synthetic_samples(n: int = 4000, two_subjects: bool = False) -> pd.DataFrame:
    """Mirrored knees about +/-x and a hip, with torque rising with flexion.

    With ``two_subjects`` clip c2 belongs to subject s02, and each subject's torques are
    proportional to its mass x height (:data:`SUBJECT_SIZES`), as dynamics of one motion
    performed by bodies of two sizes would roughly be.
    """
    rng = np.random.default_rng(0)
    parts = []
    first = np.arange(n) < n // 2
    subject = np.where(first, "s01", "s02") if two_subjects else np.full(n, "s01")
    scale = (np.array([SUBJECT_SIZES[s][0] * SUBJECT_SIZES[s][1] for s in subject]) / (70 * 1.75)
             if two_subjects else 1.0)
    for joint, axis in (("knee_left", [1.0, 0, 0]), ("knee_right", [-1.0, 0, 0]),
                        ("LeftUpLeg", [0.0, 0.6, 0.8])):
        axis = np.array(axis)
        flexion = rng.uniform(-0.05, 2.0, n)
        velocity = rng.normal(0.0, 3.0, n)
        torque = (40.0 * flexion * (1 - 0.05 * velocity) + rng.normal(0, 10.0, n)) * scale
        parts.append(pd.DataFrame({
            "corpus": "synthetic", "clip": np.where(first, "c1", "c2"),
            "subject": subject, "frame": np.arange(n, dtype=np.int32), "time": np.arange(n) / 120.0,
            "joint": joint,
            **{f"rot_{c}": flexion * axis[i] for i, c in enumerate("xyz")},
            **{f"omega_{c}": velocity * axis[i] for i, c in enumerate("xyz")},
            **{f"tau_{c}": torque * axis[i] for i, c in enumerate("xyz")},
            "n_contacts": np.int16(1), "grf_x": 0.0, "grf_y": 0.0, "grf_z": 700.0,
            "residual_force": 0.0, "residual_moment": 0.0,
            "qp_status": np.where(np.arange(n) % 50 == 0, "failed", "ok")}))
    return pd.concat(parts, ignore_index=True)


def run_limits_script(tmp: Path, limits: dict, tag: str, bodies: list[str] | None = None,
                      **config) -> dict:
    """Run the limits rules' scripts as Snakemake would (``limits_joints.py`` for one job of
    every joint, then ``build_limits.py``), with an injected ``snakemake``.

    ``config`` entries are added to the pipeline config (``{"limits": ..., "body": ...}``).
    """
    job = run_limits_job(tmp, limits, tag, bodies, **config)
    return run_package_step(tmp, limits, tag, job, bodies, **config)


def _pipeline_config(tmp: Path, limits: dict, config: dict) -> dict:
    """The pipeline config of the limits scripts: ``tmp`` is the results folder."""
    return {"limits": limits, "body": {"density": 1000}, "results": str(tmp), **config}


def run_limits_job(tmp: Path, limits: dict, tag: str, bodies: list[str] | None = None, **config) -> Path:
    """``limits_joints.py`` for one job of every joint (samples ``tmp/samples.parquet``); its folder."""
    samples = [str(tmp / "samples.parquet")]
    job = tmp / f"jobs_{tag}" / "0"
    snakemake = SimpleNamespace(
        input=SimpleNamespace(samples=samples, bodies=bodies or []),
        params=SimpleNamespace(joints=list(limits["joints"]), limits=limits, config=_pipeline_config(tmp, limits, config),
                               files={"synthetic": samples}, corpora=["synthetic"]),
        output=SimpleNamespace(parts=str(job)), log=[str(tmp / f"limits_job_{tag}.log")])
    runpy.run_path(str(SCRIPTS / "limits_joints.py"), init_globals={"snakemake": snakemake})
    return job


def run_package_step(tmp: Path, limits: dict, tag: str, job: Path, bodies: list[str] | None = None,
                     **config) -> dict:
    """``build_limits.py`` on the parts of limits job folder ``job``; the receipt."""
    receipt = tmp / f"receipt_{tag}.json"
    snakemake = SimpleNamespace(
        input=SimpleNamespace(jobs=[str(job)], samples=[str(tmp / "samples.parquet")],
                              manifests=[str(tmp / "manifest.parquet")], bodies=bodies or []),
        params=SimpleNamespace(limits=limits, config=_pipeline_config(tmp, limits, config), corpora=["synthetic"],
                               parts=[str(job / joint) for joint in limits["joints"]]),
        output=SimpleNamespace(receipt=str(receipt)), log=[str(tmp / "limits.log")])
    runpy.run_path(str(SCRIPTS / "build_limits.py"), init_globals={"snakemake": snakemake})
    return json.loads(receipt.read_text())


def write_inputs(tmp: Path, samples: pd.DataFrame, with_bodies: bool = False) -> list[str]:
    """Samples, corpus manifest and (optionally) a body table in ``tmp``, the samples and body
    tables with their digest records as the workflow's writers leave them; the body files."""
    samples.to_parquet(tmp / "samples.parquet", index=False)
    write_hash_record(tmp / "samples.parquet", writer="dynamics")
    pd.DataFrame({"clip_id": ["c2", "c1"], "path": ["/x/c2.bvh", "/x/c1.bvh"],
                  "sha256": ["b" * 64, "a" * 64]}).to_parquet(tmp / "manifest.parquet", index=False)
    if not with_bodies:
        return []
    pd.DataFrame([{"subject": s, "segment": seg, "total_mass": m, "height": h}
                  for s, (m, h) in SUBJECT_SIZES.items() for seg in ("pelvis", "knee_left")]).to_parquet(
        tmp / "segments.parquet", index=False)
    write_hash_record(tmp / "segments.parquet", writer="body_merge")
    return [str(tmp / "segments.parquet")]


def build_small_package(tmp: Path) -> Path:
    """Publish the two-subject synthetic package with body sizes; its directory."""
    bodies = write_inputs(tmp, synthetic_samples(two_subjects=True), with_bodies=True)
    receipt = run_limits_script(tmp, small_limits(tmp / "models"), "small", bodies)
    return Path(receipt["path"])


def flip_byte(path: Path, in_column: bool = False, keep_mtime: bool = False) -> int:
    """Flip one bit of a file: in its middle, or (``in_column``, a Parquet file) in the middle of
    the compressed data of its largest column chunk, as a disk fault would. ``keep_mtime``: the
    size and mtime stay as they were (an edit followed by ``touch -r``). Returns the offset."""
    path = Path(path)
    info = path.stat()
    data = bytearray(path.read_bytes())
    offset = len(data) // 2
    if in_column:
        import pyarrow.parquet as pq

        meta = pq.ParquetFile(path).metadata
        chunk = max((meta.row_group(g).column(c) for g in range(meta.num_row_groups)
                     for c in range(meta.num_columns)), key=lambda c: c.total_compressed_size)
        assert chunk.compression != "UNCOMPRESSED", chunk
        offset = chunk.data_page_offset + chunk.total_compressed_size // 2
    data[offset] ^= 0x01
    path.chmod(0o644)
    path.write_bytes(bytes(data))
    if keep_mtime:
        os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns))
    return offset
