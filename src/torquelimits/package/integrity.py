"""File hashes of a package and their check against ``manifest.json`` (standard library only).

Used by the publish step and by the consumer loader, which must not import pandas or torch.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

MANIFEST = "manifest.json"


class PackageIntegrityError(ValueError):
    """A package's files do not match its manifest; the message names the files."""


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def read_manifest(directory: Path) -> dict[str, Any]:
    """The parsed ``manifest.json`` of a package directory."""
    directory = Path(directory)
    path = directory / MANIFEST
    if not directory.is_dir():
        raise PackageIntegrityError(f"{directory}: not a package directory")
    if not path.is_file():
        raise PackageIntegrityError(f"{directory}: no {MANIFEST}")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise PackageIntegrityError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
        raise PackageIntegrityError(f"{path}: no 'files' table of hashes")
    return manifest


def verify_files(directory: Path) -> dict[str, Any]:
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
        Missing manifest, missing or extra files, or a hash mismatch (all named).
    """
    directory = Path(directory)
    manifest = read_manifest(directory)
    listed = set(manifest["files"])
    present = {p.name for p in directory.iterdir() if p.is_file()} - {MANIFEST}
    problems = [f"missing {f}" for f in sorted(listed - present)]
    problems += [f"not in manifest: {f}" for f in sorted(present - listed)]
    problems += [f"hash mismatch: {f}" for f in sorted(listed & present)
                 if file_sha256(directory / f) != manifest["files"][f]]
    if problems:
        raise PackageIntegrityError(f"{directory}: " + "; ".join(problems))
    return manifest
