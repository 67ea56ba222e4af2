"""A fork server: one process that imports the harness's modules once, then forks one process per run.

A run forked from it starts in milliseconds instead of paying an interpreter start and the
imports of NumPy, pandas, pyarrow and CasADi (about 0.5 s), and still runs alone: each forked
process leads its own process group (a timeout kills the run and everything it started), writes
its output to the run's ``output.log``, and its exit status (a signal for a segfault or
``abort()``) goes back to the suite process, which turns it into a row as for a fresh worker.

``python -P -m benchmark.run.forkserver FD`` is started by :meth:`ForkServer.start`, which writes on
its stdin what else to prepare: the modules of the suite's scenarios and solvers, and the
scenarios to build once (built-in ones that are not seeded, so every run of one starts from the
same problem: each forked run gets a copy). Then the server checks that it runs a single thread
(forking a process with threads can copy a held lock), answers ``ready`` on its control socket
``FD``, and waits: each message on it is a run
folder with one socket attached, on which the server sends the run's pid, then its exit code.
When the control socket closes (the suite process finished, or died of ``kill -9``) the server
kills the process groups of the runs still going, reaps them and exits; each forked process also
gets SIGKILL if the server dies first. The forked process reads ``process.json`` in the run
folder (working folder, environment and import path of the suite process at the time of the run),
then runs :func:`benchmark.run.worker.run_folder`.
"""

from __future__ import annotations

import faulthandler
import gc
import importlib
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from . import worker

PRELOAD = ("benchmark.run.runner", "benchmark.store.storage", "pyarrow.parquet")
"""Imported by the server before it forks anything; none of them starts a thread (checked)."""
PROCESS_FILE = "process.json"
START_TIMEOUT_S = 120.0
"""How long the server may take to import :data:`PRELOAD` and answer."""
STOP_TIMEOUT_S = 10.0
PID_TIMEOUT_S = 30.0


class ForkServerError(RuntimeError):
    """The fork server cannot be started here, or is gone."""


def _threads() -> int:
    """Threads of this process, native ones included where ``/proc`` tells."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()


def _preload(modules: Sequence[str], problems: Sequence[tuple[str, dict]]) -> None:
    """Import what every run imports and the modules of the runs' scenarios and solvers
    (``modules``: one that fails to import is left to the runs, which report it), read the plugin
    registries' entry points (their metadata only), and build the ``problems`` that are the same
    for every run of them (:func:`_build`); then freeze the heap, so that forked processes do not
    copy it when the garbage collector walks it."""
    import formulations.registry
    import solvers

    for name in PRELOAD:
        importlib.import_module(name)
    for name in modules:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - each run imports it again and reports what fails
            pass
    formulations.registry.names()
    solvers.names()
    for scenario, options in problems:
        _build(scenario, options)
    gc.collect()
    gc.freeze()


def _build(name: str, options: dict) -> None:
    """Build a built-in scenario that is not seeded (its problem depends on its options only, not
    on a run's seed) into :data:`benchmark.runner.PROBLEMS`; a forked run starts from its copy.
    Plugins' scenarios are built by their runs (the server imports their modules, but calls no
    builder of theirs), and so is a build that fails (its runs report it)."""
    import formulations
    from formulations.fingerprint import problem_fingerprint
    from formulations.registry import BUILTIN_SOURCE

    from .runner import scenario_problem

    try:
        scenario = formulations.get(name)
        if scenario.source == BUILTIN_SOURCE and not scenario.seeded:
            problem = scenario_problem(scenario, options, None)
            problem_fingerprint(problem)  # computed once here: every forked run has it
    except Exception:  # noqa: BLE001 - the runs build it themselves and report what fails
        pass


def serve(ctrl_fd: int) -> None:
    """The server's main loop (``python -m benchmark.run.forkserver FD``; on stdin the JSON of
    :meth:`ForkServer.start`'s ``modules`` and ``problems``)."""
    ctrl = socket.socket(fileno=ctrl_fd)
    try:
        asked = json.loads(sys.stdin.read() or "{}")
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)  # the runs' stdin, as a fresh worker's
        os.close(devnull)
        _preload(asked.get("modules", []), [tuple(p) for p in asked.get("problems", [])])
    except Exception as exc:  # noqa: BLE001 - the suite falls back to fresh interpreters and says why
        ctrl.send(f"error: importing the harness failed: {type(exc).__name__}: {exc}".encode()[:4000])
        return
    if (threads := _threads()) > 1:
        ctrl.send(f"error: {threads} threads after the imports, and forking a threaded process is unsafe".encode())
        return
    ctrl.send(b"ready")
    wake, wake_in = socket.socketpair()
    for end in (wake, wake_in):
        end.setblocking(False)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    signal.set_wakeup_fd(wake_in.fileno(), warn_on_full_buffer=False)
    runs: dict[int, socket.socket] = {}
    try:
        while True:
            ready, _, _ = select.select([ctrl, wake], [], [])
            if wake in ready:
                _drain(wake)
                _reap(runs, os.WNOHANG)
            if ctrl in ready:
                folder, fds, _, _ = socket.recv_fds(ctrl, 4096, 1)
                if not folder and not fds:
                    return  # the suite process closed the socket, or died
                for fd in fds:
                    conn = socket.socket(fileno=fd)
                    try:
                        pid = _fork(folder.decode(), conn, [ctrl, wake, wake_in, *runs.values()])
                    except OSError:  # no memory or processes left: the suite starts this run itself
                        conn.close()
                        continue
                    runs[pid] = conn
                    _send(conn, pid)
    finally:
        for pid in runs:
            _kill(pid)
        _reap(runs, 0)


