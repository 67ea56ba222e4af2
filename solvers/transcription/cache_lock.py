"""An exclusive lock per entry of an on-disk cache, so that concurrent processes build an entry once.

A process that is about to build a missing entry takes the lock of that entry (an OS file lock,
``flock``, on ``<entry>.lock``), looks again whether the entry exists (another process may have
built it while this one waited), and builds it only if it is still missing. The kernel releases
the lock when its holder ends, killed or not, so a waiter never waits for a dead process; a
waiter gives up waiting after ``timeout_s`` (a holder that hangs) and builds the entry itself,
which is safe when entries are written atomically (renamed into place).

Lock files stay in the cache (removing one while another process waits on it would let a third
take a lock on a new file at the same time). Locks are local to one machine.
"""

from __future__ import annotations

import fcntl
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

POLL_S = 0.05
"""How often a waiter tries the lock again."""


@contextmanager
def entry_lock(entry: Path, timeout_s: float) -> Iterator[bool]:
    """Hold the exclusive lock of cache entry ``entry`` for the ``with`` block (its folder is
    created if missing); yields True when held, False when another process held it for more
    than ``timeout_s`` (the block then runs without it). Released when the block ends."""
    entry.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(entry.with_name(entry.name + ".lock"), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                held = True
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    held = False
                    break
                time.sleep(POLL_S)
        yield held
    finally:
        os.close(fd)  # closing the last descriptor releases the lock
