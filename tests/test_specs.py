"""Specs read once: a solver spec becomes one SolverSpec where it enters (command line, suite table,
plan, case.json) and everything downstream reads it; the problem and the solver are built once per
process that needs them, and the report draws from what the run stored."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import formulations
import miocp_bench.cli as cli
import reports.scenario
import solvers
from benchmark.planning.plan import RunPlan
from benchmark.planning.suite import SuiteError, check_solver_spec, parse_suite
from benchmark.run import runner, worker
from benchmark.run.executor import InProcessExecutor
from benchmark.run.runner import Case, expand
from formulations.registry import Scenario
from formulations.spec import ScenarioSpec, Spec, SpecError
from solvers import SolverSpec
from solvers.backends.sur import SurSolver
from solvers.base import Solver
from solvers.mpc.fast_mpc import part_settings


@pytest.fixture
def counts(monkeypatch) -> dict[str, int]:
    """How often this process builds a scenario's problem, constructs ``sur`` and compiles it."""
    seen = {"build": 0, "construct": 0, "compile": 0}
    build, init, compile_ = Scenario.build, Solver.__init__, SurSolver.compile

    def counted(name, original):
        def call(*args, **kwargs):
            if name != "construct" or isinstance(args[0], SurSolver):  # the default suite reads logic too
                seen[name] += 1
            return original(*args, **kwargs)

        return call

    monkeypatch.setattr(Scenario, "build", counted("build", build))
    monkeypatch.setattr(Solver, "__init__", counted("construct", init))
    monkeypatch.setattr(SurSolver, "compile", counted("compile", compile_))
    monkeypatch.setattr(runner, "PROBLEMS", {})
    reports.scenario._built_info.cache_clear()
    return seen


class _Exploding(Solver):
    """A plugin whose constructor fails in its own code."""

    name = "exploding"

    def __init__(self, **options):
        raise RuntimeError("boom")

    def compile(self, problem):
        raise AssertionError("never constructed")


# ----------------------------------------------------------------------------- one spec, every form
def test_a_solver_spec_holds_every_form_of_its_options():
    spec = SolverSpec.parse("sur[nlp=ipopt,max_iter=3000]")
    assert (spec.name, spec.options, spec.given) == ("sur", {"nlp": "ipopt"}, {"nlp": "ipopt", "max_iter": "3000"})
    assert spec.typed.nlp == "ipopt" and spec.typed.max_iter == 3000
    assert spec.label == "sur[nlp=ipopt]" and spec.options_json == '{"nlp": "ipopt"}'
    assert SolverSpec.of("sur", {"nlp": "ipopt"}) == spec  # a suite's table, the same configuration
    assert SolverSpec.parse("sur[preset=fast]") == SolverSpec.parse("sur") != spec
    assert SolverSpec.parse("bnb[tol=1e-6]").label == "bnb[tol=1e-06]"  # as compare names the configuration
    name, options = spec  # it unpacks as the pairs it replaces
    assert (name, options) == ("sur", {"nlp": "ipopt"})


def test_refused_options_and_broken_plugins_keep_their_spelling_and_say_why():
    refused = SolverSpec.parse("sur[max_iter=many]")
    assert refused.options == {"max_iter": "many"} and refused.typed is None and not refused.broken
    assert refused.options_json == '{"max_iter": "many"}'
    with pytest.raises(solvers.SolverError, match="max_iter"):
        refused.solver()
    with pytest.raises(SuiteError, match="--solver: sur: option max_iter='many'"):
        check_solver_spec("sur[max_iter=many]", "--solver")
    broken = check_solver_spec(SolverSpec.of(_Exploding), "--solver")  # its runs are error rows, not a usage error
    assert broken.broken and broken.name == "exploding" and broken.options_json == "{}"
    with pytest.raises(solvers.PluginError, match="failed to construct: RuntimeError: boom"):
        broken.solver()
    with pytest.raises(solvers.SolverError, match="malformed|is not NAME"):
        SolverSpec.parse("sur[nlp=ipopt")


def test_the_spec_syntax_and_its_writers_have_one_home():
    spec = Spec.parse("egerstedt[n_intervals=20,x1_min=0.5]", "scenario")
    assert spec == Spec("egerstedt", {"n_intervals": "20", "x1_min": "0.5"})
    assert spec.label == "egerstedt[n_intervals=20,x1_min=0.5]"
    assert spec.options_json == '{"n_intervals": "20", "x1_min": "0.5"}'
    with pytest.raises(SpecError):
        Spec.parse("egerstedt[n_intervals]", "scenario")
    checked = formulations.get("egerstedt").check_options(spec.options)
    assert ScenarioSpec("egerstedt", checked).options_json == '{"n_intervals": 20, "x1_min": 0.5}'


