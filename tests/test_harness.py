"""The harness at scale: worker isolation, timeouts, kill -9 and --resume, corrupted folders,
--jobs and Dask, suites from TOML, progress and logs. End to end through the real CLI, and the
fork server that starts the runs (crashes, timeouts, output, no processes left behind)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pandas as pd
import pytest

import reports
from benchmark.run.executor import LocalExecutor
from benchmark.run.forkserver import ForkServer
from benchmark.run.runner import Case, run_case
from benchmark.store.storage import RESULT_COLUMNS, check_folder
from tests_helpers import TESTS, run_cli

FAULTS = [
    "plugins_for_tests:AbortingSolver",
    "plugins_for_tests:SegfaultingSolver",
    "plugins_for_tests:OomKilledSolver",
    "plugins_for_tests:HangingSolver",
    "plugins_for_tests:CrashingSolver",
]
SMALL = ["--scenario", "nsb_encounter", "--mode", "open_loop"]
COMPARED = [
    "status",
    "cost",
    "switches",
    "switches_per_agent",
    "max_violation",
    "integral_violation",
    "min_distance",
    "eta",
]


def json_rows(proc: subprocess.CompletedProcess) -> list[dict]:
    return [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]


def stored(directory: Path) -> pd.DataFrame:
    return pd.read_parquet(directory / "results.parquet")


# ----------------------------------------------------------------- isolation, timeouts, faults


@pytest.fixture(scope="module")
def fault_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults")
    args = [a for f in FAULTS for a in ("--solver", f)]
    proc = run_cli(
        "run",
        *SMALL,
        "--solver",
        "logic",
        *args,
        "--solver",
        "fixed",
        "--timeout",
        "15",
        "--out",
        str(out),
        "--json",
        "--no-report",
    )
    return out, proc, {r["solver"]: r for r in json_rows(proc)}


def test_crashing_and_hanging_workers_become_rows_and_the_suite_finishes(fault_run):
    out, proc, rows = fault_run
    assert proc.returncode == 1  # some runs errored
    assert set(rows) == {"logic", "fixed", *FAULTS}
    assert rows["plugins_for_tests:AbortingSolver"]["status"] == "error"
    assert "SIGABRT" in rows["plugins_for_tests:AbortingSolver"]["error"]
    assert "about to abort" in rows["plugins_for_tests:AbortingSolver"]["error"]  # what the worker printed
    assert "SIGSEGV" in rows["plugins_for_tests:SegfaultingSolver"]["error"]
    assert "Segmentation fault" in rows["plugins_for_tests:SegfaultingSolver"]["error"]
    assert "SIGKILL" in rows["plugins_for_tests:OomKilledSolver"]["error"]
    assert rows["plugins_for_tests:HangingSolver"]["status"] == "timeout"
    assert "15 s limit" in rows["plugins_for_tests:HangingSolver"]["error"]
    assert "solver exploded" in rows["plugins_for_tests:CrashingSolver"]["error"]
    for row in rows.values():
        assert row["problem"] == "nsb" and row["run_id"]
    assert len(stored(out)) == len(FAULTS) + 3  # logic + fixed (modes A and B)


def test_the_other_rows_of_a_faulty_suite_are_those_of_a_run_in_process(fault_run):
    out, _, rows = fault_run
    expected, _ = run_case(Case("nsb_encounter", "logic", {}, "open_loop"))
    for col in ("cost", "switches", "max_violation", "min_distance"):
        assert rows["logic"][col] == pytest.approx(expected[col], rel=1e-12)
    traj = pd.read_parquet(out / "trajectories" / f"{rows['logic']['run_id']}.parquet")
    assert len(traj) == 21  # N = 20 intervals, one row per node
    assert not (out / "trajectories" / f"{rows['plugins_for_tests:AbortingSolver']['run_id']}.parquet").exists()


def test_the_suite_log_holds_every_run_and_the_crashed_workers_output(fault_run):
    out, _, _ = fault_run
    log = (out / "selection.log").read_text()  # chosen by --scenario / --solver: no suite name
    assert log.count("] nsb_encounter ") == len(FAULTS) + 3
    assert "Fatal Python error: Aborted" in log and "timeout" in log


# ----------------------------------------------------------------- kill -9 and --resume


def _wait_for_rows(directory: Path, n: int, proc: subprocess.Popen, limit_s: float = 120, mid_run=None) -> int:
    """Wait until ``directory`` holds ``n`` rows and, when given, ``mid_run()`` says a run is in flight."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the run finished before it could be killed"
        try:
            found = len(stored(directory))
        except Exception:  # noqa: BLE001 - not written yet
            found = 0
        if found >= n and (mid_run is None or mid_run()):
            return found
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} rows after {limit_s} s")


