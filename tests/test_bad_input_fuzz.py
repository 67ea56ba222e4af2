"""Hypothesis fuzz of bad input: malformed suite TOML files, plans, problem options and Problem arguments end
in one clear line (exit code 2 on the CLI) naming what is wrong, never a traceback, and never
a results folder written in part."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import casadi as ca
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import miocp_bench.cli as cli
from formulations import ModeGroup, Problem, ProblemError
from tests_helpers import tiny_kwargs

VALID = {"description": "ok", "matrix": [{"scenarios": ["nsb_encounter"], "solvers": ["logic"], "mode": "open_loop"}]}

# (path into the suite, bad value, what the message must name)
BAD_VALUES = [
    (("extra_key",), 1, "unknown key 'extra_key'"),
    (("matrix",), [], "at least one [[matrix]]"),
    (("matrix",), "nsb", "at least one [[matrix]]"),
    (("repetitions",), 0, "repetitions"),
    (("repetitions",), -3, "repetitions"),
    (("repetitions",), 1.5, "repetitions"),
    (("repetitions",), "two", "repetitions"),
    (("repetitions",), True, "repetitions"),
    (("timeout_s",), 0, "timeout_s"),
    (("timeout_s",), -1.0, "timeout_s"),
    (("timeout_s",), math.nan, "timeout_s"),
    (("timeout_s",), math.inf, "timeout_s"),
    (("timeout_s",), "soon", "timeout_s"),
    (("description",), 3, "description"),
    (("matrix", 0, "scenarios"), "nsb_static", "matrix[0].scenarios"),
    (("matrix", 0, "scenarios"), [1, 2], "matrix[0].scenarios"),
    (("matrix", 0, "scenarios"), ["no_such_scenario"], "unknown scenario 'no_such_scenario'"),
    (("matrix", 0, "scenarios"), [], "needs scenarios or problems"),
    (("matrix", 0, "problems"), ["no_such_problem"], "unknown problem 'no_such_problem'"),
    (("matrix", 0, "solvers"), [], "matrix[0].solvers"),
    (("matrix", 0, "solvers"), "sur", "matrix[0].solvers"),
    (("matrix", 0, "solvers"), ["no_such_solver"], "no_such_solver"),
    (("matrix", 0, "solvers"), ["sur[no_such_option=1]"], "unknown option 'no_such_option'"),
    (("matrix", 0, "solvers"), ["sur[max_iter=many]"], "max_iter='many'"),
    (("matrix", 0, "solvers"), ["sur[max_iter"], "sur[max_iter"),
    (("matrix", 0, "solvers"), [{"name": "sur", "options": {"max_iter": "many"}}], "max_iter='many'"),
    (("matrix", 0, "solvers"), [{"name": "sur", "colour": "red"}], "unknown key 'colour'"),
    (("matrix", 0, "solvers"), [{"options": {}}], "matrix[0].solvers[0].name"),
    (("matrix", 0, "solvers"), [3], "matrix[0].solvers[0]"),
    (("matrix", 0, "mode"), "sideways", "unknown mode 'sideways'"),
    (("matrix", 0, "colour"), "red", "unknown key 'colour'"),
]


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return repr(value)


def _dump(suite: dict) -> str:
    """A tiny TOML writer for the suite shapes used here (tomllib only reads)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in suite.items() if k != "matrix" or not _is_tables(v)]
    if _is_tables(suite.get("matrix")):
        for block in suite["matrix"]:
            lines += ["", "[[matrix]]"] + [f"{k} = {_toml_value(v)}" for k, v in block.items()]
    return "\n".join(lines) + "\n"


