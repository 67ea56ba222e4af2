"""The command line: listing, bad input (exit 2, one line, no traceback), output options."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from benchmark.store.storage import RESULT_COLUMNS, load_results
from tests_helpers import assert_usage_error, run_cli


def test_list_shows_scenarios_and_solvers():
    proc = run_cli("list")
    assert proc.returncode == 0, proc.stderr
    for name in ("nsb_static", "nsb_dynamic", "sur", "logic", "fixed"):
        assert name in proc.stdout


@pytest.mark.parametrize(
    "args, words",
    [
        (["run", "--solver", "nope"], ["unknown solver 'nope'", "sur"]),
        (["run", "--scenario", "nope"], ["unknown scenario 'nope'", "nsb_static"]),
        (["run", "--solver", "sur[bogus=1]"], ["unknown option 'bogus'", "integrator"]),
        (["run", "--solver", "sur[max_iter=many]"], ["max_iter", "not a valid int"]),
        (["run", "--solver", "sur[warm_start=sideways]"], ["warm_start"]),
        (["run", "--solver", "fixed[mode=Z]"], ["unknown mode name 'Z'"]),
        (["run", "--solver", "sur[oops"], ["not NAME or NAME[key=value"]),
        (["run", "--mode", "sideways"], ["invalid choice"]),
        (["frobnicate"], ["invalid choice"]),
        (["report", "/nonexistent/results"], ["no results.parquet"]),
    ],
)
def test_bad_input_exits_2_with_one_line(args, words, tmp_path):
    proc = run_cli(*args, "--out", str(tmp_path)) if args[0] == "run" else run_cli(*args)
    assert_usage_error(proc, words)
    assert not (tmp_path / "results.csv").exists()  # nothing ran


def test_run_fixed_expands_to_one_run_per_mode_and_json_rows(tmp_path):
    proc = run_cli(
        "run", "--scenario", "nsb_static", "--solver", "fixed", "--out", str(tmp_path), "--json", "--no-report"
    )
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [json.loads(r["options"]) for r in rows] == [{"mode": "A"}, {"mode": "B"}]
    by_mode = {json.loads(r["options"])["mode"]: r for r in rows}
    assert by_mode["A"]["switches"] == by_mode["B"]["switches"] == 0
    # always motion first: the robots run through their obstacles (0.35 m off the path)
    assert by_mode["B"]["max_violation"] > 0.5
    # always avoidance first keeps the distance far better
    assert by_mode["A"]["max_violation"] < by_mode["B"]["max_violation"]
    assert not (tmp_path / "report.html").exists()


def test_a_crashing_solver_is_an_error_row_and_the_others_still_run(tmp_path):
    proc = run_cli(
        "run",
        "--scenario",
        "nsb_static",
        "--solver",
        "plugins_for_tests:CrashingSolver",
        "--solver",
        "fixed[mode=A]",
        "--out",
        str(tmp_path),
        "--json",
        "--no-report",
    )
    assert proc.returncode == 1  # the suite finished, but says that a run failed
    assert (
        proc.stderr.strip()
        == f"1 of 2 runs failed (status error); see the error column and {tmp_path / 'selection.log'}"
    )
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["status"] for r in rows] == ["error", "ok"]
    assert "solver exploded" in rows[0]["error"]
    assert rows[1]["n_steps"] == 240
    # every JSON row carries the whole results contract, error rows included
    assert all(list(r)[: len(RESULT_COLUMNS)] == RESULT_COLUMNS for r in rows)


def test_a_scenario_whose_runs_all_failed_still_gets_a_report(tmp_path):
    proc = run_cli(
        "run", "--scenario", "nsb_static", "--solver", "plugins_for_tests:CrashingSolver", "--out", str(tmp_path)
    )
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    html = (tmp_path / "report.html").read_text()
    assert "solver exploded" in html and "<svg" not in html


def test_running_the_same_cases_again_updates_them_instead_of_duplicating(tmp_path):
    args = (
        "run",
        "--scenario",
        "nsb_static",
        "--scenario",
        "nsb_static",
        "--solver",
        "fixed[mode=B]",
        "--out",
        str(tmp_path),
        "--no-report",
        "--json",
    )
    first = run_cli(*args)
    second = run_cli(*args)
    assert first.returncode == second.returncode == 0
    assert len(first.stdout.splitlines()) == len(second.stdout.splitlines()) == 1  # the repeated scenario runs once
    rows = load_results(tmp_path)
    assert len(rows) == 1
    assert rows["started_at"].iloc[0] == json.loads(second.stdout)["started_at"]
    assert len(list((tmp_path / "trajectories").iterdir())) == 1


def test_an_unwritable_out_folder_is_a_usage_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    proc = run_cli("run", "--scenario", "nsb_static", "--solver", "logic", "--out", str(blocker))
    assert_usage_error(proc, ["--out", str(blocker), "is a file"])
    proc = run_cli("run", "--scenario", "nsb_static", "--solver", "logic", "--out", str(blocker / "inside"))
    assert_usage_error(proc, ["NotADirectoryError"])


def test_a_report_that_fails_is_a_message_and_the_results_stay(tmp_path, monkeypatch, capsys):
    import reports
    from benchmark.store.storage import check_folder
    from miocp_bench import cli

    def broken(*args, **kwargs):
        raise RuntimeError("drawing failed")

    monkeypatch.setattr(reports, "render", broken)
    out = tmp_path / "res"
    code = cli.main(["run", "--scenario", "nsb_static", "--solver", "logic", "--out", str(out), "--quiet"])
    assert code == 1
    err = capsys.readouterr().err
    assert "the report was not written (RuntimeError: drawing failed)" in err and "Traceback" not in err
    assert len(check_folder(out)) == 1  # the run is stored


def test_a_reader_that_leaves_early_is_not_an_error():
    """``miocp-bench list | head -1``: the pipe closes after the first line; no error, exit 0."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "miocp_bench", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0
    )
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # what head does after its line
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and first.startswith(b"scenarios"), stderr
    assert "error" not in stderr.lower() and "Traceback" not in stderr, stderr