def test_a_run_killed_with_sigkill_resumes_with_every_run_exactly_once(tmp_path):
    out, tmp = tmp_path / "killed", tmp_path / "tmp"
    tmp.mkdir()
    exe = Path(sys.executable).with_name("miocp-bench")
    env = {**os.environ, "PYTHONPATH": str(TESTS), "TMPDIR": str(tmp)}
    args = [
        "run",
        *SMALL,
        "--solver",
        "plugins_for_tests:SleepySolver[seconds=0.4]",
        "--repetitions",
        "8",
        "--out",
        str(out),
        "--no-report",
        "--quiet",
    ]
    proc = subprocess.Popen([str(exe), *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # kill inside a run (its exchange folder exists), not in the gap between storing a row and the next start
    _wait_for_rows(out, 3, proc, mid_run=lambda: any(tmp.glob(f"miocp-run-{proc.pid}-*")))
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _assert_gone(proc.pid)  # the fork server and the run it had forked die with the suite process
    before = check_folder(out)  # intact after the kill
    assert 3 <= len(before) < 8
    assert len(list(tmp.glob(f"miocp-run-{proc.pid}-*"))) == 1  # the killed run's exchange folder is left over
    with pytest.MonkeyPatch.context() as m:
        m.setenv("TMPDIR", str(tmp))
        resumed = run_cli("run", "--resume", str(out), "--json", "--no-report")
    assert not list(tmp.glob("miocp-run-*")), list(tmp.rglob("*"))  # the dead run's swept, the new ones removed
    assert resumed.returncode == 0, resumed.stderr
    new = json_rows(resumed)
    assert len(new) == 8 - len(before)  # only the missing runs ran
    after = check_folder(out)
    assert sorted(after["seed"]) == list(range(8))
    assert after["run_id"].is_unique and (after["status"] == "ok").all()
    kept = after.set_index("run_id").loc[before["run_id"], "started_at"]
    assert list(kept) == list(before["started_at"])  # rows stored before the kill are untouched
    assert len(list((out / "trajectories").glob("*.parquet"))) == 8
    assert not list(out.glob(".*.tmp"))
    again = run_cli("run", "--resume", str(out), "--json", "--no-report")
    assert again.returncode == 0 and json_rows(again) == []  # nothing left to do
    meta = json.loads((out / "metadata.json").read_text())
    assert [inv["skipped_as_done"] for inv in meta["invocations"]] == [0, len(before), 8]


def _damage_and_resume(out: Path, damage) -> subprocess.CompletedProcess:
    damage(out)
    snapshot = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    proc = run_cli("run", "--resume", str(out), "--no-report")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == snapshot  # nothing written or dropped
    return proc


@pytest.fixture
def small_folder(tmp_path_factory, request):
    template = request.getfixturevalue("_small_template")
    out = tmp_path_factory.mktemp("damaged")
    for path in template.rglob("*"):
        if path.is_file():
            target = out / path.relative_to(template)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(path.read_bytes())
    return out


@pytest.fixture(scope="module")
def _small_template(tmp_path_factory):
    out = tmp_path_factory.mktemp("template")
    proc = run_cli("run", *SMALL, "--solver", "logic", "--solver", "fixed", "--out", str(out), "--no-report", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return out


def test_resume_detects_a_truncated_results_file_and_changes_nothing(small_folder):
    def truncate(out):
        data = (out / "results.parquet").read_bytes()
        (out / "results.parquet").write_bytes(data[: len(data) // 2])

    proc = _damage_and_resume(small_folder, truncate)
    assert "corrupted results folder" in proc.stderr and "results.parquet: unreadable" in proc.stderr


def test_resume_detects_a_row_with_unknown_columns(small_folder):
    def add_column(out):
        rows = pd.read_parquet(out / "results.parquet")
        rows["mystery"] = 1.0
        rows.to_parquet(out / "results.parquet", index=False)

    proc = _damage_and_resume(small_folder, add_column)
    assert "unknown columns ['mystery']" in proc.stderr


def test_resume_detects_a_truncated_trajectory(small_folder):
    def truncate(out):
        path = next((out / "trajectories").glob("*.parquet"))
        path.write_bytes(path.read_bytes()[:100])

    proc = _damage_and_resume(small_folder, truncate)
    assert "unreadable trajectory" in proc.stderr


def test_resume_detects_duplicate_runs(small_folder):
    def duplicate(out):
        rows = pd.read_parquet(out / "results.parquet")
        pd.concat([rows, rows.iloc[:1]]).to_parquet(out / "results.parquet", index=False)

    proc = _damage_and_resume(small_folder, duplicate)
    assert "stored more than once" in proc.stderr


def test_a_csv_one_row_short_after_a_kill_is_rewritten_from_the_parquet(small_folder):
    rows = pd.read_parquet(small_folder / "results.parquet")
    rows.iloc[:-1].to_csv(small_folder / "results.csv", index=False)  # killed between the two writes
    proc = run_cli("run", "--resume", str(small_folder), "--no-report", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert len(pd.read_csv(small_folder / "results.csv")) == len(rows)


# ----------------------------------------------------------------- parallel and distributed

MATRIX = [*SMALL, "--solver", "sur", "--solver", "logic", "--solver", "fixed", "--no-report", "--quiet", "--json"]


@pytest.fixture(scope="module")
def serial_rows(tmp_path_factory):
    proc = run_cli("run", *MATRIX, "--out", str(tmp_path_factory.mktemp("serial")))
    assert proc.returncode == 0, proc.stderr
    return pd.DataFrame(json_rows(proc)).set_index("run_id").sort_index()


def _same_rows(rows: pd.DataFrame, serial: pd.DataFrame) -> None:
    assert list(rows.index) == list(serial.index)
    pd.testing.assert_frame_equal(rows[COMPARED], serial[COMPARED], rtol=1e-9)


def test_jobs_2_gives_the_serial_rows(tmp_path, serial_rows):
    proc = run_cli("run", *MATRIX, "--jobs", "2", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    _same_rows(pd.DataFrame(json_rows(proc)).set_index("run_id").sort_index(), serial_rows)
    assert json.loads((tmp_path / "metadata.json").read_text())["jobs"] == 2


def test_a_two_worker_dask_local_cluster_gives_the_serial_rows(tmp_path, serial_rows):
    pytest.importorskip("distributed")
    proc = run_cli("run", *MATRIX, "--scheduler", "local", "--jobs", "2", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    _same_rows(pd.DataFrame(json_rows(proc)).set_index("run_id").sort_index(), serial_rows)
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["scheduler"] == "local" and meta["jobs"] == 2
    resume = run_cli("run", "--resume", str(tmp_path), "--scheduler", "local", "--jobs", "2", "--no-report")
    assert resume.returncode == 0, resume.stderr  # nothing left to run; a quiet shutdown of the cluster
    assert "Traceback" not in resume.stderr and "CommClosedError" not in resume.stderr, resume.stderr


def test_an_existing_dask_cluster_by_address_gives_the_serial_rows(tmp_path, serial_rows):
    distributed = pytest.importorskip("distributed")
    import logging

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
    ) as cluster:
        proc = run_cli("run", *MATRIX, "--scheduler", cluster.scheduler_address, "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    _same_rows(pd.DataFrame(json_rows(proc)).set_index("run_id").sort_index(), serial_rows)
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["scheduler"].startswith("tcp://")
    assert meta["jobs"] is None  # the client does not know how many runs shared a worker machine
    page = reports.render(tmp_path).read_text(encoding="utf-8")
    assert "runs on the Dask cluster at tcp://" in page and "shared the machine" not in page


def test_a_dask_scheduler_that_is_not_there_is_a_usage_error(tmp_path):
    pytest.importorskip("distributed")
    proc = run_cli("run", *MATRIX, "--scheduler", "ftp://nowhere", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "expected tcp://HOST:PORT or local" in proc.stderr
    proc = run_cli("run", *MATRIX, "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "cannot start or reach the Dask cluster" in proc.stderr
    assert proc.stderr.count("\n") == 1
    assert not (tmp_path / "x").exists()  # nothing written before the cluster answered


# ----------------------------------------------------------------- suites from TOML

USER_SUITE = """
description = "two matrices, options as a table, two repetitions"
repetitions = 2

[[matrix]]
scenarios = ["nsb_encounter"]
solvers = ["logic", { name = "fixed", options = { mode = "A" } }]
mode = "open_loop"

[[matrix]]
problems = ["lotka_volterra"]
solvers = ["fixed[mode=fishing]"]
mode = "open_loop"
"""


def test_a_user_suite_file_runs_its_whole_matrix(tmp_path):
    config = tmp_path / "my_suite.toml"
    config.write_text(USER_SUITE)
    proc = run_cli("run", "--config", str(config), "--out", str(tmp_path / "out"), "--json", "--no-report")
    assert proc.returncode == 0, proc.stderr
    rows = pd.DataFrame(json_rows(proc))
    got = sorted(zip(rows["scenario"], rows["solver"], rows["options"], rows["seed"]))
    assert got == sorted(
        [("nsb_encounter", "logic", "{}", s) for s in (0, 1)]
        + [("nsb_encounter", "fixed", '{"mode": "A"}', s) for s in (0, 1)]
        + [("lotka_volterra", "fixed", '{"mode": "fishing"}', s) for s in (0, 1)]
    )
    assert (rows["status"] == "ok").all()
    # repetitions of a deterministic case give the same result
    assert rows.groupby(["scenario", "solver", "options"])["cost"].nunique().eq(1).all()
    assert (tmp_path / "out" / "my_suite.log").exists()
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["suite"] == "my_suite" and len(plan["cases"]) == 6


def test_cli_selection_overrides_the_suite(tmp_path):
    proc = run_cli(
        "run",
        "--problem",
        "lotka_volterra",
        "--solver",
        "fixed",
        "--mode",
        "open_loop",
        "--out",
        str(tmp_path),
        "--json",
        "--no-report",
        "--quiet",
    )
    assert proc.returncode == 0, proc.stderr
    rows = json_rows(proc)
    assert {(r["scenario"], r["solver"]) for r in rows} == {("lotka_volterra", "fixed")} and len(rows) == 2
    assert proc.stderr == ""  # --quiet


def test_progress_lines_say_runs_done_failures_and_eta(_small_template, tmp_path):
    proc = run_cli(
        "run",
        *SMALL,
        "--solver",
        "logic",
        "--solver",
        "plugins_for_tests:CrashingSolver",
        "--out",
        str(tmp_path),
        "--no-report",
    )
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("[")]
    assert [ln.split("]")[0] for ln in lines] == ["[1/2", "[2/2"]
    assert "1 failed so far" in lines[-1] and "ETA" in lines[-1]


def test_builtin_suites_are_declared_in_toml_and_load():
    from benchmark.planning.suite import builtin_suite, builtin_suites

    assert {"paper", "mixed-integer"} <= set(builtin_suites())
    paper = builtin_suite("paper")
    assert paper.matrices[0].scenario_names == ("nsb_static", "nsb_dynamic")
    assert [s.label for s in paper.matrices[0].solvers] == ["sur", "logic"] and paper.matrices[0].mode == "closed_loop"


def test_results_columns_are_the_contract_plus_run_id(fault_run):
    out, _, _ = fault_run
    assert list(stored(out).columns) == RESULT_COLUMNS + ["run_id"]


# ----------------------------------------------------------------- the fork server


def started_for(pid: int) -> list[int]:
    """Live processes started for the suite process ``pid``: the fork server and the runs it forked
    carry ``MIOCP_BENCH_PARENT_PID=pid`` in their environment (a zombie shows none)."""
    marker = f"MIOCP_BENCH_PARENT_PID={pid}".encode()
    found = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        try:
            if marker in environ.read_bytes().split(b"\0"):
                found.append(int(environ.parent.name))
        except OSError:
            pass  # gone meanwhile, or not ours
    return found


def _assert_gone(pid: int, limit_s: float = 10) -> None:
    deadline = time.monotonic() + limit_s
    while started_for(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not started_for(pid), f"processes of suite process {pid} left behind: {started_for(pid)}"


needs_proc = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="finds processes through /proc")


@pytest.fixture
def spawned(monkeypatch) -> list[int]:
    """The pids of the runs the fork server forked during the test."""
    pids: list[int] = []
    spawn = ForkServer.spawn

    def spy(self, *args, **kwargs):
        run = spawn(self, *args, **kwargs)
        pids.append(run.pid)
        return run

    monkeypatch.setattr(ForkServer, "spawn", spy)
    return pids


def _run(cases: list[Case], jobs: int = 1, timeout_s: float | None = None) -> tuple[dict, list[str]]:
    notices: list[str] = []
    results = LocalExecutor(jobs).run(cases, timeout_s, on_notice=lambda case, line: notices.append(line))
    return {r.case.solver: r for r in results}, notices


@needs_proc
def test_forked_runs_crash_and_time_out_alone_and_leave_nothing_behind(spawned):
    faults = [f for f in FAULTS if "OomKilled" not in f]  # SIGKILL: as a timeout's kill, covered by the CLI test
    cases = [Case("nsb_encounter", s, {}, "open_loop") for s in ["logic", *faults, "plugins_for_tests:NoticeSolver"]]
    results, notices = _run(cases, jobs=2, timeout_s=5)
    assert len(spawned) == len(cases)  # every run forked from the server, none in a fresh interpreter
    rows = {solver: r.row for solver, r in results.items()}
    abort = rows["plugins_for_tests:AbortingSolver"]
    assert abort["status"] == "error" and "SIGABRT" in abort["error"]
    assert "about to abort" in abort["error"]  # the run's stdout
    assert "Fatal Python error: Aborted" in abort["error"]  # its stderr (faulthandler)
    assert "about to abort" in results["plugins_for_tests:AbortingSolver"].output  # the whole output, for the log
    assert "SIGSEGV" in rows["plugins_for_tests:SegfaultingSolver"]["error"]
    assert rows["plugins_for_tests:HangingSolver"]["status"] == "timeout"
    assert "solver exploded" in rows["plugins_for_tests:CrashingSolver"]["error"]
    assert rows["logic"]["status"] == rows["plugins_for_tests:NoticeSolver"]["status"] == "ok"
    expected, _ = run_case(cases[0])
    assert rows["logic"]["cost"] == pytest.approx(expected["cost"], rel=1e-12)
    assert results["logic"].trajectory is not None and len(results["logic"].trajectory) == 21
    assert "pretending to compile the NLP functions to C (about 1 s)" in notices  # notices reach the suite
    assert not started_for(os.getpid())  # the fork server and every run are gone


SPAWNING_PLUGIN = """
import subprocess, sys, time
from dataclasses import dataclass
from pathlib import Path

from plugins_for_tests import _Fault
from solvers.base import Solver


@dataclass(frozen=True)
class Options:
    pid_file: str = ""


class SpawningSolver(Solver):
    \"\"\"Starts a process of its own, says its pid, then hangs.\"\"\"

    name = "spawning"
    Options = Options

    def compile(self, problem):
        def spawn_and_hang():
            child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
            Path(self.options.pid_file).write_text(str(child.pid))
            while True:
                time.sleep(1)

        return _Fault(problem, spawn_and_hang)
"""


def _dead(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] == "Z"
    except OSError:
        return True


@needs_proc
def test_a_timeout_kills_the_forked_run_and_what_it_started(tmp_path, monkeypatch, spawned):
    (tmp_path / "spawning_plugin.py").write_text(SPAWNING_PLUGIN)
    monkeypatch.chdir(tmp_path)  # a module:Class from the working folder, as a user's plugin
    pid_file = tmp_path / "grandchild.pid"
    case = Case("nsb_encounter", "spawning_plugin:SpawningSolver", {"pid_file": str(pid_file)}, "open_loop")
    results, _ = _run([case], timeout_s=4)
    assert len(spawned) == 1
    assert results[case.solver].row["status"] == "timeout", results[case.solver].row
    grandchild = int(pid_file.read_text())
    deadline = time.monotonic() + 10
    while not _dead(grandchild) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _dead(grandchild)  # killed with the run's process group
    assert not started_for(os.getpid())


@needs_proc
def test_an_interrupted_suite_kills_the_forked_runs_and_the_server(spawned):
    cases = [Case("nsb_encounter", s, {}, "open_loop") for s in ("logic", "plugins_for_tests:HangingSolver")]
    results = LocalExecutor(1).run(cases)
    first = next(results)
    assert first.case.solver == "logic" and first.row["status"] == "ok"
    deadline = time.monotonic() + 30
    while len(spawned) < 2 and time.monotonic() < deadline:  # the next run starts while this one is stored
        time.sleep(0.05)
    assert len(spawned) == 2 and not _dead(spawned[1])
    start = time.monotonic()
    results.close()  # as on Ctrl-C, or an error while a row is stored
    assert time.monotonic() - start < 10
    assert _dead(spawned[1]) and not started_for(os.getpid())


@needs_proc
def test_a_fork_server_that_dies_loses_the_run_in_flight_and_the_rest_run_in_fresh_interpreters(spawned):
    cases = [
        Case("nsb_encounter", "plugins_for_tests:HangingSolver", {}, "open_loop"),
        Case("nsb_encounter", "logic", {}, "open_loop"),
    ]
    with ThreadPoolExecutor(1) as pool:
        results = pool.submit(list, LocalExecutor(1).run(cases, timeout_s=60))
        deadline = time.monotonic() + 30
        while not spawned and time.monotonic() < deadline:
            time.sleep(0.05)
        server = [pid for pid in started_for(os.getpid()) if pid not in spawned]
        assert len(server) == 1
        os.kill(server[0], signal.SIGKILL)  # e.g. chosen by the out-of-memory killer
        rows = {r.case.solver: r.row for r in results.result(timeout=60)}
    hanging = rows["plugins_for_tests:HangingSolver"]
    assert hanging["status"] == "error" and "fork server" in hanging["error"] and "lost" in hanging["error"]
    assert rows["logic"]["status"] == "ok" and len(spawned) == 1  # run by a fresh interpreter
    assert not started_for(os.getpid())


THREADED_PLUGIN = """
import threading, time

from plugins_for_tests import SleepySolver

threading.Thread(target=time.sleep, args=(600,), daemon=True).start()  # a thread at import time


class ThreadedSolver(SleepySolver):
    name = "threaded"
"""


def test_where_no_fork_server_can_run_each_run_starts_a_fresh_interpreter(tmp_path, monkeypatch, spawned):
    (tmp_path / "threaded_plugin.py").write_text(THREADED_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))  # installed, as far as the server knows: it imports it
    case = Case("nsb_encounter", "threaded_plugin:ThreadedSolver", {"seconds": 0.0}, "open_loop")
    results, notices = _run([case])
    assert results[case.solver].row["status"] == "ok" and not spawned
    assert len(notices) == 1 and "no fork server" in notices[0] and "threads" in notices[0], notices
