"""Reading files that another process publishes while they are read.

A results folder's writer publishes a run by changing two files one after the other (results.csv,
then results.parquet: :meth:`benchmark.storage.ResultsStore.append`). A reader that finds them
apart may have read one before and one after a change: :func:`read_steady` reads again when any
of the files changed while it read, and lets a failure stand only when nothing changed under it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

READ_ATTEMPTS = 20
"""Reads before a failure is let stand although the files keep changing (a writer appends about
every 50 ms at the fastest; one read of a folder takes a few ms)."""
_T = TypeVar("_T")


def file_versions(paths: Sequence[Path]) -> tuple:
    """Which version of each file is there: (inode, size, modification time), None if missing."""
    versions: list[tuple[int, int, int] | None] = []
    for path in paths:
        try:
            st = os.stat(path)
        except OSError:
            versions.append(None)
        else:
            versions.append((st.st_ino, st.st_size, st.st_mtime_ns))
    return tuple(versions)


def read_steady(paths: Sequence[Path], read: Callable[[], _T], error: type[Exception]) -> _T:
    """``read()``, again (at most :data:`READ_ATTEMPTS` times, a few ms apart) while it raises
    ``error`` and one of ``paths`` changed during that read; an ``error`` raised while none changed
    is raised at once."""
    for attempt in range(READ_ATTEMPTS):
        before = file_versions(paths)
        try:
            return read()
        except error:
            if attempt + 1 == READ_ATTEMPTS or file_versions(paths) == before:
                raise
        time.sleep(0.005 * (attempt + 1))
    raise AssertionError("not reached: the last attempt returns or raises")
