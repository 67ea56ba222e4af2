"""The agents' NLPs of one sample solved on several cores, in worker processes forked at compile time.

When a problem separates into one NLP per agent (Remark 2), the NLPs of one sample are
independent. CasADi holds Python's GIL while an NLP solver runs, so threads would solve them one
after the other; processes solve them at the same time. A :class:`PartPool` forks its workers
from the process that compiled the NLPs, so each worker has them already (nothing is pickled or
rebuilt). Agent i belongs to worker ``i % workers`` (worker 0 is this process) and stays there
with its warm start. Per sample, every worker receives the measured state and parameters
through a pipe, solves its agents, and answers with their relaxed solutions. The computations
and inputs are those of the serial loop, so the results are the same bits.

Workers end when the pool is closed or collected, when this process dies (their end of the pipe
reads end-of-file), or with the process group (the harness's timeout). A worker that fails or
dies turns into a :class:`~solvers.base.SolverError` of the sample, never a hang.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
import weakref
from collections.abc import Sequence
from multiprocessing import Pipe
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from formulations.decompose import SubProblem

from ..base import SolverError
from ..transcription.nlp import NlpResult

_EMPTY = np.zeros(0)


def _compact(res: NlpResult) -> NlpResult:
    """What the sample needs of a worker's solution (the warm start stays with the worker)."""
    return NlpResult(
        res.status, res.return_status, res.x, res.w, res.u, res.s, res.objective, res.iterations,
        res.solve_s, _EMPTY, _EMPTY, _EMPTY, res.end_time_s, res.solver,
    )  # fmt: skip


def solve_parts(
    parts: Sequence[Any], subs: Sequence[SubProblem], mine: Sequence[int], x0: np.ndarray, t0_s: float, p: np.ndarray
) -> tuple[dict[int, NlpResult], Exception | None]:
    """Agents ``mine`` solved one after the other from the same state and parameters: their
    results, and the first exception if one raised. Every agent is solved even when one raises,
    in a worker of a pool as in the serial loop, so that both keep the same warm starts."""
    results: dict[int, NlpResult] = {}
    failure = None
    for i in mine:
        try:
            results[i] = parts[i].solve(x0[subs[i].states], t0_s, subs[i].local_parameters(p))
        except Exception as exc:  # noqa: BLE001 - the sample's failure, raised once all are solved
            failure = failure or exc
    return results, failure


def _prime(parts: Sequence[Any], mine: Sequence[int]) -> None:
    """One warm-up of every solver this process's agents use (a forked process writes its copy of
    the solvers' memory on first use: page faults that would land in the first sample), then
    forget every warm start."""
    bases = {id(b): b for b in (getattr(parts[i], "base", parts[i]) for i in mine)}
    for base in bases.values():
        base.warm_up()
    for i in mine:
        parts[i].reset()


def _serve(conn: Connection, parts: Sequence[Any], subs: Sequence[SubProblem], mine: Sequence[int]) -> None:
    """A worker's loop: solve or reset its agents when told, until the pipe closes."""
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        try:
            if message[0] == "solve":
                _, x0, t0_s, p = message
                solved, failure = solve_parts(parts, subs, mine, x0, t0_s, p)
                if failure is not None:
                    raise failure
                answer = [_compact(solved[i]) for i in mine]
            elif message[0] == "reset":
                answer = [parts[i].reset() for i in mine]
            else:
                return
            conn.send(("ok", answer))
        except Exception as exc:  # noqa: BLE001 - the sample's failure, reported to the parent
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


STOP_WAIT_S = 2.0
"""How long a closed pool waits for its workers to exit before it kills them."""

_OPEN: weakref.WeakSet = weakref.WeakSet()
"""This process's ends of every pool's pipes: a worker closes the ones it inherits, so that no
other process keeps a pipe open (a pool's workers read end-of-file when it closes)."""


def _stop(conns: list[Connection], pids: list[int], owner_pid: int) -> None:
    """Tell the workers to stop, close the pipes, and reap the workers (killed if they do not exit);
    in a process forked from the owner, only close its copies of the pipes."""
    if os.getpid() != owner_pid:
        for conn in conns:
            conn.close()
        return
    for conn in conns:
        with contextlib.suppress(OSError, ValueError):
            conn.send(("stop",))
        conn.close()
    deadline = time.monotonic() + STOP_WAIT_S
    for pid in pids:
        with contextlib.suppress(ChildProcessError):
            while os.waitpid(pid, os.WNOHANG) == (0, 0):
                if time.monotonic() > deadline:
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    break
                time.sleep(0.005)


