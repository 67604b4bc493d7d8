"""A lock file that one run holds on a folder: two runs never write one results folder at once.

Snakemake locks its working directory (``.snakemake/locks``), not the results folder, so two
checkouts whose configs name the same ``results`` would otherwise run side by side and trip over
each other's temporary files. :func:`acquire_run_lock` creates ``<folder>/run.lock`` (JSON: host,
pid, start time, checkout) under a temporary name and links it into place, which fails when the
file exists, so of two runs that start together exactly one gets it. A lock whose process is gone
(same host, the pid no longer running, or running but started after the lock: a reused pid, or
after a reboot) is stale: it is taken over with a warning, so a run killed with ``kill -9`` never
blocks the next one. A lock of another host cannot be checked and is never taken over.
"""

from __future__ import annotations

import datetime
import json
import os
import socket
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

#: The lock file's name inside the locked folder.
LOCK_NAME = "run.lock"


class RunLockError(RuntimeError):
    """The folder is locked by a run that is (or may be) still running; the message names it."""


@dataclass(frozen=True)
class LockHolder:
    """Who holds a lock: written into the lock file.

    Attributes
    ----------
    host : str, host name
    pid : int, process id of the run (the Snakemake process)
    started : str, when the lock was taken (ISO 8601, local time with its offset)
    checkout : str, the workflow's folder (the checkout that runs)
    token : str, unique per acquisition (tells one holder from another of the same pid)
    pid_start : int or None, the process's start time in clock ticks after boot (Linux)
    boot_id : str or None, the kernel's boot id (Linux)
    """

    host: str
    pid: int
    started: str
    checkout: str
    token: str
    pid_start: int | None = None
    boot_id: str | None = None

    def describe(self) -> str:
        """The holder in words: host, pid, start time and checkout."""
        where = f", checkout {self.checkout}" if self.checkout else ""
        return f"host {self.host}, pid {self.pid}, started {self.started}{where}"


def _process_start(pid: int) -> int | None:
    """Start time of a process in clock ticks after boot, None when unknown (not Linux)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])  # field 22; the name may contain spaces


def _process_state(pid: int) -> str | None:
    """The state letter of a process (``Z``: a zombie, dead), None when unknown."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


def current_holder(checkout: str = "") -> LockHolder:
    """A :class:`LockHolder` for this process."""
    pid = os.getpid()
    started = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    return LockHolder(socket.gethostname(), pid, started, str(checkout), uuid.uuid4().hex,
                      _process_start(pid), _boot_id())


def holder_running(holder: LockHolder) -> bool | None:
    """Whether the holder's process still runs: True, False, or None when it cannot be told
    (another host)."""
    if holder.host != socket.gethostname():
        return None
    if holder.boot_id and _boot_id() and holder.boot_id != _boot_id():
        return False  # the machine rebooted since
    try:
        os.kill(holder.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: it exists
        pass
    if _process_state(holder.pid) == "Z":
        return False
    start = _process_start(holder.pid)
    return holder.pid_start is None or start is None or start == holder.pid_start


def read_holder(path: str | Path) -> LockHolder | None:
    """The holder recorded in a lock file; None when there is no such file.

    Raises
    ------
    RunLockError
        The file exists but is not a lock file this module wrote.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    try:
        fields = json.loads(text)
        return LockHolder(**fields)
    except (ValueError, TypeError) as error:
        raise RunLockError(f"{path}: not a readable run lock ({error}); if no run uses this folder, "
                           "delete the file and start again") from None


def _create(path: Path, holder: LockHolder) -> bool:
    """Create the lock file with the holder's record; False when it exists already."""
    tmp = path.with_name(f".{path.name}.{holder.token}.partial")
    tmp.write_text(json.dumps(asdict(holder), indent=1) + "\n", encoding="utf-8")
    try:
        os.link(tmp, path)  # atomic, and fails on an existing file (also over NFS)
        return True
    except FileExistsError:
        return False
    finally:
        tmp.unlink(missing_ok=True)


class RunLock:
    """A held lock; :meth:`release` removes the file if it is still this holder's."""

    def __init__(self, path: Path, holder: LockHolder):
        self.path, self.holder = path, holder

    def release(self) -> None:
        try:
            held = read_holder(self.path)
        except RunLockError:
            return
        if held is not None and held.token == self.holder.token:
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> "RunLock":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def acquire_run_lock(folder: str | Path, checkout: str = "", warn: Callable[[str], None] | None = None,
                     attempts: int = 5) -> RunLock:
    """Take the lock of ``folder`` (created if absent) for this process.

    Parameters
    ----------
    folder : the folder to lock (the workflow's results folder)
    checkout : recorded in the lock, to name this run to another
    warn : called with a message when a stale lock is taken over
    attempts : tries when other runs take or drop the lock at the same moment

    Returns
    -------
    RunLock, to :meth:`~RunLock.release` when the run ends.

    Raises
    ------
    RunLockError
        Another run holds the lock (its host, pid, start time and checkout are named), or its
        host is another machine, so that it cannot be told whether that run still runs.
    """
    folder = Path(folder).absolute()  # released at exit, when the working directory may differ
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    me = current_holder(checkout)
    for _ in range(attempts):
        if _create(path, me):
            return RunLock(path, me)
        other = read_holder(path)
        if other is None:
            continue  # released in between: try again
        # This very process (an earlier workflow object in it) holds it: its own lock.
        own = (other.host, other.pid, other.pid_start, other.boot_id) == (me.host, me.pid, me.pid_start, me.boot_id)
        running = False if own else holder_running(other)
        if running is None:
            raise RunLockError(f"results folder {folder} is in use by another run ({other.describe()}), which "
                               f"cannot be checked from {me.host}; if that run is over, delete {path}")
        if running:
            raise RunLockError(f"results folder {folder} is in use by another run ({other.describe()}); "
                               f"wait for it to end or give this run another `results` folder (lock: {path})")
        # Stale: move it aside, and make sure it is the lock judged stale, not a new one that
        # another run took in the meantime (then put that one back).
        aside = path.with_name(f".{path.name}.{me.token}.stale")
        try:
            os.rename(path, aside)
        except FileNotFoundError:
            continue
        try:
            moved = read_holder(aside)
        except RunLockError:
            moved = None
        if moved is None or moved.token != other.token:
            try:
                os.link(aside, path)
            except FileExistsError:
                pass
            aside.unlink(missing_ok=True)
            continue
        aside.unlink(missing_ok=True)
        if warn is not None and not own:
            warn(f"took over the lock {path} of a run that is no longer running ({other.describe()})")
    raise RunLockError(f"could not take the lock {path}: other runs kept taking it; try again")
