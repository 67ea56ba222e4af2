"""Every input source checked alike: a spec on the command line (``run``, ``show``, ``solve``), a
TOML suite and a stored plan.json (``run --resume``) get the same refusals, each one line and
exit 2 with nothing written: option keys that are no identifiers, NaN and inf where the option
takes finite numbers, relative ``module:attribute`` paths, and more cases than a plan can hold.
An option annotated ``FloatOrInf`` takes inf from every source; a plan of the case limit resumes."""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import pytest

import benchmark.planning.plan as plan_module
import formulations
import miocp_bench.cli as cli
from benchmark.planning.plan import MAX_CASES, MAX_PLAN_BYTES, RunPlan
from benchmark.planning.suite import SuiteError, load_suite, parse_suite
from benchmark.run.runner import Case
from formulations.problem import ProblemError
from formulations.spec import FloatOrInf, convert, is_module_path
from tests_helpers import run_cli

UNBOUNDED = "plugins_for_tests:unbounded_small_problem"
"""A scenario whose option v_max_mps is annotated FloatOrInf (inf: no speed bound)."""


@pytest.fixture(autouse=True)
def no_runs(monkeypatch):
    """Every command here is refused before a run, or never gets to one."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the input reached the runner")

    monkeypatch.setattr(cli, "run_cases", forbidden)


def _tree(root: Path) -> dict[str, str]:
    """Every file and folder under ``root``, files by their sha256."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "folder"
        for p in sorted(root.rglob("*"))
    }


