"""One writer per results folder: an OS file lock on ``DIR/.lock``.

Every process that writes into a results folder (``miocp-bench run``, ``report`` into the
folder, a :class:`benchmark.storage.ResultsStore` of the Python API) holds the folder's lock
while it writes. A second writer is refused at once with one line naming the holder (its pid,
command and start time, which the holder writes into the lock file). The lock is the kernel's
(``flock``): it ends with its process, so the lock of a process that was killed is taken over
by the next writer without any clean-up. Worker processes do not inherit it.

The lock file is opened like every file of the folder (:func:`benchmark.store.folder_files.open_file`):
a ``.lock`` that is a link or not a regular file is refused (CorruptResults), never written through.

Locks are advisory and local to one machine (``flock`` on a network file system may not be
shared between machines): two hosts writing one NFS folder is not supported.
"""

from __future__ import annotations

import fcntl
import json
import os
import sys
from datetime import UTC, datetime
from pathlib import Path

from formulations.errors import MiocpBenchError

from .folder_files import open_file

LOCK_FILE = ".lock"


class FolderBusy(MiocpBenchError, RuntimeError):
    """The results folder is held by another live writer; the message names it."""


def _holder(fd: int) -> str:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        info = json.loads(os.read(fd, 4096).decode("utf-8", errors="replace") or "{}")
        return f"pid {int(info['pid'])} ({str(info.get('command', '?'))[:200]}, since {info.get('since', '?')})"
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return "another process"


class FolderLock:
    """The exclusive lock of one results folder (``with FolderLock(DIR, command):``)."""

    def __init__(self, directory: str | os.PathLike, command: str = ""):
        self.directory = Path(directory)
        self.command = command or " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> FolderLock:
        """Take the lock, or raise FolderBusy naming the live holder (the folder is created if missing);
        CorruptResults if ``.lock`` is a link or not a regular file (nothing is written then)."""
        if self._fd is not None:
            return self
        self.directory.mkdir(parents=True, exist_ok=True)
        fd = open_file(self.directory / LOCK_FILE, os.O_RDWR | os.O_CREAT, folder=self.directory, what="lock")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise FolderBusy(
                f"{self.directory} is being written by {holder}; wait for it to finish, "
                "or write to another folder (--out)"
            ) from None
        since = datetime.now(UTC).isoformat(timespec="seconds")
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "command": self.command, "since": since}).encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            os.ftruncate(fd, 0)
        except OSError:
            pass
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def __del__(self) -> None:  # a store that was never closed: its lock ends with it
        try:
            self.release()
        except (OSError, TypeError):
            pass
