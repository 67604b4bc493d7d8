"""File hashes of a package and their check against ``manifest.json`` (standard library only).

Used by the publish step and by the consumer loader, which must not import pandas or torch.
A package holds its own files: a symbolic link, or a manifest entry that resolves outside the
package folder, is refused with the entry named and where it points (the package folder itself
may be reached through a link). :func:`verify_intermediates` rechecks, in a results folder, the
intermediates a package was built from (manifest ``intermediates``).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from torquelimits.core.digests import file_sha256

__all__ = ["MANIFEST", "PackageIntegrityError", "file_sha256", "read_manifest", "verify_files",
           "verify_intermediates"]

MANIFEST = "manifest.json"


class PackageIntegrityError(ValueError):
    """A package's files do not match its manifest; the message names the files."""


def _inside(path: str, root: str) -> bool:
    """Whether a resolved ``path`` is ``root`` or below it (both resolved)."""
    return os.path.commonpath([path, root]) == root


def _link_problem(path: Path, name: str, where: str = "") -> str:
    """A link's message: its target, where it resolves (``where``: e.g. ", outside the package")."""
    return (f"{name} is a symbolic link to {os.readlink(path)} (resolves to {os.path.realpath(path)}{where}); "
            "a package holds its own files, not links")


def _entry_problem(directory: Path, root: str, name: str) -> str | None:
    """Why a manifest entry (or a file found in the folder) cannot be one of the package's files."""
    path = directory / name
    resolved = os.path.realpath(path)
    if not _inside(resolved, root):
        if os.path.islink(path):
            return _link_problem(path, name, ", outside the package")
        return f"{name} resolves outside the package (to {resolved})"
    if os.path.islink(path):
        return _link_problem(path, name)
    if Path(name).name != name or name in (".", ".."):
        return f"{name} is not a file name of the package folder (a package's files lie in it, no sub-folders)"
    return None


def read_manifest(directory: Path) -> dict[str, Any]:
    """The parsed ``manifest.json`` of a package directory (not a symbolic link)."""
    directory = Path(directory)
    path = directory / MANIFEST
    if not directory.is_dir():
        raise PackageIntegrityError(f"{directory}: not a package directory")
    if path.is_symlink():
        raise PackageIntegrityError(f"{directory}: {_link_problem(path, MANIFEST)}")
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
        Missing manifest, missing or extra files, a symbolic link, an entry that resolves
        outside the package, or a hash mismatch (all named).
    """
    directory = Path(directory)
    manifest = read_manifest(directory)
    root = os.path.realpath(directory)
    listed = set(map(str, manifest["files"]))
    entries = {p.name: p for p in directory.iterdir()}
    refused = {name: problem for name in sorted(listed | set(entries) - {MANIFEST})
               if (problem := _entry_problem(directory, root, name))}
    present = {name for name, p in entries.items() if p.is_file()} - {MANIFEST} - set(refused)
    problems = list(refused.values())
    problems += [f"missing {f}" for f in sorted(listed - present - set(refused))]
    problems += [f"not in manifest: {f}" for f in sorted(present - listed)]
    problems += [f"hash mismatch: {f}" for f in sorted(listed & present)
                 if file_sha256(directory / f) != manifest["files"][f]]
    if problems:
        raise PackageIntegrityError(f"{directory}: " + "; ".join(problems))
    return manifest


def verify_intermediates(manifest: dict[str, Any], results: Path) -> tuple[int, list[str]]:
    """Recheck, in a results folder, the intermediates a package was built from.

    Parameters
    ----------
    manifest : a package's manifest (:func:`verify_files`), with ``intermediates``: path below
        the results folder -> SHA-256 of the motion stores, body tables, samples and limits
        parts the package was built from
    results : the results folder of the run that built it

    Returns
    -------
    checked : int, the number of intermediates recorded
    problems : list of str, one per file missing, named outside ``results``, or with other bytes
    """
    recorded = manifest.get("intermediates")
    if not isinstance(recorded, dict) or not recorded:
        return 0, [f"the package {manifest.get('name')} {manifest.get('version')} records no intermediates "
                   "(published before they were recorded); nothing to recheck"]
    results = Path(results)
    if not results.is_dir():
        return len(recorded), [f"{results}: not a folder"]
    problems = []
    for name, sha in sorted(recorded.items()):
        path = results / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            problems.append(f"{name}: not a path below the results folder {results}")
        elif not path.is_file():
            problems.append(f"{path}: missing")
        elif file_sha256(path) != sha:
            problems.append(f"{path}: its bytes differ from the ones the package was built from "
                            f"(SHA-256 {str(sha)[:16]}... recorded)")
    return len(recorded), problems
