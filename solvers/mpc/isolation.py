"""A computation in a forked child process with a wall-time limit, for solver code that may never return.

fatrop has no time limit, and where an iterate evaluates to NaN (a square root or logarithm of a
state that the iterates may drive out of its domain) its inertia correction repeats the
factorisation forever: the call never comes back to Python, so no signal or thread can stop it.
What must not hang (``nlp=auto``'s warm-up at compile time) runs here instead: in a child forked
from this process (the same objects, nothing rebuilt), killed when it does not answer in time.
Where ``fork`` does not exist, the computation runs in this process, as before.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Outcome:
    """What an isolated computation gave: ``value`` when ``ok``, else ``why`` it gave nothing."""

    ok: bool
    value: Any = None
    why: str = ""
    error: BaseException | None = None
    """The exception ``compute`` raised (where it could be sent back), for the caller to raise again."""


def run_isolated(compute: Callable[[], Any], limit_s: float) -> Outcome:
    """``compute()`` in a forked child: its (picklable) value, or why there is none (no answer
    within ``limit_s`` seconds, the child killed; an exception, in ``error`` where it pickles;
    the child died). What ``compute`` changes in its objects stays in the child."""
    if not hasattr(os, "fork"):
        return Outcome(True, compute())
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: compute, send, leave without running the parent's exit handlers
        os.close(read_fd)
        try:
            try:
                payload = pickle.dumps(Outcome(True, compute()))
            except BaseException as exc:  # noqa: BLE001 - the parent reports it
                why = f"{type(exc).__name__}: {exc}"
                try:
                    payload = pickle.dumps(Outcome(False, why=why, error=exc))
                except Exception:  # noqa: BLE001 - an exception that cannot be pickled is sent as text
                    payload = pickle.dumps(Outcome(False, why=why))
            with os.fdopen(write_fd, "wb") as pipe:
                pipe.write(payload)
        finally:
            os._exit(0)
    os.close(write_fd)
    try:
        data, finished = _read_until(read_fd, time.monotonic() + limit_s)
    finally:
        os.close(read_fd)
        if not finished:
            _kill(pid)
        os.waitpid(pid, 0)
    if not finished:
        return Outcome(False, why=f"no answer within {limit_s:g} s (stopped)")
    if not data:
        return Outcome(False, why="the process computing it died")
    return pickle.loads(data)


def _read_until(fd: int, deadline: float) -> tuple[bytes, bool]:
    """Everything written to ``fd`` until its end, and whether the end came before ``deadline``."""
    chunks: list[bytes] = []
    while (left := deadline - time.monotonic()) > 0:
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            break
        chunk = os.read(fd, 1 << 16)
        if not chunk:
            return b"".join(chunks), True
        chunks.append(chunk)
    return b"".join(chunks), False


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
