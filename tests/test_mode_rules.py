"""A problem's mode rules (dwell times, up-time budgets, transitions, forbidden times): declared once,
honoured by cia, counted on every applied plan (``mode_violations``), so SUR is seen to break them."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from test_switched_lq import plan_cost

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import open_loop
from benchmark.store.storage import ResultsStore, load_results
from benchmark.tables import markdown_table
from formulations.mode_rules import ModeRules, count_violations, linear_rows
from formulations.problem import ProblemError
from tests_helpers import folder_without


def egerstedt(**rules):
    """Egerstedt (one group "mode": mode_1, mode_2, mode_3; dt = 0.025 s) with the given rules."""
    problem = formulations.build("egerstedt")
    return problem.with_changes(mode_rules=ModeRules(**rules))


def plan(problem, modes):
    return np.array([problem.modes_to_w([m]) for m in modes])


@pytest.mark.parametrize(
    "rules, message",
    [
        ({"min_up_s": -1.0}, "min_up_s: expected durations >= 0"),
        ({"max_up_s": [0.1, 0.2]}, "max_up_s: expected one number or one per mode"),
        ({"min_down_s": {"nowhere": 1.0}}, "min_down_s: 'nowhere' names no mode"),
        ({"allowed_transitions": {"other": [[1]]}}, "unknown group 'other'"),
        ({"allowed_transitions": {"mode": [[1, 0], [0, 1]]}}, r"expected 3 x 3 booleans"),
        ({"forbidden": [("mode_1", 0.5)]}, r"forbidden\[0\]: expected \(mode, t_start_s, t_end_s\)"),
        ({"forbidden": [("mode_1", 0.5, 0.1)]}, r"t_start_s <= t_end_s"),
    ],
)
def test_bad_rules_are_refused_naming_the_field(rules, message):
    with pytest.raises(ProblemError, match=message):
        egerstedt(**rules)


def test_each_kind_of_violation_is_counted_by_its_definition():
    problem = egerstedt()
    names = problem.mode_groups[0].modes
    assert problem.mode_groups[0].name == "mode" and names == ("mode_1", "mode_2", "mode_3")
    # runs of mode_1 x2 (0.05 s), mode_2 x1 (0.025 s), mode_3 x10 (0.25 s), mode_2 x3, mode_1 to the end (0.6 s)
    modes = [0, 0, 1] + [2] * 10 + [1] * 3 + [0] * 24
    count = lambda **rules: count_violations(problem.with_changes(mode_rules=ModeRules(**rules)), plan(problem, modes))  # noqa: E731
    assert (
        count(min_up_s=0.06)["min_up"] == 2
    )  # m1's first run and m2's first; m2 x3 lasts 0.075; the end run is exempt
    assert count(min_up_s={"mode_3": 0.3})["min_up"] == 1
    assert count(max_up_s=0.3)["max_up"] == 1  # the last run, 0.6 s: the end of the plan does not exempt it
    assert count(min_down_s={"mode_2": 0.3})["min_down"] == 1  # m2 off for 0.25 s between its runs
    assert count(total_max_up_s={"mode_1": 0.6})["total_max_up"] == 1  # 0.65 s in m1
    no_back = [[1, 1, 1], [0, 1, 1], [1, 1, 1]]  # never m2 -> m1
    assert count(allowed_transitions={"mode": no_back})["transition"] == 1
    assert count(forbidden=[("mode_3", 0.1, 0.2)])["forbidden"] == 4  # intervals with midpoints in [0.1, 0.2]
    assert sum(count(min_up_s=0.0, max_up_s=10.0).values()) == 0
    previous = count_violations(
        problem.with_changes(mode_rules=ModeRules(min_up_s=0.06)), plan(problem, modes), previous=[0]
    )
    assert previous["min_up"] == 1  # the first run continues the previous mode: its past is unknown


def test_sur_is_seen_to_break_a_dwell_time_that_cia_keeps():
    problem = egerstedt(min_up_s=0.1)  # four intervals
    rows = {}
    for name in ("sur", "cia"):
        compiled = solvers.create(name, nlp="ipopt") if name == "sur" else solvers.create(name)
        rows[name] = metrics(problem, open_loop(problem, compiled.compile(problem)))
    assert rows["sur"]["mode_violations"] > 0
    assert rows["cia"]["mode_violations"] == 0
    assert rows["cia"]["switches"] <= rows["sur"]["switches"]


def test_cia_keeps_forbidden_times_and_transitions():
    no_m3_early = [("mode_3", 0.0, 0.5)]
    no_m1_to_m2 = {"mode": [[1, 0, 1], [1, 1, 1], [1, 1, 1]]}
    problem = egerstedt(forbidden=no_m3_early, allowed_transitions=no_m1_to_m2)
    sol = solvers.create("cia").compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok"
    assert count_violations(problem, sol.w) == dict.fromkeys(count_violations(problem, sol.w), 0)
    assert not sol.w[:20, 2].any()  # m3 off on every interval with its midpoint before 0.5 s


def test_problems_without_rules_count_nothing_and_tables_hide_the_column():
    problem = formulations.build("egerstedt")
    row = metrics(problem, open_loop(problem, solvers.create("sur", nlp="ipopt").compile(problem)))
    assert row["mode_violations"] == 0
    rows = pd.DataFrame([{"scenario": "s", "solver": "sur", "max_violation": 0.0, "mode_violations": 0}])
    assert "mode_violations" not in markdown_table(rows)
    assert "mode_violations" in markdown_table(rows.assign(mode_violations=3))


def test_a_folder_written_before_the_column_existed_reads_and_resumes(tmp_path):
    """Results folders written before 0.3.0 have no mode_violations: they read with it empty and take new rows."""
    row = {"problem": "p", "scenario": "s", "solver": "sur", "status": "ok", "cost": 1.0, "run_id": "a"}
    folder_without(tmp_path, row, "mode_violations")
    old = load_results(tmp_path)
    assert old["mode_violations"].isna().all() and old["cost"].tolist() == [1.0]
    with ResultsStore(tmp_path) as store:
        store.append(
            {"problem": "p", "scenario": "s", "solver": "cia", "status": "ok", "mode_violations": 2, "run_id": "b"}
        )
    both = load_results(tmp_path)
    assert both["mode_violations"].isna().tolist() == [True, False] and int(both["mode_violations"].iloc[1]) == 2


# --------------------------------------------------------------------------- exact methods: the rules as rows
def _rows_hold(problem, w) -> bool:
    return all(
        lower - 1e-9 <= sum(c * w[k, j] for (k, j), c in coefficients.items()) <= upper + 1e-9
        for coefficients, lower, upper in linear_rows(problem)
    )


@pytest.mark.parametrize("seed", range(6))
def test_the_linear_rows_hold_exactly_on_the_plans_that_keep_the_rules(seed):
    """The rows of the exact methods and the metrics' count agree on every binary plan (no previous
    mode, forbidden windows aside: those are bounds)."""
    rng = np.random.default_rng(seed)
    base = formulations.build("switched_lq", n_intervals=7, n_modes=3, seed=seed)
    dt = base.dt_s
    rules = ModeRules(
        min_up_s=float(rng.integers(0, 4)) * dt,
        min_down_s={"b2": float(rng.integers(0, 4)) * dt},
        max_up_s={"b1": float(rng.integers(1, 5)) * dt},
        total_max_up_s={"b3": float(rng.integers(1, 6)) * dt},
        allowed_transitions={"input": rng.integers(0, 2, (3, 3)).astype(bool)},
    )
    problem = base.with_changes(mode_rules=rules)
    kept = 0
    for modes in itertools.product(range(3), repeat=7):  # every plan: both directions are tested
        w = plan(problem, modes)
        keeps = sum(count_violations(problem, w).values()) == 0
        assert _rows_hold(problem, w) == keeps, modes
        kept += keeps
    assert 0 < kept < 3**7


def _keeps(modes, dt) -> bool:
    """The rules of the test below, checked directly: b1 (0) never before 0.5 s, runs of b2 (1)
    that end early last >= 2 intervals, never b3 (2) -> b1 (0)."""
    for k, m in enumerate(modes):
        if m == 0 and (k + 0.5) * dt <= 0.5:
            return False
        if k and modes[k - 1] == 2 and m == 0:
            return False
    runs = [(m, len(list(g))) for m, g in itertools.groupby(modes)]
    return all(not (m == 1 and length < 2) for m, length in runs[:-1])


def test_bnb_and_scip_find_the_optimum_under_the_rules_that_enumeration_finds():
    base = formulations.build("switched_lq", n_intervals=6, horizon_s=1.5, seed=2)
    dt = base.dt_s
    rules = ModeRules(min_up_s={"b2": 2 * dt}, forbidden=[("b1", 0.0, 0.5)],
                      allowed_transitions={"input": [[1, 1, 1], [1, 1, 1], [0, 1, 1]]})  # fmt: skip
    problem = base.with_changes(mode_rules=rules)
    free_best = min(plan_cost(problem, m, "rk4") for m in itertools.product(range(3), repeat=6))
    best = min(plan_cost(problem, m, "rk4") for m in itertools.product(range(3), repeat=6) if _keeps(m, dt))
    assert best > free_best + 1e-6  # the rules bind
    for name in ("bnb", "scip"):
        if not solvers.availability(name):
            continue
        sol = solvers.create(name).compile(problem).solve(problem.x0, 0.0, problem.p_default)
        modes = tuple(int(np.argmax(row)) for row in sol.w)
        assert sol.status == "ok" and _keeps(modes, dt), (name, modes)
        assert plan_cost(problem, modes, "rk4") == pytest.approx(best, rel=1e-6), name