def _drain(sock: socket.socket) -> None:
    try:
        while sock.recv(4096):
            pass
    except BlockingIOError:
        pass


def _send(conn: socket.socket, value: int) -> None:
    try:
        conn.sendall(f"{value}\n".encode())
    except OSError:
        pass  # the suite process stopped waiting for this run


def _reap(runs: dict[int, socket.socket], flags: int) -> None:
    """Send the exit code of each finished run (of every run with ``flags = 0``) and forget it."""
    while runs:
        try:
            pid, status = os.waitpid(-1, flags)
        except ChildProcessError:
            return
        if pid == 0:
            return
        conn = runs.pop(pid, None)
        if conn is not None:
            _send(conn, os.waitstatus_to_exitcode(status))
            conn.close()


def _kill(pid: int) -> None:
    """SIGKILL to the run's process group (to the process itself if it has none yet)."""
    for kill in (os.killpg, os.kill):
        try:
            kill(pid, signal.SIGKILL)
            return
        except ProcessLookupError:
            continue
        except PermissionError:
            return


def _fork(folder: str, conn: socket.socket, inherited: list[socket.socket]) -> int:
    sys.stdout.flush()
    sys.stderr.flush()
    server = os.getpid()
    pid = os.fork()
    if pid == 0:
        _child(folder, server, conn, inherited)
    return pid


