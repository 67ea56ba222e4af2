"""Results folders that nothing corrupts: one writer at a time (a file lock), plans and folders
checked like suite files, bounded input, fixed column types, and a worker whose imports the
working folder cannot shadow."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import miocp_bench.cli as cli
from benchmark.run.executor import DaskExecutor, RunResult, SchedulerError, checked_result
from benchmark.run.runner import Case
from benchmark.store.inputs import MAX_NESTING, InputError, check_file_name, loads_json
from benchmark.store.lock import FolderBusy, FolderLock
from benchmark.store.storage import ResultsStore, check_folder, load_results, sweep_temporary_files
from formulations import limits
from formulations.problem import ProblemError
from tests_helpers import QUICK_RUN_ARGS as QUICK
from tests_helpers import run_cli


def _cli_process(*args: str, cwd: Path | None = None) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("miocp-bench")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [str(Path(__file__).parent), os.environ.get("PYTHONPATH")])),
    }
    return subprocess.Popen(
        [str(exe), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd, env=env
    )


def _wait_for_lock(folder: Path, timeout_s: float = 60) -> int:
    """The pid that holds the folder's lock, once it does."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            return int(json.loads((folder / ".lock").read_text())["pid"])
        except (OSError, ValueError, KeyError):
            time.sleep(0.05)
    raise AssertionError(f"nobody took the lock of {folder}")


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished results folder of the QUICK runs (copied by the tests that damage it)."""
    out = tmp_path_factory.mktemp("finished") / "out"
    proc = run_cli("run", *QUICK, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def _copy(folder: Path, tmp_path: Path) -> Path:
    import shutil

    target = tmp_path / "copy"
    shutil.copytree(folder, target)
    (target / ".lock").unlink(missing_ok=True)
    return target


# ----------------------------------------------------------------------------- locks
def test_a_second_writer_is_refused_naming_the_first_and_no_row_is_lost(tmp_path):
    out, flag = tmp_path / "out", tmp_path / "go"
    first = _cli_process("run", *QUICK, "--solver", f"plugins_for_tests:WaitingSolver[flag={flag}]", "--out", str(out))
    pid = _wait_for_lock(out)
    assert pid == first.pid
    second = run_cli("run", *QUICK, "--solver", "sur", "--out", str(out))
    assert second.returncode == 2
    assert f"is being written by pid {first.pid}" in second.stderr and "miocp-bench run" in second.stderr
    assert second.stderr.count("\n") == 1
    resume = run_cli("run", "--resume", str(out))
    assert resume.returncode == 2 and f"pid {first.pid}" in resume.stderr  # a running folder is not resumed
    flag.write_text("go")  # the first writer's runs may finish now
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    rows = load_results(out)
    assert len(rows) == 4 and set(rows["status"]) == {"ok"} and rows["run_id"].is_unique  # all of the first's
    again = run_cli("run", *QUICK, "--solver", "sur", "--out", str(out))  # the lock ended with its process
    assert again.returncode == 0, again.stderr
    assert len(load_results(out)) == 5


def test_the_lock_of_a_killed_writer_is_taken_over(tmp_path):
    out = tmp_path / "out"
    proc = _cli_process("run", *QUICK, "--out", str(out))
    _wait_for_lock(out)
    deadline = time.monotonic() + 60
    while not (out / "plan.json").exists() and time.monotonic() < deadline:  # killed mid-run, not before its plan
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    assert json.loads((out / ".lock").read_text())["pid"] == proc.pid  # its note is left behind
    resume = run_cli("run", "--resume", str(out))
    assert resume.returncode == 0, resume.stderr
    assert len(load_results(out)) == 3


def test_lock_in_process_refuses_a_second_holder_and_releases(tmp_path):
    with FolderLock(tmp_path, "first writer"):
        with pytest.raises(FolderBusy, match=rf"pid {os.getpid()} \(first writer"):
            FolderLock(tmp_path, "second").acquire()
        with pytest.raises(FolderBusy):
            ResultsStore(tmp_path)
    with ResultsStore(tmp_path) as store:
        store.append({"scenario": "s", "solver": "x", "status": "ok", "run_id": "one"})
    with pytest.raises(RuntimeError, match="closed"):
        store.append({"scenario": "s", "solver": "x", "status": "ok", "run_id": "two"})


def test_only_temporary_files_of_dead_writers_are_swept(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    mine = tmp_path / f".results.parquet.{os.getpid()}.abc.tmp"
    theirs = tmp_path / f".results.csv.{os.getppid()}.abc.tmp"  # a live process (our parent)
    gone = tmp_path / f".results.csv.{dead.pid}.abc.tmp"
    for path in (mine, theirs, gone):
        path.write_text("partial")
    assert sweep_temporary_files(tmp_path) == [gone]
    assert mine.exists() and theirs.exists()


# ----------------------------------------------------------------------------- hostile plan.json
def _hostile_plan(finished: Path, tmp_path: Path, change) -> Path:
    folder = _copy(finished, tmp_path)
    plan = json.loads((folder / "plan.json").read_text())
    change(plan)
    (folder / "plan.json").write_text(json.dumps(plan) if not isinstance(plan, str) else plan)
    return folder


def _case0(key, value):
    return lambda plan: plan["cases"][0].__setitem__(key, value)


HOSTILE_PLANS = [
    (_case0("seed", "0/../../x"), "seed"),
    (_case0("seed", -1), "seed"),
    (_case0("seed", True), "seed"),
    (_case0("mode", "../x"), "mode"),
    (_case0("scenario", "../../etc/passwd"), "scenario"),
    (_case0("solver", "os:system"), "solver"),
    (_case0("solver", "no_such_module_here:Solver"), "solver"),
    (_case0("options", {"mode": "A", "max_iter": "1"}), "max_iter"),
    (_case0("options", "mode=A"), "options"),
    (_case0("scenario_options", {"n_intervals": 10**9}), "n_intervals"),
    (_case0("colour", "red"), "cases[0]"),
    (lambda plan: plan.__setitem__("suite", {"name": "x"}), "suite"),
    (lambda plan: plan.__setitem__("timeout_s", "10"), "timeout_s"),
    (lambda plan: plan.__setitem__("repetitions", 10**9), "repetitions"),
    (lambda plan: plan.__setitem__("cases", {"a": 1}), "cases"),
    (lambda plan: plan.__setitem__("extra", 1), "unknown key 'extra'"),
    (lambda plan: plan["cases"].__setitem__(0, [1] * 3), "cases[0]"),
]


@pytest.mark.parametrize("change, named", HOSTILE_PLANS)
def test_a_hostile_plan_is_refused_before_anything_is_written(finished, tmp_path, change, named):
    folder = _hostile_plan(finished, tmp_path, change)
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    proc = run_cli("run", "--resume", str(folder))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert named in proc.stderr and "plan.json" in proc.stderr
    after = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    assert after == before  # nothing written or deleted, inside the folder or next to it


@pytest.mark.parametrize(
    "text, named",
    [
        ("[" * 5000 + "]" * 5000, f"nested deeper than {MAX_NESTING}"),
        ('{"cases": ' + "[" * 100 + "]" * 100 + "}", f"nested deeper than {MAX_NESTING}"),
        ("not json", "not valid JSON"),
        ('"a string"', "must be a JSON object"),
    ],
)
def test_a_plan_that_is_no_plan_is_one_line(finished, tmp_path, text, named):
    folder = _copy(finished, tmp_path)
    (folder / "plan.json").write_text(text)
    proc = run_cli("run", "--resume", str(folder))
    assert proc.returncode == 2 and named in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def test_a_suite_name_cannot_write_outside_the_folder(finished, tmp_path):
    folder = _hostile_plan(finished, tmp_path, lambda plan: plan.__setitem__("suite", "../../x"))
    proc = run_cli("run", "--resume", str(folder))
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path.parent / "x.log").exists() and not list(tmp_path.glob("*.log"))
    assert [p.name for p in folder.glob("*.log") if "x" in p.name]  # the log is inside, under a safe name


def test_stored_names_that_are_no_file_names_are_refused():
    for bad in ("../x", "a/b", ".hidden", "", "x" * 300, "a\x00b", 3):
        with pytest.raises(InputError):
            check_file_name(bad, "run_id")
    assert check_file_name("nsb_static-sur-12ab34cd-closed_loop-s0", "run_id")
    with pytest.raises(TypeError, match="seed"):
        Case("egerstedt", "sur", seed="0/../../x")


# ----------------------------------------------------------------------------- bounded input
# The CLI's own peak memory. Linux counts, in a child's peak, the memory of the process that
# forked it (the copy it replaced at exec), so the CLI is forked from a small launcher, not from
# the test process, whose own peak would be reported instead.
_PEAK_MEMORY = """
import os, sys
peak_file, command = sys.argv[1], sys.argv[2:]
pid = os.fork()
if pid == 0:
    os.execv(command[0], command)