def test_the_compiled_solver_reads_the_options_it_was_given_without_a_second_copy():
    """``sur[nlp=ipopt]``: the NLP part solves with the spec's own typed options, no rename."""
    spec = SolverSpec.parse("sur[nlp=ipopt,warm_start=shift,jit=off]")
    compiled = spec.solver().compile(formulations.build("egerstedt", n_intervals=10))
    assert part_settings(compiled.mpc.parts[0]) == spec.typed and compiled.nlp_solver == "ipopt"


def test_a_plan_read_back_reads_each_distinct_solver_spec_once(tmp_path, counts):
    suite = parse_suite('[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = ["sur", "cia"]\n', "x")
    RunPlan.of_suite(suite.select(repetitions=3), tmp_path).write()
    counts.update(construct=0, build=0)
    plan = RunPlan.read(tmp_path)
    assert len(plan.cases) == 6 and counts["construct"] == 1  # sur's three cases: one spec
    assert all(case.solver_spec.name == case.solver for case in plan.cases)
    assert counts["construct"] == 1 and counts["build"] == 0


# ----------------------------------------------------------------------------- built once per process
RUN = ["run", "--scenario", "nsb_static", "--solver", "sur", "--quiet"]


def test_an_in_process_run_builds_the_problem_and_the_solver_once(tmp_path, counts, monkeypatch):
    """Plan, run and report in one process: one problem, one solver, one compile."""
    monkeypatch.setattr(cli, "_executor", lambda args: InProcessExecutor())
    assert cli.main([*RUN, "--out", str(tmp_path / "out")]) == 0
    assert counts == {"build": 1, "construct": 1, "compile": 1}
    assert (tmp_path / "out" / "report.html").exists()


def test_a_run_with_the_default_executor_builds_once_in_the_suite_process(tmp_path, counts):
    """The suite process builds the problem and constructs the solver once, for the plan; the
    worker runs it; the report reads what the run recorded and builds nothing."""
    out = tmp_path / "out"
    assert cli.main([*RUN, "--out", str(out)]) == 0
    assert counts == {"build": 1, "construct": 1, "compile": 0}
    recorded = json.loads((out / "metadata.json").read_text())["scenarios"]["nsb_static"]
    assert recorded["complete"] and recorded["safe_distance_m"] > 0 and recorded["obstacles"]
    assert cli.main(["report", str(out)]) == 0
    assert counts["build"] == 1  # the report drew from the record


def test_a_worker_constructs_the_solver_once_and_uses_a_prebuilt_problem(tmp_path, counts):
    (case,) = expand(["egerstedt"], ["sur[jit=off]"], "open_loop")
    (tmp_path / "case.json").write_text(json.dumps({k: getattr(case, k) for k in case.__dataclass_fields__}))
    counts.update(build=0, construct=0)
    assert worker.run_folder(tmp_path) == 0
    assert counts == {"build": 0, "construct": 1, "compile": 1}  # the problem of the plan, as a forked run's
    runner.PROBLEMS.clear()
    assert worker.run_folder(tmp_path) == 0
    assert counts == {"build": 1, "construct": 2, "compile": 2}
    assert json.loads((tmp_path / "row.json").read_text())["status"] == "ok"


def test_a_pickled_case_holds_its_fields_only():
    import pickle

    (case,) = expand(["egerstedt"], ["sur"])
    assert case.solver_spec.typed is not None
    copy = pickle.loads(pickle.dumps(case))
    assert copy == case and "solver_spec" not in copy.__dict__ and copy.run_id == case.run_id


def test_the_report_builds_the_problem_only_for_a_folder_without_records(tmp_path, counts, monkeypatch):
    monkeypatch.setattr(cli, "_executor", lambda args: InProcessExecutor())
    out = tmp_path / "out"
    assert cli.main([*RUN, "--mode", "open_loop", "--no-report", "--out", str(out)]) == 0
    path = Path(out / "metadata.json")
    written = json.loads(path.read_text())
    path.write_text(json.dumps({k: v for k, v in written.items() if k != "scenarios"}))  # an earlier version's
    before = counts["build"]
    assert cli.main(["report", str(out)]) == 0
    assert counts["build"] == before + 1
    stored = reports.scenario.scenario_info("nsb_static", "{}", written["scenarios"]["nsb_static"])
    built = reports.scenario.scenario_info("nsb_static", "{}")
    assert (stored.safe_distance_m, stored.obstacles, stored.mode_descriptions, stored.description) == (
        built.safe_distance_m,
        built.obstacles,
        built.mode_descriptions,
        built.description,
    )
    t_s = [0.0, 0.5, 3.0]
    assert stored.reference(t_s) == pytest.approx(built.reference(t_s), abs=1e-12)


def test_a_case_made_elsewhere_reads_its_specs_from_its_fields():
    case = Case("egerstedt", "sur", {"max_iter": "500"}, "open_loop")
    assert case.solver_spec.typed.max_iter == 500 and case.solver_spec.options == {"max_iter": "500"}
    assert case.scenario_spec == ScenarioSpec("egerstedt", {}) and case.scenario_label == "egerstedt"
