"""Problem fingerprints: the same in every process for one build, and what changes which part;
the results column (error rows empty, older folders read with it empty), and the lines compare
makes of two fingerprints."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import casadi as ca
import pandas as pd
import pytest

import formulations
from benchmark.analysis.problem_changes import difference, mixed_lines
from benchmark.run.runner import Case, run_case
from benchmark.store.metadata import problem_fingerprints
from benchmark.store.storage import ResultsStore, load_results
from formulations import PathConstraint, Problem
from formulations.fingerprint import fingerprinted_as, problem_fingerprint, split_fingerprint
from formulations.mode_rules import ModeRules
from tests_helpers import folder_without, switch_problem

ROOT = Path(__file__).resolve().parents[1]
BUILDS = (("nsb_static", 0), ("nsb_crossing_3", 0), ("lotka_volterra_dwell", 0), ("switched_lq", 3))
"""Scenarios with an environment and rule, a fleet's supervisor, mode rules, and a seeded one."""


def _fingerprints() -> list[str]:
    return [problem_fingerprint(formulations.get(name).build({}, seed=seed)) for name, seed in BUILDS]


def test_two_builds_give_one_fingerprint_in_this_process_and_in_fresh_ones():
    here = _fingerprints()
    assert all(re.fullmatch(r"[0-9a-f]{12}-[0-9a-f]{12}", f) for f in here)
    assert here == _fingerprints() and len(set(here)) == len(here)
    code = (
        "import json, formulations\n"
        "from formulations.fingerprint import problem_fingerprint\n"
        f"print(json.dumps([problem_fingerprint(formulations.get(n).build({{}}, seed=s)) for n, s in {BUILDS!r}]))"
    )
    for hash_seed in ("1", "2"):  # another string-hash randomisation: nothing may depend on it (or on id())
        env = {**os.environ, "PYTHONHASHSEED": hash_seed, "PYTHONPATH": str(ROOT)}
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout) == here


def _parts(problem: Problem) -> tuple[str, str]:
    return split_fingerprint(problem_fingerprint(problem))


def test_another_seed_changes_the_numbers_another_grid_the_structure():
    lq = formulations.get("switched_lq")
    base = _parts(lq.build({}, seed=0))
    other_seed = _parts(lq.build({}, seed=1))
    assert other_seed[0] == base[0] and other_seed[1] != base[1]
    finer = _parts(lq.build({"n_intervals": 30}, seed=0))
    assert finer[0] != base[0]
    assert _parts(lq.build({"n_modes": 4}, seed=0))[0] != base[0]


def _problem(
    a: float = 3.5, b: float = 4.5, weight: float = 10.0, cost=lambda x: x**2, end=False, **changes
) -> Problem:
    """The switch problem with x' = b - a x (mode up) or -a x (down) from x0 = 0.5, a soft bound of x
    at 2 (slack weight ``weight``), ``cost(x)``, with ``end`` a terminal constraint x >= -1: small
    enough to vary by hand."""

    def written_with(x):
        return dict(
            mode_dynamics=[b - a * x, -(a * x)],
            stage_cost=cost(x),
            path_constraints=[PathConstraint("below_two", 2.0 - x, soft=True, slack_weight=weight)],
            terminal_constraints=[PathConstraint("end", x + 1.0)] if end else [],
        )

    fields = dict(x0=[0.5], x_lb=-5.0, x_ub=5.0, horizon_s=1.0, n_intervals=10)
    return switch_problem("tiny", written_with, **{**fields, **changes})


