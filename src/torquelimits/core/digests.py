"""File digests (SHA-256): recorded by the writer of an intermediate, checked by its readers.

Every intermediate that a later stage reads is written by one rule and has its digest recorded
beside it by that rule: a file ``x`` gets ``x.sha256`` (:func:`write_hash_record`: size,
SHA-256 and the writing rule), a folder of outputs gets ``digests.json`` inside it
(:func:`write_folder_digests`: every file's SHA-256). A job that reads the intermediate checks
its bytes against the record first (:func:`verify_recorded`, :func:`verify_folder_digests`):
a file changed or corrupted after it was written stops that job with the file named and how to
rebuild it. A job that only needs the digest (the package's provenance, the publication check)
takes the recorded one while the file's size and mtime are the record's
(:func:`recorded_sha256`).

Standard library only: the consumer side (``torquelimits.load``, ``torquelimits verify``) hashes
with :func:`file_sha256` too.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

from torquelimits.core.atomic import write_text

#: Name of the digest record inside a folder output (:func:`write_folder_digests`).
FOLDER_DIGESTS = "digests.json"
#: Every record written and every check made is logged here (a job's log: what it cost).
LOG = logging.getLogger(__name__)


class IntermediateDigestError(RuntimeError):
    """An intermediate file does not match the digest its writer recorded, or has no record.

    It means the workflow's files were altered after they were written (an edit, a copy over
    them, a disk fault), not that the input data are bad; the message names the file, the
    record and how to rebuild the file.
    """


@dataclass(frozen=True)
class HashRecord:
    """What :func:`write_hash_record` wrote beside a file.

    Attributes
    ----------
    size : int, bytes of the file when it was written
    sha256 : str, hex SHA-256 of those bytes
    writer : str, the workflow rule that wrote the file ("" when not recorded)
    """

    size: int
    sha256: str
    writer: str = ""


def _timed_sha256(path: Path, what: str) -> str:
    """:func:`file_sha256`, with its size and time logged (``what``: "recorded", "checked")."""
    wall, cpu = time.perf_counter(), time.process_time()
    sha = file_sha256(path)
    LOG.info("digest %s: %s, %.1f MB in %.3f s (%.3f CPU s)", what, path, path.stat().st_size / 1e6,
             time.perf_counter() - wall, time.process_time() - cpu)
    return sha


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB blocks; ~1.6 GB/s with SHA extensions)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def hash_record_path(path: str | Path) -> Path:
    """Where :func:`write_hash_record` keeps a file's digest: ``<file>.sha256`` beside it."""
    path = Path(path)
    return path.with_name(path.name + ".sha256")


def write_hash_record(path: str | Path, writer: str = "") -> str:
    """Hash a file just written and record the digest beside it (``<file>.sha256``).

    The record holds the size, the SHA-256 and, when given, the rule that wrote the file (for
    the message of a reader that finds the file changed); it gets the file's mtime, so that its
    text depends only on the content (outputs stay byte-identical between runs) and
    :func:`recorded_sha256` can tell whether the file was rewritten since.

    Parameters
    ----------
    path : the file just written
    writer : the workflow rule that wrote it (``"dynamics"``), named in the rebuild hint

    Returns
    -------
    str, the hex SHA-256
    """
    path = Path(path)
    sha = _timed_sha256(path, "recorded")
    info = path.stat()
    record = hash_record_path(path)
    write_text(record, "\t".join([str(info.st_size), sha] + ([writer] if writer else [])) + "\n")
    os.utime(record, ns=(info.st_atime_ns, info.st_mtime_ns))
    return sha


def read_hash_record(path: str | Path) -> HashRecord | None:
    """The record :func:`write_hash_record` wrote beside ``path``; None if there is none or it
    cannot be parsed (a record is a few bytes: a damaged one is as good as none)."""
    try:
        fields = hash_record_path(path).read_text(encoding="utf-8").split()
        if len(fields) in (2, 3) and len(fields[1]) == 64:
            return HashRecord(int(fields[0]), fields[1], fields[2] if len(fields) == 3 else "")
    except (OSError, ValueError, UnicodeDecodeError):
        pass
    return None


def rebuild_hint(output: str | Path, writer: str = "") -> str:
    """How to rebuild a workflow output: force the job that writes it (and the jobs after it).

    Deleting the file alone is not enough: Snakemake does not rebuild a missing intermediate
    while the outputs after it are up to date (a failed reader has also removed its own outputs).
    """
    job = f"the job of rule {writer} that writes it" if writer else "the job that writes it"
    return f"rebuild it with `snakemake --forcerun {output}` ({job}, and every job after it, run again)"


def _mismatch(path: Path, recorded: str, found: str, writer: str) -> str:
    """The message of a file whose size or SHA-256 (``found``) is not the recorded one."""
    by = f"rule {writer}" if writer else "its writer"
    record = hash_record_path(path)
    return (f"{path}: its bytes do not match the SHA-256 that {by} recorded in {record} "
            f"({found}; recorded {recorded}): the file was changed or corrupted after it was written, "
            f"and is not used; {rebuild_hint(path, writer)}")