def _is_tables(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _with(path: tuple, value) -> dict:
    import copy

    suite = copy.deepcopy(VALID)
    node = suite
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return suite


@pytest.fixture
def no_runs(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("a malformed suite reached the runner")

    monkeypatch.setattr(cli, "run_cases", forbidden)


def _run_config(text: str, capsys) -> tuple[int, str, Path]:
    folder = Path(tempfile.mkdtemp())
    config, out = folder / "suite.toml", folder / "out"
    config.write_text(text, encoding="utf-8")
    code = cli.main(["run", "--config", str(config), "--out", str(out), "--no-report"])
    return code, capsys.readouterr().err, out


def _assert_usage_error(code: int, err: str, out: Path) -> None:
    assert code == 2
    assert err.startswith("miocp-bench: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert not out.exists()  # nothing written


@settings(max_examples=len(BAD_VALUES) * 2, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(BAD_VALUES), st.booleans())
def test_a_malformed_suite_file_is_one_line_naming_the_problem(capsys, no_runs, bad, extra_matrix):
    path, value, named = bad
    suite = _with(path, value)
    if extra_matrix and _is_tables(suite["matrix"]):  # the defect in the first of two blocks
        suite["matrix"].append(dict(VALID["matrix"][0]))
    code, err, out = _run_config(_dump(suite), capsys)
    _assert_usage_error(code, err, out)
    assert named in err


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(max_size=80))
def test_garbage_suite_files_are_one_line_errors(capsys, no_runs, text):
    code, err, out = _run_config(text, capsys)
    _assert_usage_error(code, err, out)
    assert "suite.toml" in err


def test_a_missing_or_binary_suite_file_is_one_line(capsys, no_runs, tmp_path):
    code = cli.main(["run", "--config", str(tmp_path / "absent.toml"), "--out", str(tmp_path / "out")])
    _assert_usage_error(code, capsys.readouterr().err, tmp_path / "out")
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00garbage")
    code = cli.main(["run", "--config", str(tmp_path / "binary.toml"), "--out", str(tmp_path / "out")])
    _assert_usage_error(code, capsys.readouterr().err, tmp_path / "out")


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--repetitions", "0"], "--repetitions"),
        (["--jobs", "0"], "--jobs"),
        (["--timeout", "-1"], "--timeout"),
        (["--timeout", "nan"], "--timeout"),
        (["--suite", "nope"], "unknown suite 'nope'"),
        (["--suite", "paper", "--config", "x.toml"], "give one"),
        (["--problem", "nope"], "unknown problem 'nope'"),
        (["--scenario", "nope"], "unknown scenario 'nope'"),
        (["--solver", "sur[bad=1]"], "unknown option 'bad'"),
        (["--resume", "/nonexistent/folder"], "no results folder"),
    ],
)
def test_bad_run_arguments_are_one_line(capsys, no_runs, tmp_path, argv, named):
    out = tmp_path / "out"
    code = cli.main(["run", *argv, "--out", str(out)] if "--resume" not in argv else ["run", *argv])
    err = capsys.readouterr().err
    _assert_usage_error(code, err, out)
    assert named in err


# ----------------------------------------------------------------- malformed Problem arguments


def _problem(**changes) -> Problem:
    """The tiny valid problem with x0 = (0.1, 0.2) inside its bounds, a field changed by ``changes``."""
    return Problem(**tiny_kwargs(**{"x0": [0.1, 0.2], **changes}))


BAD_PROBLEM_ARGS = st.sampled_from(
    [
        ("n_intervals", 0),
        ("n_intervals", -5),
        ("n_intervals", 2.5),
        ("n_intervals", "ten"),
        ("n_intervals", None),
        ("horizon_s", 0.0),
        ("horizon_s", -1.0),
        ("horizon_s", math.nan),
        ("horizon_s", math.inf),
        ("horizon_s", "1"),
        ("x0", [0.1]),
        ("x0", [0.1, math.nan]),
        ("x0", [[0.1], [0.2], [0.3]]),
        ("x0", "zero"),
        ("x_lb", [0.5, 0.5]),
        ("x_ub", [0.0, 0.0]),
        ("x_lb", [math.nan, 0.0]),
        ("integrator", "leapfrog"),
        ("plant_integrator", "magic"),
        ("substeps", 0),
        ("substeps", -1),
        ("mode_dynamics", [ca.vertcat(1, 0)]),
        ("mode_dynamics", [ca.SX.sym("y", 2), ca.vertcat(1, 0)]),
        ("mode_dynamics", [ca.vertcat(1, 0, 0), ca.vertcat(1, 0)]),
        ("mode_groups", [ModeGroup("g", ("a",))]),
        ("mode_groups", [ModeGroup("g", ("a", "b", "c"))]),
        ("stage_cost", ca.vertcat(1, 2)),
        ("stage_cost", ca.SX.sym("z")),
        ("t_final_s", -2.0),
        ("max_switches", -1),
    ]
)


