"""The worker process of one run: ``python -m benchmark.run.worker FOLDER``, or a process forked from
the fork server (:mod:`benchmark.run.forkserver`), which calls :func:`run_folder` the same way.

Reads ``FOLDER/case.json``, runs the case (:func:`benchmark.runner.run_case`) and writes
``FOLDER/trajectory.parquet`` then ``FOLDER/row.json`` (the row last: a row file present means the
run finished). Anything the solver prints goes to this process's stdout/stderr, which the
parent captures into the suite's log. A segfault or abort here kills only this process; the
parent turns it into an ``error`` row. :class:`FreshWorker` is the parent's handle of a fresh one.
"""

from __future__ import annotations

import ctypes
import faulthandler
import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path
from typing import IO

PARENT_ENV = "MIOCP_BENCH_PARENT_PID"
"""The suite process that started this worker (set by benchmark.executor)."""


def die_with_parent(parent: int | None = None) -> None:
    """Linux: get SIGKILL when the parent dies (a ``kill -9`` of the suite leaves no orphan runs).
    A parent that died before this was set (while Python started) is noticed here: exit at once.
    ``parent`` is the expected parent's pid (default: :data:`PARENT_ENV`)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    expected = str(parent) if parent is not None else os.environ.get(PARENT_ENV, "")
    if expected.isdigit() and os.getppid() != int(expected):
        os._exit(1)


def run_folder(folder: str | os.PathLike) -> int:
    """Run the case of ``folder/case.json`` and write its trajectory, then its row; returns 0. A
    problem the fork server built before this process was forked is used as it is
    (:data:`benchmark.runner.PROBLEMS`); the solver is constructed once, for the case's spec."""
    from ..store.storage import atomic_write_text, json_default, write_parquet_atomic
    from .runner import Case, run_case

    path = Path(folder)
    case = Case(**json.loads((path / "case.json").read_text(encoding="utf-8")))
    row, frame = run_case(case)
    if frame is not None:
        write_parquet_atomic(path / "trajectory.parquet", frame)
    atomic_write_text(path / "row.json", json.dumps(row, default=json_default))
    return 0


def main(folder: str) -> int:
    """The worker as a fresh interpreter (``python -m benchmark.run.worker FOLDER``)."""
    die_with_parent()
    faulthandler.enable()  # a segfault prints the Python stack into the run's log
    return run_folder(folder)


class FreshWorker:
    """A fresh interpreter as a run's worker, as the suite process sees it: :meth:`wait` wakes as
    soon as it exits (through a pidfd where the platform has one), :meth:`kill` kills its process
    group."""

    def __init__(self, proc: subprocess.Popen):
        self.proc, self.pid = proc, proc.pid
        self.lost = False
        """Always False: the suite process is this worker's parent and sees how it ended."""
        try:
            self._exited: int | None = os.pidfd_open(proc.pid)
        except (AttributeError, OSError):
            self._exited = None

    @classmethod
    def start(cls, folder: Path, out: IO[bytes], env: dict[str, str]) -> FreshWorker:
        """Start ``python -m benchmark.run.worker FOLDER`` in its own session, its output to ``out``."""
        proc = subprocess.Popen(
            [sys.executable, "-P", "-m", "benchmark.run.worker", str(folder)],
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
        return cls(proc)

    @property
    def returncode(self) -> int | None:
        """The exit code (-N: killed by signal N); None while it runs."""
        return self.proc.returncode

    def wait(self, timeout: float | None = None) -> bool:
        """True once the worker has exited, else False at ``timeout``."""
        if self._exited is not None and not select.select([self._exited], [], [], timeout)[0]:
            return False
        try:
            self.proc.wait(timeout=None if self._exited is not None else timeout)
        except subprocess.TimeoutExpired:
            return False
        return True

    def kill(self) -> None:
        """SIGKILL to the worker's process group."""
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass

    def close(self) -> None:
        if self._exited is not None:
            os.close(self._exited)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
