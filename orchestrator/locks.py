"""One owner per results folder: a run or a study holds an exclusive lock on its folder for
its whole life (docs/reliability.md, "Disks and folders").

The lock is ``fcntl.flock`` on ``<folder>/.lock``, taken without waiting: a second run or
study on the folder gets :class:`FolderBusy` (a scenario error: exit 2) naming the owner
(its pid, host, command and start time, which the owner writes into the file) before it has
written anything. The operating system releases the lock when its process ends, however it
ends (a SIGKILL, a crash), so a crashed run's folder is free again at once, and ``--reuse``
or a rerun takes it. The owner removes the file when it is done; a taker checks that the
file it locked is still the one at that path (a file removed meanwhile is retried), so two
processes never both own a folder.

``flock`` locks are per open file: two runs on one folder in the same process exclude each
other too. On NFS, Linux maps ``flock`` onto the server's byte-range locks (NFSv4, or v3
with lockd); a file system without locking fails to lock: the folder is then refused as
not lockable (the error says so), never shared silently.
"""
from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path
from typing import Optional

from .scenario import ScenarioError

try:
    import fcntl
except ImportError:       # pragma: no cover - not on POSIX: no lock
    fcntl = None

LOCK_NAME = ".lock"


class FolderBusy(ScenarioError):
    """Another run or study owns the folder."""


class FolderLockError(ScenarioError):
    """The folder cannot be locked (not writable, no locking on its file system)."""


def _owner_text() -> str:
    return json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                       "command": " ".join(getattr(sys, "orig_argv", None) or [sys.executable] + sys.argv)[:500],
                       "since": time.strftime("%Y-%m-%dT%H:%M:%S%z")}) + "\n"


def _describe_owner(path: Path) -> str:
    try:
        owner = json.loads(path.read_text())
        return (f"pid {owner.get('pid')} on {owner.get('host')}, since {owner.get('since')}: "
                f"{owner.get('command')}")
    except (OSError, ValueError, AttributeError):
        return "owner unknown"


class FolderLock:
    """``with FolderLock(folder, "results folder"):`` the folder is this process's (module
    docstring); :meth:`acquire` and :meth:`release` for a longer life."""

    def __init__(self, folder, what: str = "results folder"):
        self.folder = Path(folder)
        self.what = what
        self.path = self.folder / LOCK_NAME
        self._fd: Optional[int] = None

    def acquire(self) -> "FolderLock":
        if self._fd is not None:
            return self
        for _ in range(10):
            try:
                self.folder.mkdir(parents=True, exist_ok=True)
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
            except OSError as exc:
                raise FolderLockError(f"{self.what} {self.folder} is not writable: "
                                      f"{exc.strerror or exc}") from None
            try:
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise FolderBusy(f"{self.what} {self.folder} is in use by another run or study "
                                 f"({_describe_owner(self.path)}); one at a time per folder: wait for it "
                                 f"to end or choose another --out") from None
            except OSError as exc:
                os.close(fd)
                raise FolderLockError(f"{self.what} {self.folder} cannot be locked against a second run "
                                      f"or study ({exc.strerror or exc}): choose a folder on a file "
                                      f"system with file locking") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:          # removed by its previous owner after we opened it: again
                os.close(fd)
                continue
            try:
                os.ftruncate(fd, 0)
                os.write(fd, _owner_text().encode())
            except OSError:
                pass              # the lock holds without the owner's description
            self._fd = fd
            return self
        raise FolderLockError(f"{self.what} {self.folder}: its lock file keeps being replaced")

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            if os.fstat(fd).st_ino == os.stat(self.path).st_ino:
                os.unlink(self.path)      # while still locked: a taker that opened it retries
        except OSError:
            pass
        os.close(fd)

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, *exc) -> bool:
        self.release()
        return False
