"""Provenance of a package: content hashes of inputs, files and intermediates, library versions, git state."""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from torquelimits.core.config import complete_config
from torquelimits.core.digests import recorded_sha256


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
            raise ValueError(f"corpus manifest lacks columns {sorted(missing)}")
        pairs += list(zip(table["clip_id"].astype(str), table["sha256"].astype(str)))
    digest = hashlib.sha256()
    for clip_id, sha in sorted(set(pairs)):
        digest.update(f"{clip_id}\t{sha}\n".encode())
    return digest.hexdigest()


def intermediate_digests(results: str | Path, verified: Mapping[str | Path, str] | None = None,
                         recorded: Iterable[str | Path] = ()) -> dict[str, str]:
    """The manifest's ``intermediates``: path below the results folder -> SHA-256.

    Parameters
    ----------
    results : the run's results folder (paths are recorded relative to it, POSIX, so that
        ``torquelimits verify --deep RESULTS`` finds them wherever the folder is mounted)
    verified : path -> digest of intermediates the caller has just checked against their
        writers' records (the limits parts, the body tables it reads)
    recorded : intermediates the package step does not read (motion stores, samples): their
        writers' recorded digests (:func:`torquelimits.core.digests.recorded_sha256`; the jobs
        that read them checked their bytes against the same records)

    Returns
    -------
    dict, sorted by path
    """
    root = os.path.abspath(results)
    digests = {Path(p): sha for p, sha in (verified or {}).items()}
    digests.update({Path(p): recorded_sha256(p) for p in recorded if Path(p) not in digests})
    return dict(sorted((Path(os.path.relpath(os.path.abspath(p), root)).as_posix(), sha)
                       for p, sha in digests.items()))


#: Keys of a section that say where files are, not what the package contains.
PATH_KEYS = {"body": ("cache_dir", "anny_data_dir"), "limits": ("models_dir",),
             "corpora": ("path", "subjects", "body_model")}
#: Sections that determine a package's content (with the corpora's content hash in ``inputs``;
#: the package name and version are fields of their own).
CONTENT_SECTIONS = ("corpora", "body", "dynamics", "contacts", "qp", "limits")


def content_config(config: Mapping[str, Any], limits: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The part of a config that determines a package's content: its identity, not its paths.

    The sections :data:`CONTENT_SECTIONS`, completed from the schema, without the
    :data:`PATH_KEYS` (``results``, ``demo``, ``strict``, ``model`` and every path are left
    out: moving the outputs or a cache must not make a rerun a different package; what a path
    points to is covered by the corpora's content hash and the samples files' hashes).

    Parameters
    ----------
    config : mapping, the pipeline's config
    limits : mapping, optional; the resolved ``limits`` section actually used, if not ``config``'s
    """
    completed = complete_config(config)
    if limits is not None:
        completed["limits"] = dict(limits)
    content: dict[str, Any] = {}
    for name in CONTENT_SECTIONS:
        drop = PATH_KEYS.get(name, ())
        section = completed[name]
        if isinstance(section, list):
            content[name] = [{k: v for k, v in entry.items() if k not in drop} for entry in section]
        else:
            content[name] = {k: v for k, v in section.items() if k not in drop}
    return content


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
    """Commit, commit time and dirtiness of a checkout (read-only git calls).

    Parameters
    ----------
    repo : the checkout; the workflow passes the folder of its Snakefile. Default: the
        checkout this module was imported from (which may be another one).
    """
    repo = Path(repo) if repo else Path(__file__).resolve().parents[3]

    def run(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "--no-optional-locks", "-C", str(repo), *args],
                                 capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    commit = run("rev-parse", "HEAD")
    status = run("status", "--porcelain")
    return {"commit": commit, "dirty": None if status is None else bool(status),
            "commit_time": run("log", "-1", "--format=%cI") if commit else None}


def to_jsonable(value: Any) -> Any:
    """Convert NumPy scalars/arrays and tuples for JSON."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
