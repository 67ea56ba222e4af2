"""Metrics on trajectories with known values, and the results store (atomic, appending, contract)."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pytest

import formulations
import solvers
from benchmark.run.executor import run_cases
from benchmark.run.metrics import metrics
from benchmark.run.runner import Case
from benchmark.run.simulate import closed_loop, open_loop, worst_status
from benchmark.store.storage import RESULT_COLUMNS, ResultsStore, check_folder, load_results
from tests_helpers import folder_without, given_trajectory, toy_problem


def _static_trajectory(problem, x, w, t_s, stage_cost):
    n = len(w)
    p_true = np.array([problem.environment.truth(t, xk) for t, xk in zip(t_s, x)])
    return given_trajectory(problem, "closed_loop", t_s, x, w, np.zeros((n, 0)), p_true, np.full(n, 2.0), stage_cost)


def test_switch_counts_per_group():
    problem = formulations.build("nsb_static")
    A, B = problem.mode_index("A"), problem.mode_index("B")
    plan = [[B, A, B], [A, A, B], [A, B, B], [B, B, B]]
    w = np.array([problem.modes_to_w(m) for m in plan])
    assert problem.switch_counts(w) == [2, 1, 0]  # B A A B, A A B B, B B B B
    assert problem.switch_counts(w[:1]) == [0, 0, 0]


def test_violation_distance_and_cost_of_robots_parked_near_their_obstacles():
    """Robots held at known distances from their obstacles for two samples: every metric by hand."""
    problem = formulations.build("nsb_static", t_final_s=0.1)
    obstacles = np.array([[10.0, 10.5], [8.0, 12.5], [16.0, 11.5]])
    gaps = np.array([0.6, 1.2, 2.0])  # metres from each robot to its own obstacle, along -x
    x = (obstacles - np.c_[gaps, np.zeros(3)]).reshape(-1)
    t_s = [0.0, 0.05, 0.1]
    B = problem.mode_index("B")
    w = np.array([problem.modes_to_w([B, B, B])] * 2)

    def refs(t):
        return np.array([[1 + 1.9 * t] * 2, [-4 + 1.9 * t, 1 + 1.9 * t], [1 + 1.9 * t, -4 + 1.9 * t]])

    # the plant's stage-cost integral of each interval, as an Euler plant gives it (K = 1)
    tracking = [0.05 * ((refs(t) - x.reshape(3, 2)) ** 2).sum() for t in t_s[:2]]
    traj = _static_trajectory(problem, [x, x, x], w, t_s, tracking)
    row = metrics(problem, traj)
    assert row["max_violation"] == pytest.approx(0.4)
    assert row["integral_violation"] == pytest.approx(2 * 0.05 * 0.4)
    assert row["min_distance"] == pytest.approx(0.6)
    # eq. (10) with K = 1, P = 100, slack max(0, d - distance) = 0.4 for robot 1 only
    assert row["cost"] == pytest.approx(sum(tracking) + 0.05 * 2 * 100 * 0.4**2, rel=1e-9)
    assert row["switches"] == 0 and json.loads(row["switches_per_agent"]) == [0, 0, 0]
    assert row["mean_step_ms"] == row["max_step_ms"] == 2.0 and row["solve_s"] == pytest.approx(0.004)


def test_worst_status_orders_by_severity():
    assert worst_status(["ok", "limit", "ok"]) == "limit"
    assert worst_status(["ok", "infeasible", "limit"]) == "infeasible"
    assert worst_status(["error", "timeout"]) == "error"
    assert worst_status([]) == "ok"


def test_store_appends_atomically_and_keeps_the_contract(tmp_path):
    cases = [Case("nsb_static", "fixed", {"mode": "A"}), Case("nsb_static", "plugins_for_tests:CrashingSolver")]
    store = ResultsStore(tmp_path)
    seen_sizes = []
    run_cases(cases, store, on_result=lambda result: seen_sizes.append(len(load_results(tmp_path))))
    assert seen_sizes == [1, 2]  # each row is on disk before the next run starts
    rows = load_results(tmp_path)
    assert list(rows.columns[: len(RESULT_COLUMNS)]) == RESULT_COLUMNS
    assert list(rows["status"]) == ["ok", "error"]
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]
    traj = store.trajectory(rows["run_id"].iloc[0])
    assert len(traj) == rows["n_steps"].iloc[0] + 1
    # a new store on the same folder continues it (once the first is closed: one writer at a time)
    store.close()
    again = ResultsStore(tmp_path)
    again.append({"scenario": "x", "solver": "y", "status": "ok", "run_id": "extra"})
    assert len(load_results(tmp_path)) == 3
    assert pd.read_csv(tmp_path / "results.csv")["solver"].tolist()[-1] == "y"


def test_rows_appended_to_the_csv_are_what_a_rewrite_writes(tmp_path):
    """results.csv grows by one line per run (no rewrite of the whole table); text with commas,
    quotes and newlines, missing numbers and a replaced run leave it equal to a full rewrite."""
    from benchmark.store.storage import csv_state

    rng = np.random.default_rng(3)
    with ResultsStore(tmp_path) as store:
        for k in range(30):
            store.append(
                {
                    "scenario": "s", "solver": "y", "status": "ok" if k % 3 else "error", "run_id": f"r{k}",
                    "cost": float(rng.normal()) if k % 4 else float("nan"), "switches": k,
                    "error": "" if k % 3 else f'line one, "quoted"\nline {k}',
                }
            )  # fmt: skip
        for _ in range(2):  # 30 appended lines, then after replacing r5 (a rewrite)
            rows = store.rows
            assert csv_state(tmp_path, rows) == "same"
            rows.to_csv(tmp_path / "rewrite.csv", index=False)
            assert (tmp_path / "results.csv").read_text() == (tmp_path / "rewrite.csv").read_text()
            store.append({"scenario": "s", "solver": "y", "status": "ok", "run_id": "r5", "cost": 1.5})
    assert len(rows) == 30 and rows.loc[rows["run_id"] == "r5", "cost"].item() == 1.5


def test_a_csv_written_without_a_later_column_is_rewritten_not_appended_to(tmp_path):
    """A folder whose results.csv lacks a column added in a later version (its header says so):
    the next run rewrites the file with every column instead of appending a longer line."""
    with ResultsStore(tmp_path) as store:
        store.append({"scenario": "s", "solver": "y", "status": "ok", "run_id": "r0"})
    rows = pd.read_csv(tmp_path / "results.csv")
    rows.drop(columns=["mode_violations"]).to_csv(tmp_path / "results.csv", index=False)
    with ResultsStore(tmp_path) as store:
        store.append({"scenario": "s", "solver": "y", "status": "ok", "run_id": "r1"})
    again = pd.read_csv(tmp_path / "results.csv")
    assert list(again["run_id"]) == ["r0", "r1"] and "mode_violations" in again.columns


def test_median_step_ms_is_the_median_of_a_closed_loops_solve_times_and_open_loops_one_solve():
    problem = toy_problem()
    traj = closed_loop(problem, solvers.create("fixed", mode="up").compile(problem))
    traj.step_ms = np.array([3.0, 1.0, 10.0, 2.0, 7.0, 4.0])  # six samples, timed as given
    row = metrics(problem, traj)
    assert (row["mean_step_ms"], row["median_step_ms"], row["max_step_ms"]) == (4.5, 3.5, 10.0)
    traj = open_loop(problem, solvers.create("fixed", mode="up").compile(problem))
    row = metrics(problem, traj)
    assert row["median_step_ms"] == row["mean_step_ms"] == row["max_step_ms"] == traj.step_ms[0] > 0


def test_a_folder_written_without_median_step_ms_loads_with_it_empty_and_takes_new_rows(tmp_path):
    row = {"scenario": "s", "solver": "y", "status": "ok", "run_id": "r0", "mean_step_ms": 2.0}
    folder_without(tmp_path, row, "median_step_ms")
    old = load_results(tmp_path)
    assert list(old.columns[: len(RESULT_COLUMNS)]) == RESULT_COLUMNS and np.isnan(old["median_step_ms"].item())
    check_folder(tmp_path)  # what --resume checks
    with ResultsStore(tmp_path) as store:
        store.append({"scenario": "s", "solver": "y", "status": "ok", "run_id": "r1", "median_step_ms": 1.5})
    again = load_results(tmp_path)
    assert list(again["run_id"]) == ["r0", "r1"] and again["median_step_ms"].tolist()[1] == 1.5
    assert np.isnan(again["median_step_ms"].tolist()[0])
    assert "median_step_ms" in pd.read_csv(tmp_path / "results.csv").columns