class PartPool:
    """The parts (one NLP solver per agent, with ``solve(x0, t0_s, p)`` and ``reset()``) of one
    sample spread over ``workers`` processes, this one included."""

    def __init__(self, parts: Sequence[Any], subs: Sequence[SubProblem], workers: int):
        if not hasattr(os, "fork"):
            raise SolverError("workers > 1 needs os.fork (not on this platform)")
        self.parts, self.subs = list(parts), list(subs)
        self.workers = max(1, min(int(workers), len(self.parts)))
        self.mine = [list(range(w, len(self.parts), self.workers)) for w in range(self.workers)]
        self._conns: list[Connection] = []
        self._pids: list[int] = []
        self._owner_pid = os.getpid()
        self._broken = ""
        self._finalizer = weakref.finalize(self, _stop, self._conns, self._pids, self._owner_pid)  # before a fork
        for w in range(1, self.workers):
            self._fork(w)
        _prime(self.parts, self.mine[0])
        self._gather([None] * len(self.parts), list(range(1, self.workers)))  # every worker primed

    def __getstate__(self):
        raise TypeError("a pool of NLP worker processes cannot be pickled: compile where it solves")

    def _fork(self, w: int) -> None:
        parent_end, child_end = Pipe()
        pid = os.fork()
        if pid == 0:  # the worker: keep only its own end of its own pipe
            try:
                parent_end.close()
                for conn in list(_OPEN):
                    conn.close()
                _prime(self.parts, self.mine[w])
                child_end.send(("ok", []))  # primed: ready for the first sample
                _serve(child_end, self.parts, self.subs, self.mine[w])
            finally:
                os._exit(0)
        child_end.close()
        _OPEN.add(parent_end)
        self._conns.append(parent_end)
        self._pids.append(pid)

    def _check_usable(self) -> None:
        if not self._finalizer.alive:
            raise SolverError("the pool of NLP workers is closed")
        if os.getpid() != self._owner_pid:
            raise SolverError("the pool of NLP workers belongs to the process that compiled it")
        if self._broken:
            raise SolverError(f"the pool of NLP workers is broken: {self._broken}")

    def _send(self, message: tuple) -> list[int]:
        """``message`` to every worker; the workers it reached (a dead one breaks the pool)."""
        reached = []
        for w, conn in enumerate(self._conns, start=1):
            try:
                conn.send(message)
                reached.append(w)
            except OSError:
                self._broken = self._broken or f"worker {w} died (its pipe is closed)"
        return reached

    def _gather(self, results: list, reached: list[int]) -> None:
        """The answers of the workers in ``reached`` into ``results`` (by agent); a SolverError if
        one failed or died, or the pool broke (every sent request is answered first)."""
        errors = [self._broken] if self._broken else []
        for w in reached:
            try:
                kind, answer = self._conns[w - 1].recv()
            except (EOFError, OSError):
                kind, answer = "error", "the worker process died"
                self._broken = self._broken or f"worker {w} died"
            if kind != "ok":
                errors.append(f"worker {w}: {answer}")
                continue
            for i, res in zip(self.mine[w], answer):
                results[i] = res
        if errors:
            raise SolverError("; ".join(errors))

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> list[NlpResult]:
        """Every agent's relaxed solution from the same measured state and parameters, in agent order."""
        self._check_usable()
        reached = self._send(("solve", x0, t0_s, p))
        results: list = [None] * len(self.parts)
        solved, failure = solve_parts(self.parts, self.subs, self.mine[0], x0, t0_s, p)
        for i, res in solved.items():
            results[i] = res
        self._gather(results, reached)  # always: an unread answer would be taken for the next sample's
        if failure is not None:
            raise failure
        return results

    def reset(self) -> None:
        """Forget every agent's warm start, in every worker."""
        self._check_usable()
        reached = self._send(("reset",))
        for i in self.mine[0]:
            self.parts[i].reset()
        self._gather([None] * len(self.parts), reached)

    def close(self) -> None:
        """End the workers (also done when the pool is collected or this process exits)."""
        self._finalizer()