@settings(max_examples=120, deadline=None)
@given(st.lists(BAD_PROBLEM_ARGS, min_size=1, max_size=3, unique_by=lambda kv: kv[0]))
def test_malformed_problem_arguments_raise_one_problem_error_naming_a_field(bad):
    with pytest.raises(ProblemError) as info:
        _problem(**dict(bad))
    message = str(info.value)
    assert "\n" not in message
    named = {k for k, _ in bad} | ({"x0"} if {"x_lb", "x_ub"} & {k for k, _ in bad} else set())
    assert any(name in message for name in named), message


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--N", "0"], "n_intervals"),
        (["--N", "-4"], "n_intervals"),
        (["--problem", "nope"], "unknown problem"),
        (["--scenario", "nsb_static"], "unknown scenario 'nsb_static' of problem 'lotka_volterra'"),
        (["--solver", "nope"], "nope"),
    ],
)
def test_bad_solve_arguments_are_one_line(capsys, argv, named):
    base = {"--problem": "lotka_volterra", "--solver": "sur"}
    args = dict(zip(argv[::2], argv[1::2]))
    merged = {**base, **args}
    code = cli.main(["solve", *[a for kv in merged.items() for a in kv]])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and named in err, err


# ----------------------------------------------------------------- hostile plan.json and problem options
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=30),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
    max_leaves=6,
)
PLAN_KEYS = ["suite", "description", "source", "timeout_s", "repetitions", "cases", "unknown"]
CASE_KEYS = ["scenario", "solver", "options", "mode", "seed", "scenario_options", "unknown"]
VALID_PLAN = {
    "suite": "s",
    "description": "",
    "source": "",
    "timeout_s": None,
    "repetitions": 1,
    "cases": [
        {
            "scenario": "egerstedt",
            "solver": "fixed",
            "options": {"mode": "mode_1"},
            "mode": "open_loop",
            "seed": 0,
            "scenario_options": {"n_intervals": 10},
        }
    ],
}


def _one_line_or_valid(call) -> None:
    from benchmark.planning.suite import SuiteError

    try:
        call()
    except SuiteError as exc:
        assert "\n" not in str(exc) and str(exc), exc


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.sampled_from(PLAN_KEYS + CASE_KEYS), JSON_VALUES), min_size=1, max_size=3))
def test_a_plan_with_any_json_in_any_field_is_valid_or_one_line(changes):
    """300 plans, each with one to three fields (of the plan or of its case) set to arbitrary JSON."""
    import copy

    from benchmark.planning.plan import check_plan

    plan = copy.deepcopy(VALID_PLAN)
    for in_case, key, value in changes:
        (
            plan["cases"][0]
            if in_case and isinstance(plan.get("cases"), list) and plan["cases"] and isinstance(plan["cases"][0], dict)
            else plan
        )[key] = value
    _one_line_or_valid(lambda: check_plan(plan, "plan.json"))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(PLAN_KEYS), JSON_VALUES)
def test_a_hostile_plan_on_the_cli_is_exit_2_and_one_line(capsys, no_runs, key, value):
    """30 plans through ``run --resume``: a usage error, or (a valid plan) the runner is reached."""
    import json as _json

    folder = Path(tempfile.mkdtemp())
    plan = dict(VALID_PLAN, **{key: value})
    (folder / "plan.json").write_text(_json.dumps(plan))
    try:
        code = cli.main(["run", "--resume", str(folder), "--no-report"])
    except AssertionError as exc:  # the plan was valid: the runner was reached
        assert "reached the runner" in str(exc)
        return
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert sorted(p.name for p in folder.iterdir()) == ["plan.json"]  # nothing written


PROBLEM_OPTION_VALUES = st.one_of(
    st.text(max_size=20),
    st.integers(-(10**15), 10**15).map(str),
    st.floats().map(repr),
    st.sampled_from(["1e400", "nan", "-0", "[1,2]", "((", "]", "0x10"]),
)


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from(["egerstedt", "fuller", "lotka_volterra", "nsb_crossing_3", "nsb_formation", "double_tank"]),
    st.sampled_from(["n_intervals", "horizon_s", "substeps", "t_final_s", "seed", "no_such_option", "integrator"]),
    PROBLEM_OPTION_VALUES,
)
def test_any_problem_option_value_is_valid_or_one_line(scenario, key, text):
    """200 scenario specs ``NAME[key=value]`` with arbitrary values: checked, converted and built, or
    one SuiteError line (never a traceback from a builder, never minutes of memory growth)."""
    import formulations
    from benchmark.planning.suite import SuiteError, parse_scenario

    try:
        name, options = parse_scenario(f"{scenario}[{key}={text}]", "--scenario")
    except SuiteError as exc:
        assert "\n" not in str(exc)
        return
    try:
        formulations.get(name).build(options)
    except ProblemError as exc:
        assert "\n" not in str(exc)