def _child(folder: str, server: int, conn: socket.socket, inherited: list[socket.socket]) -> NoReturn:
    """The forked run: its own session, the server's sockets closed, the suite process's working
    folder, environment and import path, its output to the run's log; never returns."""
    code = 1
    try:
        os.setsid()
        signal.set_wakeup_fd(-1)
        for sig in (signal.SIGCHLD, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        for sock in (conn, *inherited):
            sock.close()
        worker.die_with_parent(server)
        request = json.loads((Path(folder) / PROCESS_FILE).read_text(encoding="utf-8"))
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        sys.path[:] = request["path"] + [p for p in sys.path if p not in request["path"]]
        sys.argv = [worker.__file__, folder]
        out = os.open(Path(folder) / "output.log", os.O_WRONLY | os.O_APPEND)
        os.dup2(out, 1)
        os.dup2(out, 2)
        os.close(out)
        faulthandler.enable()  # a segfault prints the Python stack into the run's log
        code = worker.run_folder(folder)
    except SystemExit as exc:  # sys.exit() in a run: the exit code a fresh interpreter would give
        code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
        if exc.code is not None and not isinstance(exc.code, int):
            print(exc.code, file=sys.stderr)
    except BaseException:  # noqa: BLE001 - a forked process must end here, never in the server's loop
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


class Forked:
    """One run forked by the server: its ``pid``, :meth:`wait` and :meth:`kill` (its process group)."""

    def __init__(self, sock: socket.socket):
        self._sock = sock
        self._buffer = b""
        self.pid = 0
        self.returncode: int | None = None
        """The exit code (-N: killed by signal N); None while it runs, or when it was lost."""
        self.lost = False
        """The server died before it said how the run ended (the run got SIGKILL then)."""

    def _line(self, timeout: float | None) -> bytes | None:
        """The server's next line; b"" when it closed the socket, None at ``timeout``."""
        while b"\n" not in self._buffer:
            if not select.select([self._sock], [], [], timeout)[0]:
                return None
            chunk = self._sock.recv(256)
            if not chunk:
                return b""
            self._buffer += chunk
        line, _, self._buffer = self._buffer.partition(b"\n")
        return line

    def wait(self, timeout: float | None = None) -> bool:
        """True once the run has ended (``returncode`` set, or ``lost``), else False at ``timeout``."""
        if self.returncode is None and not self.lost:
            line = self._line(timeout)
            if line is None:
                return False
            try:
                self.returncode = int(line)
            except ValueError:
                self.lost = True
        return True

    def kill(self) -> None:
        """SIGKILL to the run's process group, unless it has ended."""
        if self.returncode is None and not self.lost:
            _kill(self.pid)

    def close(self) -> None:
        self._sock.close()


class ForkServer:
    """The suite process's end of a fork server: :meth:`start`, :meth:`spawn` runs, :meth:`stop`."""

    def __init__(self, proc: subprocess.Popen, ctrl: socket.socket):
        self._proc, self._ctrl = proc, ctrl
        self._lock = threading.Lock()
        self.stopped = False

    @classmethod
    def start(
        cls,
        env: dict[str, str],
        modules: Sequence[str] = (),
        problems: Sequence[tuple[str, dict]] = (),
        timeout_s: float = START_TIMEOUT_S,
    ) -> ForkServer:
        """Start a server with ``env`` that also imports ``modules`` and builds ``problems``
        (scenario names with their options: see :func:`_build`), and wait until it is ready;
        ForkServerError if it cannot start here (no fork), failed its imports or runs threads
        after them."""
        if not hasattr(os, "fork") or not hasattr(socket, "send_fds"):
            raise ForkServerError("this platform cannot fork")
        preload = json.dumps({"modules": list(modules), "problems": [list(p) for p in problems]})
        try:
            ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        except OSError as exc:
            raise ForkServerError(f"no control socket: {exc}") from None
        with theirs:
            try:
                proc = subprocess.Popen(
                    [sys.executable, "-P", "-m", "benchmark.run.forkserver", str(theirs.fileno())],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    env=env,
                    pass_fds=(theirs.fileno(),),
                    start_new_session=True,
                )
            except OSError as exc:
                ours.close()
                raise ForkServerError(f"it could not be started: {exc}") from None
        server = cls(proc, ours)
        ours.settimeout(timeout_s)
        try:
            stdin = proc.stdin
            assert stdin is not None  # started with stdin=PIPE
            with stdin:
                stdin.write(preload.encode())
            answer = ours.recv(4096)
        except TimeoutError:
            answer = f"error: not ready after {timeout_s:g} s".encode()
        except OSError:  # it died before it read what to preload
            answer = b""
        ours.settimeout(None)
        if answer != b"ready":
            server.stop()
            why = answer.decode(errors="replace").removeprefix("error: ")
            raise ForkServerError(why or f"it exited with code {proc.returncode}")
        return server

    def spawn(self, folder: Path, env: dict[str, str], path: list[str]) -> Forked:
        """Fork a process that runs the case in ``folder`` (its ``case.json``, ``output.log``) with
        ``env``, the import path ``path`` and this process's working folder."""
        request = {"cwd": os.getcwd(), "env": env, "path": path}
        (folder / PROCESS_FILE).write_text(json.dumps(request), encoding="utf-8")
        ours, theirs = socket.socketpair()
        try:
            with self._lock:
                socket.send_fds(self._ctrl, [str(folder).encode()], [theirs.fileno()])
        except OSError as exc:
            ours.close()
            raise ForkServerError(f"the fork server is gone ({exc})") from None
        finally:
            theirs.close()
        run = Forked(ours)
        pid = run._line(PID_TIMEOUT_S)
        if not pid or not pid.isdigit():
            run.close()
            raise ForkServerError("the fork server did not start the run")
        run.pid = int(pid)
        return run

    def stop(self) -> None:
        """Close the control socket: the server kills the runs still going and exits."""
        self.stopped = True
        self._ctrl.close()
        try:
            self._proc.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            _kill(self._proc.pid)
            self._proc.wait()


if __name__ == "__main__":
    serve(int(sys.argv[1]))
