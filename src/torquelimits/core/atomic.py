"""Atomic file output: every rule output is written under a temporary name and renamed.

A job killed half-way (``kill -9``, a full disk) then leaves either the previous complete file
or no file under the final name, never a truncated one that a rerun would take for finished.
The temporary name sits in the same folder (``rename`` is atomic only within a file system)
and starts with ``.`` and ends with ``.partial`` so that a leftover is easy to recognise.
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: Suffix of temporary files; a leftover one is from a killed job and safe to delete.
PARTIAL_SUFFIX = ".partial"


def remove_partials(path: str | Path) -> None:
    """Remove the temporary files or folders that a killed writer of ``path`` left behind.

    Only one job writes a given output at a time (Snakemake sees to it), so any partial of
    ``path`` that exists when a new write starts is a leftover.
    """
    path = Path(path)
    for leftover in path.parent.glob(f".{glob.escape(path.name)}.*{PARTIAL_SUFFIX}"):
        if leftover.is_dir() and not leftover.is_symlink():
            shutil.rmtree(leftover, ignore_errors=True)
        else:
            leftover.unlink(missing_ok=True)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed onto ``path`` when the block succeeds.

    The block writes the file at the yielded path (with any library: Arrow, pandas, text).
    On success the file is flushed to disk and renamed into place; on an exception it is
    removed and ``path`` is left as it was.

    Examples
    --------
    >>> with atomic_path("out.parquet") as tmp:  # doctest: +SKIP
    ...     table.to_parquet(tmp)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_partials(path)
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=PARTIAL_SUFFIX, dir=path.parent)
    os.close(handle)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb") as written:  # the data reach the disk before the name does
            os.fsync(written.fileno())
        # mkstemp creates 0600 files; outputs get the usual permissions (umask).
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> None:
    """Write UTF-8 text atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json(path: str | Path, value: Any) -> None:
    """Write JSON atomically, keys sorted and indented (deterministic bytes)."""
    write_text(path, json.dumps(value, indent=2, sort_keys=True) + "\n")


def write_parquet(frame: Any, path: str | Path) -> None:
    """Write a pandas DataFrame as Parquet atomically, without the index."""
    with atomic_path(path) as tmp:
        frame.to_parquet(tmp, index=False)


@contextmanager
def atomic_directory(path: str | Path) -> Iterator[Path]:
    """A temporary folder beside ``path``, renamed onto ``path`` when the block succeeds.

    ``path`` must not exist (Snakemake removes a rule's outputs before running it); on an
    exception the temporary folder is removed.
    """

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_partials(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=PARTIAL_SUFFIX, dir=path.parent))
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        os.rename(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
