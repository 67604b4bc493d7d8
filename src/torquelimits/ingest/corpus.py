"""Corpora: folders of clips plus a few settings, listed once into a sharded manifest.

A corpus config (one entry of ``corpora`` in ``config.yaml``) has ``name``, ``path``,
``format`` (``bvh`` or ``amass``), ``length_unit`` (m per file unit, BVH), ``up_axis``,
``frame_rate`` (null: from the file), ``drop_first_frame`` (``auto``, true, false),
``body_model`` (AMASS: SMPL-family model file), ``subjects`` (optional CSV: subject,
height_m, mass_kg, gender), ``joint_map`` (``auto``, a skeleton family or a user map, see
``ingest.families``) and ``shards``; missing keys take the config schema's defaults
(:func:`torquelimits.core.config.corpus_config`). Every clip is carried onto the canonical
skeleton on reading (``ingest.retarget``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from torquelimits.ingest.amass import read_amass
from torquelimits.ingest.asf import read_asf_amc
from torquelimits.ingest.bvh import UP_AXIS_TO_Z, read_bvh
from torquelimits.ingest.retarget import canonical_motion
from torquelimits.core.config import corpus_config
from torquelimits.core.motion import Motion, MotionError, check_motion, forward_kinematics
from torquelimits.core.tables import MANIFEST, REJECTED_CLIPS

CLIP_SUFFIXES = {"bvh": (".bvh",), "amass": (".npz",), "asf": (".amc",)}
MANIFEST_COLUMNS = MANIFEST.names  # torquelimits.core.tables.MANIFEST


def read_clip(path: str | Path, corpus: dict[str, Any], clip_id: str | None = None,
              subject: str | None = None) -> Motion:
    """Read one clip of a corpus onto the canonical skeleton and check it
    (:func:`~torquelimits.core.motion.check_motion`).

    Raises
    ------
    MotionError
        Naming the file and the problem.
    """
    corpus = corpus_config(corpus)
    # AMASS clips are Z up by construction (the reader turns SMPL's Y-up template).
    up_axis = "z" if corpus["format"] == "amass" else str(corpus["up_axis"]).lower()
    if up_axis == "auto":
        motion = _read_canonical(path, dict(corpus, up_axis="z"), clip_id, subject)
        found = standing_axis(motion, "z")
        if found not in UP_AXIS_TO_Z:
            raise MotionError(f"{path}: the body stands along the file's {found} axis; only +y and +z "
                              "up axes are supported")
        if found != "z":
            motion = _read_canonical(path, dict(corpus, up_axis=found), clip_id, subject)
    else:
        motion = _read_canonical(path, corpus, clip_id, subject)
        found = standing_axis(motion, up_axis)
        if found != up_axis:
            raise MotionError(f"{path}: the body stands along the file's {found} axis, but the corpus says "
                              f"up_axis {up_axis!r}; set the corpus up_axis to {found.lstrip('+')!r} (or 'auto')")
    check_motion(motion)
    return motion


def standing_axis(motion: Motion, up_axis: str) -> str:
    """The file axis ("x", "y", "z", or with a "-" when negative) along which the body of a
    canonical ``motion`` read with ``up_axis`` stands: the median over frames of the head's
    offset from the midpoint of the ankles, taken back into the file's axes."""
    positions, _ = forward_kinematics(motion.skeleton, motion.root_position, motion.rotations)
    index = motion.skeleton.index
    mid_ankles = 0.5 * (positions[:, index("ankle_left")] + positions[:, index("ankle_right")])
    upward = np.median(positions[:, index("head")] - mid_ankles, axis=0)
    in_file = UP_AXIS_TO_Z[up_axis].T @ upward  # world = C · file
    axis = int(np.argmax(np.abs(in_file)))
    return ("" if in_file[axis] > 0 else "-") + "xyz"[axis]