def test_what_changes_the_numbers_and_what_the_structure():
    base = _parts(_problem())
    numbers_only = {
        "a constant in the dynamics": _problem(b=5.5),
        "x0": _problem(x0=[0.25]),
        "a bound": _problem(x_ub=6.0),
        "the horizon": _problem(horizon_s=2.0),
        "a slack weight": _problem(weight=20.0),
    }
    for what, problem in numbers_only.items():
        structure, numbers = _parts(problem)
        assert structure == base[0] and numbers != base[1], what
    # optional parts: their presence is structure, their values numbers
    pairs = [
        (_problem(t_final_s=3.0), _problem(t_final_s=4.0)),
        (_problem(max_switches=3), _problem(max_switches=4)),
        (_problem(mode_rules=ModeRules(min_up_s=0.2)), _problem(mode_rules=ModeRules(min_up_s=0.3))),
    ]
    for one, other in pairs:
        assert _parts(one)[0] == _parts(other)[0] and _parts(one)[1] != _parts(other)[1]
    structure_changes = {
        "a state's name": _problem(state_names=["y"]),
        "the grid": _problem(n_intervals=20),
        "the integrator": _problem(integrator="rk4"),
        "the plant's substeps": _problem(plant_substeps=2),
        "an operation": _problem(cost=ca.sin),
        "a constraint more": _problem(end=True),
        "mode rules at all": _problem(mode_rules=ModeRules(min_up_s=0.2)),
    }
    for what, problem in structure_changes.items():
        assert _parts(problem)[0] != base[0], what
    # neither the description nor the report's metadata is part of the problem
    assert _parts(_problem(description="other words", metadata={"reference": 1.0})) == base


def test_numbers_are_counted_by_use_so_equal_numbers_do_not_change_the_structure():
    """CasADi keeps one node for two equal numbers (3 and 3 here): counted by use, the operations are
    the same as with two different numbers, and only the numbers part tells them apart."""
    differ, equal = _parts(_problem(a=3.0, b=5.0)), _parts(_problem(a=3.0, b=3.0))
    assert differ[0] == equal[0] and differ[1] != equal[1]


class _World:
    def __init__(self, radius_m: float, predictor: str = "static"):
        self.radius_m, self.predictor = radius_m, predictor

    def measure(self, t_s, x, memory):
        return []

    def truth(self, t_s, x):
        return []


def _rule(limit_m: float):
    def rule(problem, x, p, t_s):
        return [0 if x[0] < limit_m else 1]

    return rule


def test_the_environment_and_rule_count_by_what_they_hold():
    base = _parts(_problem(environment=_World(1.5), rule=_rule(1.0)))
    radius = _parts(_problem(environment=_World(2.0), rule=_rule(1.0)))
    limit = _parts(_problem(environment=_World(1.5), rule=_rule(1.2)))
    predictor = _parts(_problem(environment=_World(1.5, "constant_velocity"), rule=_rule(1.0)))
    assert radius[0] == base[0] and radius[1] != base[1]
    assert limit[0] == base[0] and limit[1] != base[1]  # a number in the rule's closure
    assert predictor[0] != base[0]
    world = _World(1.5)
    world.me = world  # a cycle is read once
    assert _parts(_problem(environment=world))[0] == _parts(_problem(environment=world))[0]


def _moved(cls: type, module: str) -> type:
    """``cls`` as if its code lived in ``module``: a copy of the class defined there."""
    return type(cls.__name__, (cls,), {"__module__": module, "__qualname__": cls.__qualname__})


def test_a_class_or_rule_that_moved_keeps_its_problems_fingerprints_under_its_stable_name():
    here = _parts(_problem(environment=_World(1.5), rule=_rule(1.0)))
    moved = _moved(_World, "elsewhere.worlds")
    assert _parts(_problem(environment=moved(1.5), rule=_rule(1.0)))[0] != here[0]  # the module is part of the kind
    stable = fingerprinted_as(f"{_World.__module__}.{_World.__qualname__}")(_moved(_World, "elsewhere.worlds"))
    assert _parts(_problem(environment=stable(1.5), rule=_rule(1.0))) == here
    assert _parts(_problem(environment=_moved(stable, "elsewhere.subclass")(1.5)))[0] != here[0]  # not inherited
    rule = _rule(1.0)
    renamed = fingerprinted_as(f"{rule.__module__}.{rule.__qualname__}")(_rule(1.0))
    renamed.__module__ = "elsewhere.rules"
    assert _parts(_problem(environment=_World(1.5), rule=renamed)) == here


