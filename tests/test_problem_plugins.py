"""Problems as plugins: entry points and module:function, options checked against the builder's
signature, options in the run's identity, broken plugins as warnings and error rows, seeds that
reach the solver, and the user's working folder on the import path of the CLI and its workers."""

from __future__ import annotations

import json
import os
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

import formulations
from benchmark.run.executor import InProcessExecutor, run_cases
from benchmark.run.runner import Case, run_case
from formulations import registry
from formulations.problem import ProblemError
from tests_helpers import assert_usage_error, open_loop_json, run_cli

SMALL = "plugins_for_tests:small_problem"
BROKEN_PROBLEMS = {
    # entry-point name: (value, what the error says)
    "broken_problem_import": ("problem_broken_import:build", "import exploded"),
    "broken_problem_attr": ("plugins_for_tests:no_such_builder", "no_such_builder"),
    "broken_problem_raises": ("plugins_for_tests:raising_problem", "builder exploded"),
    "broken_problem_returns": ("plugins_for_tests:not_a_problem", "not a formulations.Problem"),
}
LOAD_FAILURES = ("broken_problem_import", "broken_problem_attr")


@pytest.fixture
def broken_problems(tmp_path, monkeypatch):
    """A distribution registering broken problem plugins, on the path of this process and the CLI's."""
    (tmp_path / "problem_broken_import.py").write_text("raise RuntimeError('import exploded')\n")
    dist = tmp_path / "problems_broken-0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: problems-broken\nVersion: 0\n")
    (dist / "entry_points.txt").write_text(
        "[miocp_bench.problems]\n" + "".join(f"{name} = {value}\n" for name, (value, _) in BROKEN_PROBLEMS.items())
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")])))
    registry._discover.cache_clear()
    yield tmp_path
    registry._discover.cache_clear()
    sys.modules.pop("problem_broken_import", None)


def rows_of(proc) -> list[dict]:
    return [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]


# ----------------------------------------------------------------- the registry


def test_the_built_in_library_is_registered_through_the_entry_point_group():
    from importlib.metadata import entry_points

    names = {ep.name: ep for ep in entry_points(group=registry.GROUP)}
    for scenario in ("nsb_static", "egerstedt", "lotka_volterra", "nsb_crossing_<n_robots>"):
        assert names[scenario].dist.name == "miocp-bench", scenario
    assert formulations.get("egerstedt").source == registry.BUILTIN_SOURCE
    assert formulations.get("nsb_crossing_7").fixed == {"n_robots": 7}


def test_options_are_converted_to_the_builders_annotations():
    scenario = formulations.get(SMALL)
    assert scenario.check_options({"n_intervals": "8", "v_max_mps": "2"}) == {"n_intervals": 8, "v_max_mps": 2.0}
    assert scenario.check_options({"n_intervals": 8}) == {"n_intervals": 8}
    problem = scenario.build({"n_intervals": "8", "v_max_mps": "0.25"})
    assert problem.n_intervals == 8 and problem.x_ub[0] == 0.25
    assert formulations.get("nsb_crossing_3").check_options({"moving_speed_mps": "(0.5, 1.0)"}) == {
        "moving_speed_mps": (0.5, 1.0)
    }  # a tuple option, as a Python literal


@pytest.mark.parametrize(
    "options, message",
    [
        (
            {"n_interval": "8"},
            "^n_interval: unknown option of scenario plugins_for_tests:small_problem "
            r"\(known: n_intervals, v_max_mps, horizon_s\)",
        ),
        ({"n_intervals": "eight"}, "^n_intervals: 'eight' is not a valid int"),
        ({"n_intervals": 2.5}, "^n_intervals: 2.5 is not a valid int"),
        ({"v_max_mps": "fast"}, "^v_max_mps: 'fast' is not a valid float"),
        ({"v_max_mps": True}, "^v_max_mps: True is not a valid float"),
    ],
)
def test_bad_options_are_problem_errors_naming_the_option(options, message):
    with pytest.raises(ProblemError, match=message):
        formulations.get(SMALL).build(options)


def test_a_required_option_must_be_given():
    scenario = formulations.get("plugins_for_tests:needs_a_horizon")
    with pytest.raises(ProblemError, match=r"^horizon_s: a required option of scenario .*\[horizon_s=\.\.\.\]"):
        scenario.build()
    assert scenario.build({"horizon_s": "1.2"}).horizon_s == 1.2


def test_unknown_scenarios_and_modules_are_usage_errors_listing_the_known_ones():
    with pytest.raises(ProblemError, match="unknown scenario 'nope'.*egerstedt.*module:function"):
        formulations.get("nope")
    with pytest.raises(ProblemError, match="could not be imported"):
        formulations.get("no_such_module_here:build")
    with pytest.raises(ProblemError, match="has no attribute 'nope'"):
        formulations.get("plugins_for_tests:nope")


def test_a_seeded_builder_is_built_with_the_runs_seed_unless_its_options_give_one():
    scenario = formulations.get("plugins_for_tests:seeded_small_problem")
    assert scenario.seeded and not formulations.get(SMALL).seeded
    first, again, other = (scenario.build(seed=s).x0[0] for s in (3, 3, 4))
    assert first == again != other
    assert scenario.build({"seed": 4}, seed=3).x0[0] == other


def test_broken_problem_plugins_are_load_errors_and_warnings_and_the_rest_loads(broken_problems):
    with pytest.warns(UserWarning) as warned:
        loaded, errors = registry.load_all()
    assert set(errors) == set(LOAD_FAILURES)
    for name in LOAD_FAILURES:
        assert BROKEN_PROBLEMS[name][1] in errors[name] and any(errors[name] in str(w.message) for w in warned)
    assert {"nsb_static", "egerstedt", "broken_problem_raises", "broken_problem_returns"} <= set(loaded)
    for name in ("broken_problem_raises", "broken_problem_returns"):
        with pytest.raises(registry.ProblemPluginError, match=BROKEN_PROBLEMS[name][1]):
            formulations.build(name)


def test_a_broken_problem_plugin_in_a_run_is_an_error_row_naming_it(broken_problems):
    cases = [Case(name, "fixed", {"mode": "up"}, "open_loop") for name in BROKEN_PROBLEMS]
    rows = run_cases(
        [*cases, Case(SMALL, "fixed", {"mode": "up"}, "open_loop")], executor=InProcessExecutor()
    ).set_index("scenario")
    for name, (_value, why) in BROKEN_PROBLEMS.items():
        assert rows.loc[name, "status"] == "error"
        assert "ProblemPluginError" in rows.loc[name, "error"] and why in rows.loc[name, "error"], rows.loc[
            name, "error"
        ]
    assert rows.loc[SMALL, "status"] == "ok"


def test_list_warns_about_broken_problem_plugins_and_run_gives_their_error_rows(broken_problems, tmp_path):
    proc = run_cli("list")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr
    for name in LOAD_FAILURES:
        line = next(ln for ln in proc.stdout.splitlines() if ln.strip().startswith(name))
        assert "[failed to load]" in line and BROKEN_PROBLEMS[name][1] in line
    out = tmp_path / "out"
    proc = run_cli(
        "run",
        *[a for name in BROKEN_PROBLEMS for a in ("--scenario", name)],
        "--scenario",
        SMALL,
        "--solver",
        "fixed[mode=up]",
        *open_loop_json(out),
    )
    assert proc.returncode == 1 and "Traceback" not in proc.stderr  # the runs failed, the suite did not
    rows = {r["scenario"]: r for r in rows_of(proc)}
    assert {k: rows[k]["status"] for k in rows} == {**{k: "error" for k in BROKEN_PROBLEMS}, SMALL: "ok"}
    for name, (_, why) in BROKEN_PROBLEMS.items():
        assert why in rows[name]["error"]


# ----------------------------------------------------------------- the CLI and suites


@pytest.mark.parametrize(
    "scenario, words",
    [
        ("egerstedt[n_intervalz=3]", ["--scenario", "n_intervalz: unknown option of scenario egerstedt"]),
        ("egerstedt[n_intervals=many]", ["--scenario", "n_intervals: 'many' is not a valid int"]),
        ("egerstedt[n_intervals=3", ["--scenario", "is not NAME or NAME[key=value,...]"]),
        ("no_such_module_here:build", ["--scenario", "could not be imported"]),
    ],  # a value its Problem's own check refuses (n_intervals=0) is an error row: tests/test_run_failures.py
)
def test_bad_scenario_specs_exit_2_with_one_line(scenario, words, tmp_path):
    proc = run_cli("run", "--scenario", scenario, "--solver", "fixed", "--out", str(tmp_path / "out"))
    assert_usage_error(proc, words)
    assert not (tmp_path / "out").exists()


def test_bad_scenario_options_in_a_suite_file_name_the_file_and_entry(tmp_path):
    suite = tmp_path / "mine.toml"
    suite.write_text(
        '[[matrix]]\nscenarios = [{ name = "egerstedt", options = { n_intervals = "x" } }]\nsolvers = ["fixed"]\n'
    )
    assert_usage_error(run_cli("run", "--config", str(suite)), [str(suite), "matrix[0].scenarios[0]", "n_intervals"])
    suite.write_text(
        '[[matrix]]\nscenarios = [{ name = "egerstedt", options = { n_intervals = { a = 1 } } }]\nsolvers = ["fixed"]\n'
    )
    assert_usage_error(run_cli("run", "--config", str(suite)), ["scenarios[0].options", "must be a table"])


def test_solve_accepts_scenario_specs_and_checks_their_options(tmp_path):
    proc = run_cli("solve", "--scenario", f"{SMALL}[n_intervals=4]", "--solver", "fixed[mode=up]", "--json")
    assert proc.returncode == 0, proc.stderr
    (row,) = rows_of(proc)
    assert row["scenario"] == SMALL and json.loads(row["scenario_options"]) == {"n_intervals": 4}
    assert row["status"] == "ok" and row["max_violation"] == 0.0  # x reaches 0.6 < 1
    assert_usage_error(run_cli("solve", "--scenario", f"{SMALL}[nope=1]", "--solver", "sur"), ["nope: unknown option"])
    proc = run_cli(
        "solve", "--problem", "fuller", "--scenario", "fuller_soft[n_intervals=20]", "--solver", "sur", "--json"
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(rows_of(proc)[0]["scenario_options"]) == {"n_intervals": 20}


def test_scenario_options_are_part_of_the_runs_identity_and_row(tmp_path):
    out = tmp_path / "out"
    suite = tmp_path / "opts.toml"
    suite.write_text(
        textwrap.dedent(f'''
        [[matrix]]
        scenarios = ["{SMALL}[n_intervals=4]", {{ name = "{SMALL}", options = {{ n_intervals = 8 }} }}, "{SMALL}"]
        solvers = ["fixed[mode=up]"]
        mode = "open_loop"
        ''')
    )
    proc = run_cli("run", "--config", str(suite), "--out", str(out), "--json", "--no-report")
    assert proc.returncode == 0, proc.stderr
    rows = pd.read_parquet(out / "results.parquet")
    assert sorted(rows["scenario_options"]) == ['{"n_intervals": 4}', '{"n_intervals": 8}', "{}"]
    assert rows["run_id"].nunique() == 3 and set(rows["n_steps"]) == {1}
    assert sorted(len(pd.read_parquet(out / "trajectories" / f"{r}.parquet")) for r in rows["run_id"]) == [5, 7, 9]
    table = (out / "results.md").read_text()
    assert f"| {SMALL}[n_intervals=4] |" in table and f"| {SMALL}[n_intervals=8] |" in table
    again = run_cli("run", "--resume", str(out), "--json", "--no-report")
    assert again.returncode == 0 and again.stdout.strip() == ""  # everything stored: nothing runs again
    assert len(pd.read_parquet(out / "results.parquet")) == 3


def test_a_module_function_and_a_solver_class_in_the_working_folder_work_in_the_cli_and_its_workers(tmp_path):
    (tmp_path / "my_problems.py").write_text(
        textwrap.dedent('''
        from plugins_for_tests import small_problem

        def build(n_intervals: int = 5):
            """my own problem"""
            return small_problem(n_intervals)
        ''')
    )
    (tmp_path / "my_solvers.py").write_text("from plugins_for_tests import RandomSolver as Mine  # noqa: F401\n")
    proc = run_cli(
        "run",
        "--scenario",
        "my_problems:build[n_intervals=3]",
        "--solver",
        "my_solvers:Mine",
        "--solver",
        "fixed[mode=down]",
        "--mode",
        "closed_loop",
        "--jobs",
        "2",
        "--out",
        "res",
        "--json",
        "--no-report",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    rows = rows_of(proc)
    assert {r["solver"] for r in rows} == {"my_solvers:Mine", "fixed"} and {r["status"] for r in rows} == {"ok"}
    assert {r["scenario"] for r in rows} == {"my_problems:build"}
    assert (tmp_path / "res" / "selection.log").exists()


# ----------------------------------------------------------------- seeds reach the solver


def test_the_runs_seed_reaches_the_solver_one_reproducible_row_per_repetition(tmp_path):
    args = [
        "run",
        "--scenario",
        f"{SMALL}[n_intervals=12]",
        "--solver",
        "plugins_for_tests:RandomSolver",
        "--mode",
        "open_loop",
        "--repetitions",
        "3",
        "--json",
        "--no-report",
    ]
    first = {r["seed"]: r for r in rows_of(run_cli(*args, "--out", str(tmp_path / "a")))}
    again = {r["seed"]: r for r in rows_of(run_cli(*args, "--out", str(tmp_path / "b")))}
    assert sorted(first) == [0, 1, 2]
    assert len({first[s]["cost"] for s in first}) == 3  # three plans
    assert all(first[s]["cost"] == again[s]["cost"] and first[s]["switches"] == again[s]["switches"] for s in first)
    header = (tmp_path / "a" / "results.md").read_text().splitlines()[0]
    assert "| options | seed |" in header  # several seeds: results.md shows them


def test_run_case_sets_the_solver_seed_and_the_global_generators():
    row, frame = run_case(Case(SMALL, "plugins_for_tests:RandomSolver", mode="open_loop", seed=5))
    again, _ = run_case(Case(SMALL, "plugins_for_tests:RandomSolver", mode="open_loop", seed=5))
    other, _ = run_case(Case(SMALL, "plugins_for_tests:RandomSolver", mode="open_loop", seed=6))
    assert row["status"] == "ok" and row["cost"] == again["cost"]
    assert row["seed"] == 5 and (row["cost"], row["switches"]) != (other["cost"], other["switches"])


# ----------------------------------------------------------------- notices and quiet


def test_a_workers_notice_is_shown_while_it_runs_and_logged(tmp_path):
    out = tmp_path / "out"
    args = ["run", "--scenario", SMALL, "--solver", "plugins_for_tests:NoticeSolver", "--mode", "open_loop"]
    args.append("--no-report")
    proc = run_cli(*args, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "pretending to compile the NLP functions to C (about 1 s)" in proc.stderr
    assert "pretending to compile" in (out / "selection.log").read_text()
    quiet = run_cli(*args, "--out", str(tmp_path / "q"), "--quiet")
    assert quiet.returncode == 0 and quiet.stderr == "" and quiet.stdout == ""


def test_quiet_prints_only_the_count_of_failed_runs(tmp_path):
    proc = run_cli(
        "run",
        "--scenario",
        SMALL,
        "--solver",
        "plugins_for_tests:CrashingSolver",
        "--solver",
        "fixed[mode=up]",
        "--mode",
        "open_loop",
        "--out",
        str(tmp_path),
        "--quiet",
        "--no-report",
    )
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        f"1 of 2 runs failed (status error); see the error column and {Path(tmp_path) / 'selection.log'}"
    ]