def verify_recorded(path: str | Path, writer: str = "") -> str:
    """Hash a file and check it against the digest its writer recorded (read side).

    The whole file is read and hashed whatever its mtime says, so an edit that kept the mtime,
    or a fault of the disk, is found too.

    Parameters
    ----------
    path : an intermediate with a record (:func:`write_hash_record`)
    writer : the rule expected to have written it, named when the record does not say

    Returns
    -------
    str, the hex SHA-256 (equal to the recorded one)

    Raises
    ------
    IntermediateDigestError
        No (readable) record beside the file, or its size or SHA-256 differs from the record.
    FileNotFoundError
        The file does not exist.
    """
    path = Path(path)
    record = read_hash_record(path)
    if record is None:
        raise IntermediateDigestError(
            f"{path}: no digest record {hash_record_path(path)} beside it (its writer records one), so "
            f"its content cannot be checked; {rebuild_hint(path, writer)}")
    writer = record.writer or writer
    size = path.stat().st_size
    if size != record.size:
        raise IntermediateDigestError(_mismatch(path, f"{record.size} bytes", f"{size} bytes", writer))
    sha = _timed_sha256(path, "checked")
    if sha != record.sha256:
        raise IntermediateDigestError(_mismatch(path, f"SHA-256 {record.sha256[:16]}...", f"SHA-256 {sha[:16]}...",
                                                writer))
    return sha


def recorded_sha256(path: str | Path) -> str:
    """SHA-256 of a file, for a job that needs its digest but not its content.

    The recorded digest (:func:`write_hash_record`) while the file's size and mtime are the
    record's; otherwise the file is hashed, and a hash other than the recorded one is an error
    (the file changed after its writer recorded it). A file without a record is hashed.

    Raises
    ------
    IntermediateDigestError
        The file was rewritten after its record with other bytes.
    """
    path = Path(path)
    record = read_hash_record(path)
    if record is not None:
        try:
            info, kept = path.stat(), hash_record_path(path).stat()
        except OSError:
            info = kept = None
        if info is not None and (record.size, kept.st_mtime_ns) == (info.st_size, info.st_mtime_ns):
            return record.sha256
        return verify_recorded(path)
    return file_sha256(path)


def _folder_files(folder: Path) -> list[str]:
    """Relative POSIX paths of the files below ``folder`` that :func:`write_folder_digests`
    records: not hidden (no part starting with ``.``), not the record itself."""
    names = (p.relative_to(folder) for p in folder.rglob("*") if p.is_file())
    return sorted(n.as_posix() for n in names if n.as_posix() != FOLDER_DIGESTS
                  and not any(part.startswith(".") for part in n.parts))


def _log_folder(what: str, folder: Path, files: dict[str, str], wall: float, cpu: float) -> None:
    size = sum((folder / name).stat().st_size for name in files if (folder / name).is_file())
    LOG.info("digests %s: %s, %d files, %.1f MB in %.3f s (%.3f CPU s)", what, folder, len(files), size / 1e6,
             time.perf_counter() - wall, time.process_time() - cpu)


def write_folder_digests(folder: str | Path, writer: str = "") -> dict[str, str]:
    """Record the SHA-256 of every file below a folder output in ``<folder>/digests.json``.

    Call it last, inside the folder's atomic write (:func:`torquelimits.core.atomic.atomic_directory`).
    Paths are POSIX, relative to the folder, sorted; the record depends only on the content.
    Hidden files (a name starting with ``.``, such as Snakemake's ``.snakemake_timestamp`` of a
    folder output) are neither recorded nor checked: no reader reads them.

    Returns
    -------
    dict, relative path -> hex SHA-256
    """
    folder = Path(folder)
    wall, cpu = time.perf_counter(), time.process_time()
    files = {name: file_sha256(folder / name) for name in _folder_files(folder)}
    _log_folder("recorded", folder, files, wall, cpu)
    write_text(folder / FOLDER_DIGESTS, json.dumps({"writer": writer, "files": files}, indent=1,
                                                   sort_keys=True) + "\n")
    return files


def verify_folder_digests(folder: str | Path, writer: str = "") -> dict[Path, str]:
    """Check every file below a folder output against its ``digests.json`` (read side).

    Parameters
    ----------
    folder : a folder written with :func:`write_folder_digests`
    writer : the rule expected to have written it, named when the record does not say

    Returns
    -------
    dict, path of every recorded file -> hex SHA-256

    Raises
    ------
    IntermediateDigestError
        No readable record, a recorded file missing, a file not in the record, or a file whose
        bytes differ; every problem is named, with how to rebuild the folder.
    """
    folder = Path(folder)
    record = folder / FOLDER_DIGESTS
    try:
        recorded = json.loads(record.read_text(encoding="utf-8"))
        files, writer = dict(recorded["files"]), recorded.get("writer") or writer
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        raise IntermediateDigestError(f"{folder}: no readable digest record {record} (its writer records one), "
                                      f"so its files cannot be checked; {rebuild_hint(folder, writer)}") from None
    present = set(_folder_files(folder))
    problems = [f"{folder / name}: missing" for name in sorted(set(files) - present)]
    problems += [f"{folder / name}: not in the record" for name in sorted(present - set(files))]
    found = {}
    wall, cpu = time.perf_counter(), time.process_time()
    for name in sorted(set(files) & present):
        sha = file_sha256(folder / name)
        found[folder / name] = sha
        if sha != files[name]:
            problems.append(f"{folder / name}: SHA-256 {sha[:16]}..., recorded {str(files[name])[:16]}...")
    _log_folder("checked", folder, files, wall, cpu)
    if problems:
        by = f"rule {writer}" if writer else "its writer"
        raise IntermediateDigestError(
            f"{folder}: files differ from the digests that {by} recorded in {record} ({'; '.join(problems)}): "
            f"changed or corrupted after they were written, and not used; {rebuild_hint(folder, writer)}")
    return found