def test_the_nsb_scenarios_name_their_world_and_rule_as_before_the_library_moved():
    import formulations.library.nsb.paper as paper
    from formulations.fingerprint import _kind, _name

    problem = formulations.build("nsb_static")
    assert _kind(problem.environment) == "formulations.nsb_paper.NsbWorld"
    assert _name(paper.logic_rule) == "formulations.nsb_paper.logic_rule"
    assert _kind(formulations.build("nsb_crossing_3").environment) == "formulations.nsb_field.FieldWorld"


def test_a_changed_copy_gets_its_own_fingerprint():
    problem = _problem()
    first = problem_fingerprint(problem)
    assert problem_fingerprint(problem) == first
    assert problem_fingerprint(problem.with_changes(x0=[0.75])) != first


def test_an_error_row_has_an_empty_fingerprint_and_an_ok_row_the_problems():
    failed, _ = run_case(Case("switched_lq", "sur", {}, "open_loop", 0, {"n_states": 0}))
    assert failed["status"] == "error" and failed["problem_fingerprint"] == ""
    row, _ = run_case(Case("switched_lq", "sur", {}, "open_loop", 2, {"n_intervals": 4}))
    expected = problem_fingerprint(formulations.get("switched_lq").build({"n_intervals": 4}, seed=2))
    assert row["status"] == "ok" and row["problem_fingerprint"] == expected


def test_a_folder_written_before_the_column_existed_reads_and_resumes(tmp_path):
    row = {"problem": "p", "scenario": "s", "solver": "sur", "status": "ok", "cost": 1.0, "run_id": "a"}
    folder_without(tmp_path, row, "problem_fingerprint")
    assert load_results(tmp_path)["problem_fingerprint"].tolist() == [""]
    with ResultsStore(tmp_path) as store:
        row = {"problem": "p", "scenario": "s", "solver": "cia", "status": "ok", "run_id": "b"}
        store.append({**row, "problem_fingerprint": "a" * 12 + "-" + "b" * 12})
    both = load_results(tmp_path)
    assert both["problem_fingerprint"].tolist() == ["", "a" * 12 + "-" + "b" * 12]
    assert pd.read_csv(tmp_path / "results.csv", keep_default_na=False)["problem_fingerprint"].tolist() == [
        "",
        "a" * 12 + "-" + "b" * 12,
    ]
    assert problem_fingerprints(both) == {"s": {"": "a" * 12 + "-" + "b" * 12}}  # no seed given: ""


@pytest.mark.parametrize(
    ("after", "said"),
    [
        ("s0s0s0s0s0s0-n1n1n1n1n1n1", "structure same, numbers differ"),
        ("s1s1s1s1s1s1-n0n0n0n0n0n0", "structure differs, numbers same"),
        ("s1s1s1s1s1s1-n1n1n1n1n1n1", "structure and numbers differ"),
        ("s0s0s0s0s0s0-n0n0n0n0n0n0", "same problem"),
    ],
)
def test_what_two_fingerprints_differ_in(after, said):
    assert difference("s0s0s0s0s0s0-n0n0n0n0n0n0", after) == said


def test_runs_of_one_instance_on_two_problems_within_a_folder_are_named():
    rows = pd.DataFrame(
        {
            "problem": "p",
            "scenario": ["s", "s", "t", "t"],
            "scenario_options": "{}",
            "solver": ["sur", "cia", "sur", "cia"],
            "options": "{}",
            "mode": "open_loop",
            "seed": 0,
            "status": "ok",
            "problem_fingerprint": ["aa-11", "aa-22", "bb-11", "bb-11"],
        }
    )
    assert mixed_lines(rows, "night") == [
        "problem changed: s ran different problems within night (runs of 1 instance: structure same, numbers differ)"
    ]


def test_the_report_notes_a_section_whose_runs_solved_different_problems(tmp_path):
    import reports

    base = {"problem": "toy", "scenario": "toy", "mode": "open_loop", "seed": 0, "status": "ok", "cost": 1.0}
    with ResultsStore(tmp_path) as store:
        for solver, fingerprint in (("a", "aa-11"), ("b", "bb-11")):
            store.append({**base, "solver": solver, "problem_fingerprint": fingerprint, "run_id": solver})
    html = reports.render(tmp_path).read_text(encoding="utf-8")
    assert "problem changed: toy ran different problems within this folder" in html
    assert "structure differs, numbers same" in html
