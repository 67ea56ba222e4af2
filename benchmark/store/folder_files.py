"""The one way the harness opens a file in a folder it writes (a results folder, the folder beside a
report page): :func:`open_file`.

Every file read, created, replaced or deleted there goes through it: the path must lie inside the
folder (no ``..``, not absolute, no symbolic link between the folder and the file), the file is
opened with ``O_NOFOLLOW | O_NONBLOCK`` and must then be a regular file (``fstat``), so that a
link is never followed (nothing is written through it, nothing outside the folder read) and a
FIFO or device is refused at once instead of blocking the command. The folder itself may be a
link (the user named it). A refusal is :class:`CorruptResults`, one line naming the file.

On top of it: :func:`opened` (a binary file to read), :func:`check_file` (a regular file or
nothing, before a command writes), :func:`write_atomic` (a temporary file of the writer's own,
then rename), :func:`remove_file` and :func:`odd_entry` (what a folder listing holds besides files
and folders).
"""

from __future__ import annotations

import errno
import fcntl
import os
import secrets
import stat
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from formulations.errors import MiocpBenchError

__all__ = [
    "CorruptResults",
    "TEMP_SUFFIX",
    "check_file",
    "inside_folder",
    "odd_entry",
    "open_file",
    "opened",
    "remove_file",
    "write_atomic",
]

TEMP_SUFFIX = ".tmp"
"""Temporary files of an atomic write are ``.NAME.<pid>.<random>.tmp`` beside the file."""

_O_PATH = getattr(os, "O_PATH", os.O_RDONLY)
"""Open without reading (Linux): no permission needed, a FIFO does not block, a link is opened as a link."""

_KINDS = {
    stat.S_IFLNK: "a symbolic link",
    stat.S_IFDIR: "a folder",
    stat.S_IFIFO: "a FIFO",
    stat.S_IFSOCK: "a socket",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
}


class CorruptResults(MiocpBenchError, ValueError):
    """A results folder that cannot be read back as it was written, or a file in a folder the
    harness writes that is a link, not a regular file, or outside the folder; nothing in it is changed."""


def _kind(mode: int) -> str:
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def _refused(path: Path, mode: int, what: str) -> CorruptResults:
    name = str(path) if what == "file" else f"{path} ({what})"
    if stat.S_ISLNK(mode):
        return CorruptResults(f"{name}: a symbolic link; refused (the harness follows no link in a folder it writes)")
    return CorruptResults(f"{name}: {_kind(mode)}, not a regular file; refused: move it away")


def odd_entry(path: Path) -> str | None:
    """What ``path`` is when it is neither a regular file nor a folder (``"a symbolic link"``, ``"a
    FIFO"``, ...), None when it is one of them or missing (never follows a link, never blocks)."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return None
    return None if stat.S_ISREG(mode) or stat.S_ISDIR(mode) else _kind(mode)


def inside_folder(path: str | os.PathLike, folder: str | os.PathLike | None = None, what: str = "file") -> Path:
    """``path`` if it lies inside ``folder`` (default: its own parent) by its name: relative to it
    without ``..``, and every part between them that exists a real folder (not a link). Raises
    CorruptResults otherwise. The file itself is :func:`open_file`'s to check."""
    path = Path(path)
    root = Path(folder) if folder is not None else path.parent
    try:
        parts = path.relative_to(root).parts
    except ValueError:
        parts = ("..",)
    if not parts or ".." in parts:
        raise CorruptResults(f"{path}: {what} outside {root} (an absolute path or '..'); refused")
    current = root
    for part in parts[:-1]:
        current = current / part
        try:
            mode = os.lstat(current).st_mode
        except FileNotFoundError:
            break  # created below by the writer, inside the folder
        if not stat.S_ISDIR(mode):
            raise CorruptResults(f"{current}: {_kind(mode)} where a folder of {root} belongs; refused")
    return path


def open_file(
    path: str | os.PathLike,
    flags: int = os.O_RDONLY,
    *,
    folder: str | os.PathLike | None = None,
    what: str = "file",
    mode: int = 0o644,
) -> int:
    """``os.open(path, flags)`` of a regular file inside ``folder`` (default: the file's parent),
    never through a link and never blocking: the file descriptor (blocking again, close-on-exec).
    Raises CorruptResults naming the file when :func:`inside_folder` refuses the path or the file
    is a link, a folder, a FIFO or a device; FileNotFoundError and other OS errors as ``os.open``."""
    path = inside_folder(path, folder, what)
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, mode)
    except OSError as exc:
        if exc.errno not in (errno.ELOOP, errno.EISDIR, errno.ENXIO, errno.EWOULDBLOCK):
            raise
        raise _refused(path, os.lstat(path).st_mode, what) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise _refused(path, info.st_mode, what)
        if not flags & _O_PATH:  # an O_PATH descriptor has no status flags
            fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
    except BaseException:
        os.close(fd)
        raise
    return fd


@contextmanager
def opened(
    path: str | os.PathLike, *, folder: str | os.PathLike | None = None, what: str = "file"
) -> Iterator[BinaryIO]:
    """The file opened for reading through :func:`open_file` (``with opened(p) as f: ...``)."""
    with os.fdopen(open_file(path, os.O_RDONLY, folder=folder, what=what), "rb") as handle:
        yield handle


def check_file(path: str | os.PathLike, *, folder: str | os.PathLike | None = None, what: str = "file") -> bool:
    """True if ``path`` is a regular file inside ``folder``, False if there is nothing; CorruptResults
    for anything else there (a link, a folder, a FIFO) or a path that leaves the folder. Reads nothing."""
    try:
        os.close(open_file(path, _O_PATH, folder=folder, what=what))
    except FileNotFoundError:
        return False
    return True


def remove_file(path: str | os.PathLike, *, folder: str | os.PathLike | None = None, what: str = "file") -> bool:
    """Delete a regular file inside ``folder`` (:func:`check_file`'s checks: a link is refused, not
    deleted); False if there was none."""
    if not check_file(path, folder=folder, what=what):
        return False
    try:
        os.unlink(path)
    except FileNotFoundError:
        return False
    return True


def write_atomic(
    path: str | os.PathLike,
    write: Callable[[str], None],
    *,
    folder: str | os.PathLike | None = None,
    what: str = "file",
) -> None:
    """Write ``path`` (inside ``folder``, default its parent) atomically: ``write(tmp)`` fills a
    temporary file of this process (``.NAME.<pid>.<random>.tmp``, created through :func:`open_file`),
    which then replaces the file by rename. What is there must be a regular file or nothing
    (:func:`check_file`), so a link is neither written through nor replaced. Missing folders between
    ``folder`` and the file are created; the temporary file is removed on failure."""
    path = Path(path)
    check_file(path, folder=folder, what=what)
    path.parent.mkdir(parents=True, exist_ok=True)
    inside_folder(path, folder, what)  # the folders just made (or found) are real folders
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{TEMP_SUFFIX}")
    os.close(open_file(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, folder=folder, what=what))
    try:
        write(str(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)