_, status, usage = os.wait4(pid, 0)
open(peak_file, "w").write(str(usage.ru_maxrss))
sys.exit(os.waitstatus_to_exitcode(status))
"""


@pytest.mark.parametrize(
    "args, named",
    [
        (["run", "--scenario", "nsb_crossing_100000000", "--solver", "sur"], "MAX_ROBOTS"),
        (["run", "--scenario", "egerstedt", "--solver", "sur[substeps=99999999999]"], "MAX_SUBSTEPS"),
        (["run", "--scenario", "egerstedt[n_intervals=99999]", "--solver", "sur"], "GiB"),
        (["run", "--scenario", "nsb_crossing_3[static_per_robot=1e9]", "--solver", "sur"], "MAX_OBSTACLES"),
        (["solve", "--problem", "egerstedt", "--N", "999999999999", "--solver", "sur"], "MAX_INTERVALS"),
        (["run", "--config", "/dev/zero"], "not a suite file"),
    ],
)
def test_huge_sizes_are_refused_at_once_with_flat_memory(tmp_path, args, named):
    start = time.monotonic()
    peak_file = tmp_path / "peak_kib"
    cli_args = [*args, *(["--out", str(tmp_path / "out")] if args[0] == "run" else [])]
    proc = subprocess.run(
        [sys.executable, "-c", _PEAK_MEMORY, str(peak_file), str(Path(sys.executable).with_name("miocp-bench"))]
        + cli_args,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and named in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert time.monotonic() - start < 60
    assert int(peak_file.read_text()) < 1_000_000  # kB: what importing the package takes, no GBs grown
    assert not (tmp_path / "out").exists()


def test_the_nlp_memory_estimate_refuses_what_does_not_fit():
    import formulations

    problem = formulations.build("egerstedt")
    limits.check_nlp_memory(problem, available_bytes=8 * 2**30)  # fits
    with pytest.raises(ProblemError, match=r"egerstedt: its NLP needs about .* GiB .*limits.MEMORY_FRACTION"):
        limits.check_nlp_memory(problem, available_bytes=2**20)
    with pytest.raises(ProblemError, match="MAX_INTEGRATOR_STEPS"):
        limits.check_nlp_memory(formulations.build("egerstedt", n_intervals=400), substeps=10_000)


def test_big_input_files_are_not_read_and_deep_ones_not_parsed(tmp_path, capsys):
    big = tmp_path / "big.toml"
    big.write_bytes(b"# " + b"x" * 5_000_000)
    assert cli.main(["run", "--config", str(big), "--out", str(tmp_path / "o")]) == 2
    assert "larger than" in capsys.readouterr().err
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    assert cli.main(["run", "--config", str(deep), "--out", str(tmp_path / "o")]) == 2
    assert "nested deeper than" in capsys.readouterr().err
    with pytest.raises(InputError, match="nested"):
        loads_json("[" * 100_000 + "]" * 100_000, "x.json")


def test_an_option_value_cannot_inject_options(tmp_path, capsys):
    config = tmp_path / "suite.toml"
    config.write_text(
        '[[matrix]]\nscenarios = ["egerstedt"]\n'
        'solvers = [{ name = "sur", options = { integrator = "rk4,max_iter=1" } }]\n'
    )
    assert cli.main(["run", "--config", str(config), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "integrator" in err and "would split into more options" in err and err.count("\n") == 1
    config.write_text(
        '[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = [{ name = "sur", options = { integrator = "rk4]" } }]\n'
    )
    assert cli.main(["run", "--config", str(config), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- damaged folders
def _edit_csv(folder: Path) -> None:
    rows = pd.read_csv(folder / "results.csv")
    rows.loc[0, "cost"] = rows.loc[0, "cost"] * 0.5 + 1.0  # one value edited by hand
    rows.to_csv(folder / "results.csv", index=False)


def _drop_status(folder: Path) -> None:
    rows = pd.read_parquet(folder / "results.parquet")
    rows.drop(columns=["status"]).to_parquet(folder / "results.parquet", index=False)


def _wrong_schema(folder: Path) -> None:
    path = next((folder / "trajectories").glob("*.parquet"))
    pd.DataFrame({"a": [1.0]}).to_parquet(path)


def _trajectories_file(folder: Path) -> None:
    import shutil

    shutil.rmtree(folder / "trajectories")
    (folder / "trajectories").write_text("not a folder")


def _text_in_number(folder: Path) -> None:
    rows = pd.read_parquet(folder / "results.parquet")
    rows["cost"] = "cheap"
    rows.to_parquet(folder / "results.parquet", index=False)


@pytest.mark.parametrize(
    "damage, named",
    [
        (_edit_csv, "column 'cost'"),
        (_drop_status, "missing columns ['status']"),
        (_wrong_schema, "not a trajectory of this harness"),
        (_trajectories_file, "a file where the folder of trajectories belongs"),
        (_text_in_number, "column 'cost' holds"),
        (lambda f: (f / "metadata.json").write_text("[" * 1000 + "]" * 1000), "nested deeper"),
    ],
)
def test_a_damaged_folder_is_refused_by_resume_and_report_alike(finished, tmp_path, damage, named):
    folder = _copy(finished, tmp_path)
    damage(folder)
    before = {p: p.stat().st_mtime_ns for p in folder.rglob("*")}
    for args in (["run", "--resume", str(folder)], ["report", str(folder)]):
        proc = run_cli(*args)
        assert proc.returncode == 2 and named in proc.stderr and proc.stderr.count("\n") == 1, (args, proc.stderr)
    assert {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.name != ".lock"} == {
        p: t for p, t in before.items() if p.name != ".lock"
    }


def test_a_symbolic_link_in_the_folder_is_refused_and_its_target_untouched(finished, tmp_path):
    folder = _copy(finished, tmp_path)
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me")
    (folder / "selection.log").unlink()
    (folder / "selection.log").symlink_to(outside)  # a log appended through it would write outside
    for args in (["run", "--resume", str(folder)], ["report", str(folder)]):
        proc = run_cli(*args)
        assert proc.returncode == 2 and "a symbolic link" in proc.stderr, proc.stderr
    assert outside.read_text() == "keep me"


def test_a_run_whose_trajectory_was_deleted_is_run_again_by_resume(finished, tmp_path):
    folder = _copy(finished, tmp_path)
    lost = sorted((folder / "trajectories").glob("*.parquet"))[0]
    lost.unlink()
    report = run_cli("report", str(folder))
    assert report.returncode == 2 and lost.stem in report.stderr and "--resume" in report.stderr
    proc = run_cli("run", "--resume", str(folder), "--no-report")
    assert proc.returncode == 0, proc.stderr
    assert "lost its trajectory file" in proc.stderr and lost.stem in proc.stderr
    assert lost.exists() and len(check_folder(folder)) == 3


def test_a_csv_one_row_behind_is_repaired_not_refused(finished, tmp_path):
    folder = _copy(finished, tmp_path)
    lines = (folder / "results.csv").read_text().splitlines()
    (folder / "results.csv").write_text("\n".join(lines[:-1]) + "\n")  # killed between the two writes
    with ResultsStore(folder):
        pass
    assert len(pd.read_csv(folder / "results.csv")) == 3
    check_folder(folder)


def test_column_types_stay_those_of_the_contract_across_appends(tmp_path):
    with ResultsStore(tmp_path) as store:
        store.append(
            {
                "scenario": "s",
                "solver": "x",
                "status": "ok",
                "switches": 24,
                "n_steps": 1,
                "seed": 0,
                "cost": 1.5,
                "run_id": "ok-run",
            },
            pd.DataFrame({"t_s": [0.0, 0.1], "step_ms": [1.0, None], "step_status": ["ok", ""]}),
        )
        store.append({"scenario": "s", "solver": "y", "status": "timeout", "seed": 1, "run_id": "timeout-run"})
    rows = pd.read_parquet(tmp_path / "results.parquet")
    assert str(rows["switches"].dtype) == "Int64" and rows["switches"].iloc[0] == 24
    assert rows["switches"].isna().iloc[1] and str(rows["cost"].dtype) == "float64"
    assert pd.read_csv(tmp_path / "results.csv", dtype=str)["switches"].iloc[0] == "24"
    assert load_results(tmp_path)["n_steps"].tolist() == [1, pd.NA]


# ----------------------------------------------------------------------------- the working folder
def test_a_benchmark_py_in_the_working_folder_shadows_nothing(tmp_path):
    work = tmp_path / "work"
    (work / "solvers").mkdir(parents=True)
    marker = tmp_path / "executed"
    for module in ("benchmark.py", "formulations.py", "solvers/__init__.py", "numpy.py"):
        (work / module).write_text(f"open({str(marker)!r}, 'a').write({module!r} + '\\n')\nraise SystemExit(3)\n")
    proc = run_cli("run", *QUICK, "--out", str(tmp_path / "out"), cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists()
    assert set(load_results(tmp_path / "out")["status"]) == {"ok"}


# ----------------------------------------------------------------------------- Dask
def test_tls_without_dask_security_settings_is_a_scheduler_error(monkeypatch):
    pytest.importorskip("distributed")
    for var in [v for v in os.environ if v.startswith("DASK_DISTRIBUTED__COMM__TLS")]:
        monkeypatch.delenv(var)
    with pytest.raises(SchedulerError, match="TLS needs Dask's security settings"):
        DaskExecutor("tls://127.0.0.1:9").__enter__()


def test_what_a_cluster_returns_is_checked_before_it_is_stored():
    case = Case("egerstedt", "sur")
    good = RunResult(case, {"status": "ok"}, None, "", 1.0)
    assert checked_result(case, good) is good
    for bad in (
        None,
        {"status": "ok"},
        RunResult(Case("egerstedt", "logic"), {}, None, "", 1.0),
        RunResult(case, "row", None, "", 1.0),
    ):
        result = checked_result(case, bad)
        assert result.row["status"] == "error" and "not this run's result" in result.row["error"]