def test_a_run_whose_reader_leaves_early_still_runs_and_stores_everything(tmp_path):
    """``miocp-bench run --json | head -1``: the pipe closes after the first row; the other runs
    still run and are stored, the report is written, and the exit code is the run's."""
    import subprocess
    import sys

    args = ["run", "--scenario", "nsb_encounter", "--mode", "open_loop", "--solver", "logic", "--solver", "fixed"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "miocp_bench", *args, "--json", "--out", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    first = json.loads(proc.stdout.readline())
    proc.stdout.close()  # what head -1 does after its line
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=300) == 0, stderr
    rows = load_results(tmp_path)
    assert len(rows) == 3 and first["run_id"] in set(rows["run_id"])  # logic, fixed[mode=A], fixed[mode=B]
    assert (tmp_path / "report.html").is_file() and "Traceback" not in stderr, stderr


def test_the_run_table_shows_the_median_step_between_mean_and_max(tmp_path):
    proc = run_cli(
        "run", "--scenario", "plugins_for_tests:geared_vehicle", "--solver", "fixed[mode=gear2]",
        "--out", str(tmp_path), "--no-report",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == (tmp_path / "results.md").read_text().strip()
    header, _, line = proc.stdout.strip().splitlines()
    columns = [c.strip() for c in header.strip("|").split("|")]
    assert columns[-3:] == ["mean_step_ms", "median_step_ms", "max_step_ms"]
    cells = dict(zip(columns, (c.strip() for c in line.strip("|").split("|"))))
    (row,) = load_results(tmp_path).to_dict("records")
    step_ms = pd.read_parquet(tmp_path / "trajectories" / f"{row['run_id']}.parquet")["step_ms"].dropna()
    assert len(step_ms) == row["n_steps"] == 6
    assert row["median_step_ms"] == pytest.approx(float(np.median(step_ms)), rel=1e-12)
    assert cells["median_step_ms"] == f"{np.median(step_ms):.4g}"


def test_the_old_command_line_path_is_the_command_line():
    """``benchmark.cli.main`` (the tutorials' and plugins' name of old) is the command itself, and
    a patch of the old module reaches the command (it is the same module)."""
    import benchmark.cli
    import benchmark.runner
    import miocp_bench.cli
    from benchmark.run import runner

    assert benchmark.cli is miocp_bench.cli and benchmark.cli.main is miocp_bench.cli.main
    assert benchmark.runner is runner


def test_python_m_miocp_bench_and_the_version():
    import subprocess
    import sys
    import tomllib
    from pathlib import Path

    import miocp_bench

    done = subprocess.run([sys.executable, "-m", "miocp_bench", "--help"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.startswith("usage: miocp-bench"), done.stderr
    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    assert miocp_bench.SOURCE_VERSION == project["version"]
    assert miocp_bench.__version__ in (project["version"], miocp_bench.SOURCE_VERSION)
