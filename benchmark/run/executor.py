"""Where runs execute: every run in its own worker process, serially, on local cores, or on Dask.

:func:`execute_isolated` is the unit: it starts a worker process for one case, waits at most
``timeout_s`` (then kills the worker's process group: a ``timeout`` row), and turns a worker that
died (segfault, ``abort()``, out-of-memory kill) into an ``error`` row with the signal and the
last lines the worker printed. It always returns a row. The worker is forked from a fork server
(:mod:`benchmark.run.forkserver`: the harness's modules already imported, a run starts in
milliseconds) when one is given, else it is a fresh interpreter, ``python -m benchmark.run.worker``.

Executors run many cases and yield each result as it finishes, so the caller stores it at once:
:class:`LocalExecutor` (``--jobs N``: N worker processes at a time, forked from one fork server
that lives as long as its :meth:`~LocalExecutor.run`, driven by threads that only wait; fresh
interpreters where no fork server can run) and :class:`DaskExecutor` (``--scheduler
tcp://HOST:PORT`` or ``local``: ``execute_isolated`` as a Dask task, each run a fresh interpreter,
so a crash kills a worker process, never a Dask worker).

Trust: Dask sends results back pickled, and unpickling runs code, so the cluster is code you
trust, like a suite file. What comes back is checked to be the run's RunResult before it is stored.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO

import pandas as pd

import formulations
import solvers
from formulations.errors import MiocpBenchError
from formulations.spec import options_json
from solvers import hooks
from solvers.base import NOTICE_ENV, available_cores

from ..contract import IDENTITY_COLUMNS
from ..store.storage import ResultsStore, read_parquet
from .forkserver import Forked, ForkServer, ForkServerError
from .runner import Case, base_row, run_case
from .worker import FreshWorker

NOTICES_FILE = "notices.txt"
NOTICE_POLL_S = 0.25
"""How often a waiting executor looks for a worker's new notices (the wait ends as soon as the
worker does)."""
OUTPUT_TAIL_LINES = 12
"""Non-empty lines of a dead worker's output quoted (joined by `` | ``) in its ``error``; the
whole output goes to the suite's log."""


@dataclass
class RunResult:
    """One finished run: its results row, trajectory (None when there is none) and worker output."""

    case: Case
    row: dict
    trajectory: pd.DataFrame | None
    output: str
    wall_s: float


PROJECT_ROOT = Path(__file__).resolve().parents[1]
"""Where this package's top-level packages live (site-packages, or the source checkout)."""


def worker_path() -> list[str]:
    """The worker's import path: the parent's (test plugins, installed plugins), without the
    working folder, which the worker runs ``python -P`` without too. A ``benchmark.py`` or
    ``solvers/`` there cannot shadow the package; a user's ``module:Class`` from the working folder
    is still found, after everything installed (:func:`formulations.registry.import_user_module`)."""
    cwd = Path.cwd().resolve()
    kept = [str(PROJECT_ROOT)]
    for entry in sys.path:
        if entry and Path(entry).resolve() != cwd and entry not in kept:
            kept.append(entry)
    return kept