def _refused(argv: list[str], tmp_path: Path, capsys, words: list[str]) -> str:
    """``argv`` ends in exit 2 and one line naming ``words``, and nothing under tmp_path changed."""
    before = _tree(tmp_path)
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("miocp-bench: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in err, (word, err)
    assert _tree(tmp_path) == before
    return err


# ----------------------------------------------------------------------------- the three sources
def _cli(tmp_path: Path, scenario: str = "egerstedt", solver: str = "sur") -> list[str]:
    return ["run", "--scenario", scenario, "--solver", solver, "--out", str(tmp_path / "out"), "--no-report"]


def _toml(tmp_path: Path, scenario: str = '"egerstedt"', solver: str = '"sur"', key: str = "scenarios") -> list[str]:
    """A suite file with one block: ``scenario`` and ``solver`` are TOML values (strings or tables)."""
    path = tmp_path / "suite.toml"
    path.write_text(f"[[matrix]]\n{key} = [{scenario}]\nsolvers = [{solver}]\n", encoding="utf-8")
    return ["run", "--config", str(path), "--out", str(tmp_path / "out"), "--no-report"]


def _plan(tmp_path: Path, **case) -> list[str]:
    """A folder holding only a plan.json of one case (egerstedt x sur, changed by ``case``);
    Python's JSON writes NaN and inf as NaN and Infinity, as a hostile plan may."""
    folder = tmp_path / "folder"
    folder.mkdir()
    plan = {"suite": "s", "cases": [{"scenario": "egerstedt", "solver": "sur", **case}]}
    (folder / "plan.json").write_text(json.dumps(plan), encoding="utf-8")
    return ["run", "--resume", str(folder), "--no-report"]


NOT_AN_IDENTIFIER = "is not an identifier"
KEYS = [
    # the spec syntax cannot put '=' or ',' in a key; what it can put there is refused the same way
    (lambda t: _cli(t, scenario="egerstedt[n-intervals=3]"), ["'n-intervals'", NOT_AN_IDENTIFIER]),
    (lambda t: _cli(t, solver="sur[max iter=3]"), ["'max iter'", NOT_AN_IDENTIFIER]),
    (
        lambda t: _toml(t, solver='{ name = "sur", options = { "integrator=euler,substeps" = 3 } }'),
        ["matrix[0].solvers[0].options", "'integrator=euler,substeps'", NOT_AN_IDENTIFIER],
    ),
    (
        lambda t: _toml(t, scenario='{ name = "egerstedt", options = { "n_intervals=20,x1_min" = 3 } }'),
        ["matrix[0].scenarios[0].options", "'n_intervals=20,x1_min'", NOT_AN_IDENTIFIER],
    ),
    (
        lambda t: _plan(t, options={"integrator=euler,substeps": 3}),
        ["plan.json: cases[0]: solver.options", "'integrator=euler,substeps'", NOT_AN_IDENTIFIER],
    ),
    (
        lambda t: _plan(t, scenario_options={"n_intervals=20,x1_min": 3}),
        ["plan.json: cases[0]: scenario.options", "'n_intervals=20,x1_min'", NOT_AN_IDENTIFIER],
    ),
]


@pytest.mark.parametrize("argv, words", KEYS)
def test_an_option_key_that_is_no_identifier_is_refused_from_every_source(tmp_path, capsys, argv, words):
    _refused(argv(tmp_path), tmp_path, capsys, words)


def _values(text: str, toml: str, number: float) -> list:
    """x1_min of egerstedt set to a number that is not finite, from each source."""
    return [
        (lambda t: _cli(t, scenario=f"egerstedt[x1_min={text}]"), ["x1_min", f"'{text}'"]),
        (lambda t: _toml(t, scenario=f'"egerstedt[x1_min={text}]"'), ["matrix[0].scenarios[0]", "x1_min"]),
        (
            lambda t: _toml(t, scenario=f'{{ name = "egerstedt", options = {{ x1_min = {toml} }} }}'),
            ["matrix[0].scenarios[0]", "x1_min", "is not a finite number"],
        ),
        (
            lambda t: _plan(t, scenario_options={"x1_min": number}),
            ["plan.json: cases[0]: scenario", "x1_min", "is not a finite number"],
        ),
    ]


NON_FINITE = [
    *_values("nan", "nan", math.nan),
    *_values("inf", "inf", math.inf),
    *_values("-inf", "-inf", -math.inf),
    # inside a tuple option (1e999 is a Python literal for inf)
    (lambda t: _cli(t, scenario="nsb_static[starts_m=((1e999, 1.0),)]"), ["starts_m"]),
    (
        lambda t: _toml(t, scenario='{ name = "nsb_static", options = { starts_m = [[nan, 1.0]] } }'),
        ["starts_m", "is not a finite number"],
    ),
    (
        lambda t: _plan(t, scenario="nsb_static", scenario_options={"starts_m": [[1.0, math.inf]]}),
        ["starts_m", "is not a finite number"],
    ),
    # a builder that takes **kwargs: no annotation checks its options, and still no inf (on the
    # command line its values are strings, given to it as they are)
    (
        lambda t: _toml(t, scenario='{ name = "plugins_for_tests:any_options_problem", options = { w = [1, inf] } }'),
        ["matrix[0].scenarios[0].options.w", "is not a finite number"],
    ),
    (
        lambda t: _plan(t, scenario="plugins_for_tests:any_options_problem", scenario_options={"w": -math.inf}),
        ["cases[0]: scenario.options.w", "is not a finite number"],
    ),
    # a solver's option: time_limit_s > 0 is its own check, which inf would pass
    (lambda t: _cli(t, solver="sur[time_limit_s=inf]"), ["time_limit_s"]),
    (lambda t: _toml(t, solver='{ name = "sur", options = { time_limit_s = inf } }'), ["time_limit_s"]),
    (lambda t: _plan(t, options={"time_limit_s": math.inf}), ["time_limit_s"]),
    (lambda t: _plan(t, options={"time_limit_s": math.nan}), ["time_limit_s", "is not a finite number"]),
]


@pytest.mark.parametrize("argv, words", NON_FINITE)
def test_nan_and_inf_are_refused_from_every_source(tmp_path, capsys, argv, words):
    _refused(argv(tmp_path), tmp_path, capsys, words)


def test_nan_and_inf_are_refused_by_the_python_api_too():
    for value in (math.nan, math.inf):
        with pytest.raises(ProblemError, match="x1_min"):
            formulations.build("egerstedt", x1_min=value)


RELATIVE = ["..x:y", ".x:y", "x..y:z", "x:y:z", "x:y.z"]


def test_only_absolute_module_paths_are_module_paths():
    assert all(not is_module_path(path) for path in RELATIVE)
    assert is_module_path("plugins_for_tests:small_problem") and is_module_path("a.b_c.d:Solver")


PATH_WORDS = ["'..x:", "is not an absolute module:attribute path"]
SPECS = [
    lambda t: _cli(t, scenario="..x:y"),
    lambda t: _cli(t, solver="..x:Y"),
    lambda t: ["show", "..x:y"],
    lambda t: ["solve", "--scenario", "..x:y", "--solver", "sur"],
    lambda t: ["solve", "--problem", "egerstedt", "--solver", "..x:Y"],
    lambda t: _toml(t, scenario='"..x:y"'),
    lambda t: _toml(t, scenario='{ name = "..x:y" }'),
    lambda t: _toml(t, scenario='"..x:y"', key="problems"),
    lambda t: _toml(t, solver='"..x:Y"'),
    lambda t: _toml(t, solver='{ name = "..x:Y" }'),
    lambda t: _plan(t, scenario="..x:y"),
    lambda t: _plan(t, solver="..x:Y"),
]


@pytest.mark.parametrize("argv", SPECS)
def test_a_relative_module_path_is_a_usage_error_from_every_source(tmp_path, capsys, argv):
    _refused(argv(tmp_path), tmp_path, capsys, PATH_WORDS)


def test_a_relative_module_path_is_exit_2_on_the_real_command_line(tmp_path):
    for argv in (_cli(tmp_path, scenario="..x:y"), _toml(tmp_path, solver='"..x:Y"')):
        proc = run_cli(*argv)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert PATH_WORDS[1] in proc.stderr
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- an option that takes inf
def test_an_option_annotated_float_or_inf_takes_inf_from_every_source_and_never_nan(tmp_path, capsys):
    assert convert("inf", FloatOrInf, "v") == math.inf and convert(-math.inf, "FloatOrInf", "v") == -math.inf
    assert convert(2, "FloatOrInf | None", "v") == 2.0
    refused = r"nan is not a finite number \(NaN is refused\)|'nan' is not a valid FloatOrInf"
    for nan in ("nan", math.nan):
        with pytest.raises(ValueError, match=refused):
            convert(nan, FloatOrInf, "v")
    argv = _cli(tmp_path, scenario=f"{UNBOUNDED}[v_max_mps=inf]", solver="fixed[mode=up]")
    args = cli._parser().parse_args(argv)
    args.argv = argv
    from_cli = cli._plan(args)  # the command line's checks, nothing written
    assert from_cli.cases[0].scenario_options == {"v_max_mps": math.inf}
    suite = tmp_path / "suite.toml"
    suite.write_text(
        f'[[matrix]]\nscenarios = [{{ name = "{UNBOUNDED}", options = {{ v_max_mps = inf }} }}]\n'
        'solvers = ["fixed[mode=up]"]\n'
    )
    from_toml = RunPlan.of_suite(load_suite(suite), tmp_path / "folder")
    assert [c.run_id for c in from_toml.cases] == [c.run_id for c in from_cli.cases]  # one case, one identity
    (tmp_path / "folder").mkdir()
    from_toml.write()
    resumed = RunPlan.read(tmp_path / "folder")  # inf is stored as Python's JSON writes it
    assert resumed.cases == from_toml.cases and resumed.cases[0].scenario_options["v_max_mps"] == math.inf
    _refused(_cli(tmp_path, scenario=f"{UNBOUNDED}[v_max_mps=nan]"), tmp_path, capsys, ["v_max_mps"])


# ----------------------------------------------------------------------------- one case limit
def _over_the_limit_suite(tmp_path: Path) -> Path:
    solvers = ", ".join(f'"sur[max_iter={i}]"' for i in range(1, 12))
    path = tmp_path / "big.toml"
    path.write_text(f'repetitions = 10000\n[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = [{solvers}]\n')
    return path


def test_a_suite_over_the_case_limit_is_refused_at_once_from_every_source(tmp_path, capsys):
    start = time.monotonic()
    out = ["--out", str(tmp_path / "out"), "--no-report"]
    solvers = [arg for i in range(1, 12) for arg in ("--solver", f"sur[max_iter={i}]")]
    words = ["110,000 cases", "benchmark.plan.MAX_CASES"]
    _refused(["run", "--scenario", "egerstedt", *solvers, "--repetitions", "10000", *out], tmp_path, capsys, words)
    _refused(["run", "--config", str(_over_the_limit_suite(tmp_path)), *out], tmp_path, capsys, words)
    assert time.monotonic() - start < 30  # refused before the cases are made, not after
    assert not (tmp_path / "out").exists()
    folder = tmp_path / "folder"
    folder.mkdir()
    case = json.dumps({"scenario": "egerstedt", "solver": "sur"})
    text = '{"suite": "s", "cases": [\n' + ",\n".join([case] * (MAX_CASES + 1)) + "\n]}\n"
    (folder / "plan.json").write_text(text)
    _refused(["run", "--resume", str(folder)], tmp_path, capsys, ["at most 100,000 cases", "MAX_CASES"])


def test_cases_that_solvers_expand_to_count_against_the_limit_too(tmp_path, monkeypatch):
    monkeypatch.setattr(plan_module, "MAX_CASES", 5)
    suite = parse_suite('repetitions = 2\n[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = ["fixed"]\n', "x")
    with pytest.raises(SuiteError, match=r"expands to 6 cases .*fixed runs once per mode"):
        RunPlan.of_suite(suite, tmp_path / "out")  # declares 2, expands to 3 modes x 2 seeds
    assert not (tmp_path / "out").exists()


def test_a_plan_of_the_case_limit_is_written_and_resumed(tmp_path):
    """The limit a suite is refused at is one its plan can be resumed at: MAX_CASES cases (the
    cheapest, egerstedt x sur), written as ``run`` writes them, read back as ``--resume`` does."""
    solvers = ", ".join(f'"sur[max_iter={i}]"' for i in range(1, 11))
    suite = parse_suite(f'repetitions = 10000\n[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = [{solvers}]\n', "big")
    plan = RunPlan.of_suite(suite, tmp_path)
    assert len(plan.cases) == MAX_CASES
    plan.write()
    size = (tmp_path / "plan.json").stat().st_size
    assert 4_000_000 < size < MAX_PLAN_BYTES // 4  # over the 4 MB of other input files, well within its own limit
    resumed = RunPlan.read(tmp_path)
    assert resumed.cases == plan.cases and resumed.suite.repetitions == 10_000


def test_a_plan_that_could_not_be_read_back_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setattr(plan_module, "MAX_PLAN_BYTES", 3_000)
    suite = parse_suite('repetitions = 30\n[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = ["sur"]\n', "x")
    with pytest.raises(SuiteError, match=r"its plan would be [\d,]+ bytes, more than --resume reads"):
        RunPlan.of_suite(suite, tmp_path / "out")
    text = f'description = "{"x" * 20_000}"\n[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = ["sur"]\n'
    long = parse_suite(text, "x")
    with pytest.raises(SuiteError, match="description: must be a string of at most"):
        RunPlan.of_suite(long, tmp_path / "out")  # --resume would refuse it
    assert not (tmp_path / "out").exists()


def test_a_plan_is_one_case_per_line_and_json_without_nan(tmp_path):
    plan = RunPlan.of_suite(parse_suite('[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = ["fixed"]\n', "x"), tmp_path)
    lines = plan.text().splitlines()
    cases = [json.loads(line.rstrip(",")) for line in lines if line.startswith('{"scenario"')]
    assert [Case(**c) for c in cases] == plan.cases and len(cases) == 3
    assert json.loads(plan.text(), parse_constant=lambda name: pytest.fail(f"{name} in a plan"))