def _read_canonical(path: str | Path, corpus: dict[str, Any], clip_id: str | None, subject: str | None) -> Motion:
    """The clip read by its format's reader, on the canonical skeleton (not yet checked)."""
    fmt = corpus["format"]
    if fmt == "bvh":
        motion = read_bvh(path, length_unit=corpus["length_unit"], up_axis=corpus["up_axis"],
                          drop_first_frame=corpus["drop_first_frame"],
                          frame_rate=corpus["frame_rate"], clip_id=clip_id, subject=subject)
    elif fmt == "amass":
        if not corpus["body_model"]:
            raise MotionError(f"{path}: corpus {corpus.get('name')!r} has format amass but no body_model file")
        motion = read_amass(path, corpus["body_model"], frame_rate=corpus["frame_rate"],
                            clip_id=clip_id, subject=subject)
    elif fmt == "asf":
        motion = read_asf_amc(path, skeleton_path=corpus["skeleton"], up_axis=corpus["up_axis"],
                              frame_rate=corpus["frame_rate"], clip_id=clip_id, subject=subject)
    else:
        raise MotionError(f"{path}: unknown corpus format {fmt!r}")
    return canonical_motion(motion, corpus["joint_map"])


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def list_clips(corpus: dict[str, Any]) -> list[Path]:
    """Clip files below the corpus folder, sorted by relative path (deterministic)."""
    root = Path(corpus["path"])
    if not root.is_dir():
        raise FileNotFoundError(f"corpus {corpus.get('name')!r}: folder {root} not found")
    suffixes = CLIP_SUFFIXES[corpus_config(corpus)["format"]]
    return sorted((p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in suffixes),
                  key=lambda p: p.relative_to(root).as_posix())


def clip_identity(path: Path, corpus: dict[str, Any]) -> tuple[str, str]:
    """(clip id, subject) of a file: the path below the corpus folder without suffix, and the
    CMU-style subject prefix before ``_`` (BVH) or the parent folder (AMASS)."""
    rel = path.relative_to(Path(corpus["path"])).with_suffix("").as_posix()
    if corpus_config(corpus)["format"] == "amass":
        subject = path.parent.name
    else:
        subject = path.stem.split("_")[0]
    return rel, subject


def assign_shards(frames: np.ndarray, n_shards: int) -> np.ndarray:
    """Balance clips over shards by frame count: longest first onto the lightest shard.

    Parameters
    ----------
    frames : (N,) int, frames per clip, in manifest order
    n_shards : number of shards

    Returns
    -------
    (N,) int, shard of each clip; ties go to the lowest shard, so the result is deterministic.
    """
    load = np.zeros(n_shards, dtype=np.int64)
    shard = np.zeros(len(frames), dtype=np.int64)
    for i in np.argsort(-np.asarray(frames), kind="stable"):
        k = int(np.argmin(load))
        shard[i] = k
        load[k] += frames[i]
    return shard


def build_manifest(corpus: dict[str, Any], n_shards: int, strict: bool = False) -> tuple[pd.DataFrame, pd.DataFrame]:
    """List a corpus: every clip read once, checked, hashed and given a shard.

    Returns
    -------
    manifest : DataFrame with :data:`MANIFEST_COLUMNS`, one row per good clip
    rejected : DataFrame with columns clip_id, path, reason, one row per bad clip

    Raises
    ------
    MotionError
        With ``strict``, on the first bad clip instead of listing it as rejected.
    """
    rows, rejected = [], []
    for path in list_clips(corpus):
        clip_id, subject = clip_identity(path, corpus)
        try:
            motion = read_clip(path, corpus, clip_id=clip_id, subject=subject)
        except (MotionError, OSError) as exc:
            if strict:
                raise
            rejected.append({"clip_id": clip_id, "path": str(path), "reason": str(exc)})
            continue
        rows.append({"clip_id": clip_id, "path": str(path), "sha256": file_sha256(path),
                     "frames": motion.n_frames, "frame_rate": motion.frame_rate,
                     "duration": motion.duration, "subject": subject})
    manifest = pd.DataFrame(rows, columns=MANIFEST_COLUMNS[:-1])
    manifest["shard"] = assign_shards(manifest["frames"].to_numpy(), n_shards) if len(manifest) else []
    manifest["shard"] = manifest["shard"].astype("int64")
    rejected = pd.DataFrame(rejected, columns=REJECTED_CLIPS.names)
    return manifest, rejected