def _worker_env(folder: Path | None, cores: int | None = None, solver: str = "") -> dict[str, str]:
    """The worker's import path (:func:`worker_path`), one BLAS/OpenMP thread per run so that
    ``--jobs N`` means N busy cores, not N x threads, and the file the worker's notices go to
    (:func:`solvers.base.notify`; none for the fork server, whose arrow allocator is also told
    not to start its background thread). ``cores``: the cores one run may use for the processes
    and threads it starts itself when runs share the machine, which ``solver`` caps in the
    environment through its hook (:func:`solvers.hooks.limit_threads`)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(worker_path())
    env.pop("PYTHONSTARTUP", None)
    env["MIOCP_BENCH_PARENT_PID"] = str(os.getpid())  # the worker exits if this process is already gone
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        env.setdefault(var, "1")
    if cores is not None and solver:
        hooks.limit_threads(solver, env, cores)
    if folder is None:
        env.setdefault("JE_ARROW_MALLOC_CONF", "background_thread:false")
    else:
        env[NOTICE_ENV] = str(folder / NOTICES_FILE)
    return env


def _signal_name(returncode: int) -> str:
    try:
        return signal.Signals(-returncode).name
    except ValueError:
        return f"signal {-returncode}"


def _tail(text: str, lines: int = OUTPUT_TAIL_LINES) -> str:
    """The lines that say why a worker died: around faulthandler's report (its innermost frames
    come first), else the last ones."""
    kept = [ln.strip() for ln in text.splitlines() if ln.strip()]
    fatal = next((i for i, ln in enumerate(kept) if ln.startswith("Fatal Python error")), None)
    return " | ".join(kept[max(0, fatal - 3) : fatal + 6] if fatal is not None else kept[-lines:])


Worker = FreshWorker | Forked
"""A running worker process: ``pid``, ``wait(timeout) -> bool``, ``kill()``, ``returncode``, ``lost``."""


class _LiveWorkers:
    """Worker processes currently running, so an interrupted suite can kill them all."""

    def __init__(self):
        self._lock = threading.Lock()
        self._workers: set[Worker] = set()

    def add(self, proc: Worker) -> None:
        with self._lock:
            self._workers.add(proc)

    def discard(self, proc: Worker) -> None:
        with self._lock:
            self._workers.discard(proc)

    def kill_all(self) -> None:
        """SIGKILL to every live worker's process group (the threads waiting on them then return)."""
        with self._lock:
            workers = list(self._workers)
        for proc in workers:
            proc.kill()


LIVE = _LiveWorkers()

RUN_FOLDER_PREFIX = "miocp-run-"
"""Each run's exchange folder is ``<tmp>/miocp-run-<pid>-<random>``, <pid> the process that made it."""
_swept = False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # somebody else's live process
        return True
    return True


def sweep_stale_run_folders(tmp_dir: Path | None = None) -> list[Path]:
    """Remove the run folders whose making process is gone (a suite killed with kill -9 cannot
    remove its own); returns what was removed. Folders of live processes are left alone."""
    removed = []
    for folder in Path(tmp_dir or tempfile.gettempdir()).glob(f"{RUN_FOLDER_PREFIX}*"):
        pid = folder.name[len(RUN_FOLDER_PREFIX) :].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def _run_folder() -> Path:
    """A fresh exchange folder for one run; the first of a process also sweeps stale ones."""
    global _swept
    if not _swept:
        _swept = True
        sweep_stale_run_folders()
    return Path(tempfile.mkdtemp(prefix=f"{RUN_FOLDER_PREFIX}{os.getpid()}-"))


Notice = Callable[[Case, str], None]
"""Called with a run's case and each notice its worker gives while it runs (e.g. a C compile)."""


class _Notices:
    """The notices a worker appends to its file, handed on as they arrive."""

    def __init__(self, path: Path, case: Case, on_notice: Notice | None):
        self.path, self.case, self.on_notice = path, case, on_notice
        self.seen: list[str] = []

    def poll(self) -> None:
        try:
            lines = self.path.read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            return
        for line in lines[len(self.seen) :]:
            self.seen.append(line)
            if self.on_notice is not None:
                self.on_notice(self.case, line)


def _wait(proc: Worker, timeout_s: float | None, notices: _Notices) -> bool:
    """Wait for the worker (handing on its notices); True if it was killed at ``timeout_s``. The
    wait ends as soon as the worker does."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        left = None if deadline is None else deadline - time.monotonic()
        if proc.wait(NOTICE_POLL_S if left is None else max(0.0, min(NOTICE_POLL_S, left))):
            notices.poll()
            return False
        notices.poll()
        if left is not None and left <= NOTICE_POLL_S:
            proc.kill()
            proc.wait()
            return True


def _start(folder: Path, out: IO[bytes], server: ForkServer | None, cores: int | None, solver: str) -> Worker:
    """The worker of the run of ``solver`` in ``folder``: forked from ``server``, else (or if that
    server died by itself) a fresh interpreter; its output goes to ``out``."""
    env = _worker_env(folder, cores, solver)
    if server is not None:
        try:
            return server.spawn(folder, env, worker_path())
        except ForkServerError:
            if server.stopped:  # the suite is being interrupted: no new runs
                raise
    return FreshWorker.start(folder, out, env)


def execute_isolated(
    case: Case,
    timeout_s: float | None = None,
    on_notice: Notice | None = None,
    server: ForkServer | None = None,
    cores: int | None = None,
) -> RunResult:
    """Run one case in its own worker process (forked from ``server`` when given, else a fresh
    interpreter); always returns a row (ok, timeout or error). The worker's notices go to
    ``on_notice`` while it runs, and into the run's output. ``cores`` caps the processes the run
    starts itself (None: all cores; see :func:`_worker_env`)."""
    folder = _run_folder()
    start = time.perf_counter()
    try:
        (folder / "case.json").write_text(json.dumps(asdict(case)), encoding="utf-8")
        notices = _Notices(folder / NOTICES_FILE, case, on_notice)
        with open(folder / "output.log", "w+b") as out:
            proc = _start(folder, out, server, cores, case.solver)
            LIVE.add(proc)
            try:
                timed_out = _wait(proc, timeout_s, notices)
            finally:
                LIVE.discard(proc)
                proc.close()
            out.seek(0)
            output = out.read().decode("utf-8", errors="replace")
        output = "".join(f"notice: {line}\n" for line in notices.seen) + output
        return _result(case, folder, proc, timed_out, timeout_s, output, time.perf_counter() - start)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _death(proc: Worker) -> str:
    """How a worker that left no row ended."""
    returncode = proc.returncode
    if proc.lost or returncode is None:
        return "worker process lost: the fork server that started it died (the run got SIGKILL)"
    if returncode < 0:
        why = f"worker process died: {_signal_name(returncode)}"
        return why + (" (killed: out of memory, or by hand)" if returncode == -signal.SIGKILL else "")
    return f"worker process exited with code {returncode} without a result"


def _result(
    case: Case, folder: Path, proc: Worker, timed_out: bool, timeout_s: float | None, output: str, wall_s: float
) -> RunResult:
    row_file, traj_file = folder / "row.json", folder / "trajectory.parquet"
    if timed_out:
        row = base_row(case)
        row.update(status="timeout", error=f"run exceeded the {timeout_s:g} s limit (--timeout); its worker was killed")
        return RunResult(case, row, None, output, wall_s)
    if row_file.exists():
        row = json.loads(row_file.read_text(encoding="utf-8"))
        frame = read_parquet(traj_file) if traj_file.exists() else None
        return RunResult(case, row, frame, output, wall_s)
    row = base_row(case)
    why, tail = _death(proc), _tail(output)
    row.update(status="error", error=f"{why}; its last output: {tail}" if tail else why)
    return RunResult(case, row, None, output, wall_s)


def checked_result(case: Case, result: object) -> RunResult:
    """``result`` if it is the RunResult of ``case`` (what a Dask cluster sends back is checked
    before it is stored), else an error row saying so."""
    if (
        isinstance(result, RunResult)
        and result.case == case
        and isinstance(result.row, dict)
        and (result.trajectory is None or isinstance(result.trajectory, pd.DataFrame))
    ):
        return result
    return _error_result(
        case, f"the Dask cluster returned a {type(result).__name__}, not this run's result; nothing of it was stored"
    )


def _same(value: object, expected: object) -> bool:
    try:
        return type(value) is type(expected) and bool(value == expected)
    except Exception:  # noqa: BLE001 - a value that cannot be compared is not the case's
        return False


def checked_row(result: RunResult) -> RunResult:
    """``result`` if its row is a row of its case, from whichever executor (a worker's row file, a
    Dask result): a dict with every column of the contract (as :func:`~benchmark.runner.base_row`
    writes them) and one of its statuses, its run id, scenario, solver, mode and seed those of the
    case, its trajectory a DataFrame or None. Otherwise an error row of the case saying what was wrong, and nothing of
    the result is stored: a row carrying another case's run id cannot replace that case's row."""
    case, row = result.case, result.row
    if not isinstance(row, dict):
        return _error_result(case, f"the run returned a {type(row).__name__} as its row; nothing of it was stored")
    expected = base_row(case)
    missing = [c for c in expected if c not in row]
    wrong = [c for c in IDENTITY_COLUMNS if c not in missing and not _same(row[c], expected[c])]
    if missing:
        why = f"has no column {', '.join(missing)}"
    elif wrong:
        why = f"has {wrong[0]} {str(row[wrong[0]])[:80]!r}, not this run's"
    elif row["status"] not in solvers.STATUSES:
        why = f"has status {str(row['status'])[:40]!r}, not one of {', '.join(solvers.STATUSES)}"
    elif not (result.trajectory is None or isinstance(result.trajectory, pd.DataFrame)):
        why = f"came with a {type(result.trajectory).__name__} as its trajectory"
    else:
        return result
    return _error_result(case, f"the row returned for {case.run_id} {why}; nothing of it was stored")


def _error_result(case: Case, error: str) -> RunResult:
    row = base_row(case)
    row.update(status="error", error=error)
    return RunResult(case, row, None, "", float("nan"))


class InProcessExecutor:
    """Runs cases in this process, one after the other: no isolation, no timeout. For debugging
    and for tests that patch the process (e.g. plugin registries); the CLI never uses it."""

    jobs = 1
    description = "this process (not isolated)"

    def __enter__(self) -> InProcessExecutor:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def run(
        self, cases: Iterable[Case], timeout_s: float | None = None, on_notice: Notice | None = None
    ) -> Iterator[RunResult]:
        for case in cases:
            start = time.perf_counter()
            row, frame = run_case(case)
            yield RunResult(case, row, frame, "", time.perf_counter() - start)


class LocalExecutor:
    """``jobs`` worker processes at a time on this machine, forked from one fork server (fresh
    interpreters where none can run); results in completion order."""

    def __init__(self, jobs: int = 1):
        if jobs < 1:
            raise ValueError(f"--jobs: must be >= 1, got {jobs}")
        self.jobs = jobs
        self.description = f"{jobs} local worker process{'es' if jobs > 1 else ''}"

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc) -> None:
        LIVE.kill_all()

    def run(
        self, cases: Iterable[Case], timeout_s: float | None = None, on_notice: Notice | None = None
    ) -> Iterator[RunResult]:
        """Run ``cases``, ``jobs`` at a time; the fork server lives until the last one is done."""
        pending = list(cases)
        if not pending:
            return
        server = start_fork_server(pending, on_notice)
        cores = max(1, available_cores() // self.jobs) if self.jobs > 1 else None  # runs share the cores
        with ThreadPoolExecutor(max_workers=self.jobs, thread_name_prefix="miocp-run") as pool:
            running: set[Future] = set()

            def start_more() -> None:
                while pending and len(running) < self.jobs:
                    running.add(pool.submit(execute_isolated, pending.pop(0), timeout_s, on_notice, server, cores))

            try:
                while pending or running:
                    start_more()
                    done, running = wait(running, return_when=FIRST_COMPLETED)
                    for future in done:
                        result = future.result()
                        start_more()  # the next run goes on while the caller stores this one
                        yield result
            finally:  # interrupted (Ctrl-C, an exception in the caller): no orphan workers
                pending.clear()
                LIVE.kill_all()
                if server is not None:
                    server.stop()


def _plugin_modules(cases: Sequence[Case]) -> list[str]:
    """The modules of the cases' scenario builders and solver classes (this process imported them
    when it expanded the cases); names that do not resolve are left out."""
    modules = []
    for name in sorted({c.scenario for c in cases}):
        with contextlib.suppress(Exception):  # a broken plugin is reported by its runs
            modules.append(formulations.get(name).builder.__module__)
    for name in sorted({c.solver for c in cases}):
        with contextlib.suppress(Exception):
            modules.append(solvers.get(name).__module__)
    return list(dict.fromkeys(modules))


def start_fork_server(cases: Sequence[Case], on_notice: Notice | None = None) -> ForkServer | None:
    """A started fork server for ``cases`` (their plugin modules imported, their problems built
    where every run of one is the same), or None where none can run (said as a notice of the first
    case); stop it with :meth:`ForkServer.stop`."""
    try:
        problems = {(c.scenario, options_json(c.scenario_options)): c.scenario_options for c in cases}
        return ForkServer.start(_worker_env(None), _plugin_modules(cases), [(k[0], v) for k, v in problems.items()])
    except ForkServerError as exc:
        if on_notice is not None:
            on_notice(cases[0], f"no fork server ({exc}): every run starts a fresh interpreter")
        return None


CONNECT_TIMEOUT_S = 10


class SchedulerError(MiocpBenchError, RuntimeError):
    """The Dask cluster cannot be started or reached (before any run started)."""


class DaskExecutor:
    """Runs cases as Dask tasks (each one still in its own worker process).

    ``address`` is ``tcp://HOST:PORT`` of a running scheduler, or ``local`` for a LocalCluster of
    ``jobs`` single-threaded workers started (and closed) here.
    """

    def __init__(self, address: str, jobs: int = 2):
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ImportError("--scheduler needs dask.distributed: pip install 'miocp-bench[dask]'") from None
        self.address = address
        self.jobs = jobs
        self.description = f"Dask scheduler {address}" + (f" ({jobs} workers)" if address == "local" else "")
        self.client = self.cluster = None

    def __enter__(self) -> DaskExecutor:
        """Start or reach the cluster (SchedulerError if it cannot), before anything runs."""
        self.client, self.cluster = self._client()
        return self

    def __exit__(self, *exc) -> None:
        import logging

        quiet = [logging.getLogger(name) for name in ("distributed", "tornado", "asyncio")]
        levels = [log.level for log in quiet]
        for log in quiet:  # a closing cluster logs closed connections as errors: not ours to show
            log.setLevel(logging.CRITICAL + 1)
        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        except Exception:  # noqa: BLE001 - the results are stored; a noisy shutdown is not a failure
            pass
        finally:
            for log, level in zip(quiet, levels):
                log.setLevel(level)
            self.client = self.cluster = None

    def _security(self):
        """Dask's own security settings (``distributed.comm.tls.*`` in its configuration); a
        ``tls://`` address without them is a SchedulerError, not a connection that hangs or fails."""
        from distributed.security import Security

        security = Security()
        if self.address.startswith("tls://") and not (security.tls_ca_file and security.tls_client_cert):
            raise SchedulerError(
                f"--scheduler {self.address}: TLS needs Dask's security settings "
                "(distributed.comm.tls.ca-file and tls.client.cert in the Dask configuration, "
                "e.g. DASK_DISTRIBUTED__COMM__TLS__CA_FILE); none are set"
            )
        return security

    def _client(self):
        import logging

        from distributed import Client, LocalCluster

        security = self._security() if self.address != "local" else None
        try:
            if self.address != "local":
                return Client(self.address, timeout=f"{CONNECT_TIMEOUT_S}s", security=security), None
            cluster = LocalCluster(
                n_workers=self.jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            return Client(cluster), cluster
        except (OSError, TimeoutError, RuntimeError, ValueError) as exc:
            raise SchedulerError(
                f"--scheduler {self.address}: cannot start or reach the Dask cluster: {type(exc).__name__}: {exc}"
            ) from None

    def run(
        self, cases: Iterable[Case], timeout_s: float | None = None, on_notice: Notice | None = None
    ) -> Iterator[RunResult]:
        """``on_notice`` is not called: notices of runs on the cluster reach only their output (the log)."""
        from distributed import as_completed

        if self.client is None:  # used without ``with``: own the connection for this call
            with self:
                yield from self.run(cases, timeout_s)
            return
        futures = {  # a Dask worker machine runs several runs at once: each on one core
            self.client.submit(execute_isolated, case, timeout_s, None, None, 1, pure=False): case for case in cases
        }
        try:
            for future in as_completed(futures):
                case = futures[future]
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - a lost Dask worker is this run's error row
                    yield _error_result(case, f"Dask task failed: {type(exc).__name__}: {exc}")
                    continue
                yield checked_result(case, result)
        finally:
            self.client.cancel(list(futures))


def run_cases(
    cases: Sequence[Case],
    store: ResultsStore | None = None,
    on_result: Callable[[RunResult], None] | None = None,
    executor=None,
    timeout_s: float | None = None,
    on_notice: Callable[[Case, str], None] | None = None,
) -> pd.DataFrame:
    """Run cases, each in its own worker process (``executor``: serial by default), storing every
    row in ``store`` as soon as its run finishes; returns this call's rows in completion order.
    ``on_notice(case, line)`` gets what a running worker announces (e.g. a compile to C)."""
    rows = []
    for result in (executor or LocalExecutor(1)).run(cases, timeout_s, on_notice=on_notice):
        result = checked_row(result)
        if store is not None:
            store.append(result.row, result.trajectory)
        if on_result is not None:
            on_result(result)
        rows.append(result.row)
    return pd.DataFrame(rows)
