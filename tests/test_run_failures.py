"""A run whose plant state turns NaN part way, and a scenario that does not build: what the rows,
the stored trajectory and the exit code of ``run`` say."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import solvers
from benchmark.run.runner import Case, expand, run_case
from benchmark.run.simulate import PlantStateError, closed_loop, open_loop
from formulations import ProblemError
from plugins_for_tests import geared_vehicle
from tests_helpers import run_cli

VEHICLE = "plugins_for_tests:geared_vehicle"
DT_S = 0.1


def braking_by_hand(v0_mps: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """geared_vehicle braking, Euler by hand: the (position, velocity) nodes until the first one whose
    velocity is negative (the next one's drag is sqrt of a negative number), and the stage-cost
    integrals dt (position - 1)^2 of the intervals before it."""
    nodes = [(0.0, v0_mps)]
    while nodes[-1][1] >= 0:
        position, velocity = nodes[-1]
        nodes.append((position + DT_S * velocity, velocity + DT_S * (-2.0 - 0.1 * np.sqrt(velocity))))
    x = np.array(nodes)
    return x, DT_S * (x[:-1, 0] - 1.0) ** 2


@pytest.mark.parametrize("simulate", [closed_loop, open_loop])
def test_a_plant_state_turning_nan_stops_the_run_naming_the_state_and_keeps_the_steps_before(simulate):
    problem = geared_vehicle()
    x, stage_cost = braking_by_hand()
    assert len(x) == 4  # v = 0.5, 0.29, 0.088, -0.115: the state after the fourth interval is NaN
    with pytest.raises(PlantStateError) as info:
        simulate(problem, solvers.create("fixed", mode="brake").compile(problem))
    message = str(info.value)
    assert "velocity_mps = nan" in message and "position_m" not in message  # only the state that is NaN
    assert "at sample 4 (t = 0.400 s)" in message and "from t = 0.300 s" in message
    assert "the run stopped there (the 3 intervals before are kept)" in message
    traj = info.value.trajectory
    np.testing.assert_allclose(traj.x, x, rtol=1e-12)
    np.testing.assert_allclose(traj.t_s, [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(traj.stage_cost, stage_cost, rtol=1e-12)
    assert traj.w.shape == (3, 3) and (traj.w[:, 2] == 1).all()
    assert traj.n_steps == (3 if simulate is closed_loop else 1)
    assert traj.stopped == message


def test_the_row_of_a_run_stopped_by_a_nan_state_is_an_error_with_the_metrics_of_its_steps():
    row, frame = run_case(Case(VEHICLE, "fixed", {"mode": "brake"}))
    x, stage_cost = braking_by_hand()
    assert row["status"] == "error" and row["error"].startswith("the plant state turned non-finite at sample 4")
    assert row["n_steps"] == 3 and np.isfinite(row["mean_step_ms"])
    assert row["cost"] == pytest.approx(stage_cost.sum(), rel=1e-12)
    assert row["max_violation"] == 0.0 and row["switches"] == 0  # gear1's top speed does not hold in brake
    np.testing.assert_allclose(frame[["position_m", "velocity_mps"]].to_numpy(), x, rtol=1e-12)
    assert list(frame["step_status"]) == ["ok", "ok", "ok", ""]  # the last row holds the final state only


def test_an_open_loop_plan_applied_in_part_has_no_terminal_cost():
    """The terminal cost is the OCP's end; a plan that stopped at a NaN state never got there."""
    weighted = {"terminal_weight": 10.0}
    row, _ = run_case(Case(VEHICLE, "fixed", {"mode": "brake"}, "open_loop", scenario_options=weighted))
    assert row["status"] == "error" and row["n_steps"] == 1
    assert row["cost"] == pytest.approx(braking_by_hand()[1].sum(), rel=1e-12)
    row, frame = run_case(Case(VEHICLE, "fixed", {"mode": "gear2"}, "open_loop", scenario_options=weighted))
    assert row["status"] == "ok"  # the whole plan: its terminal cost counts
    stage = DT_S * ((frame["position_m"].to_numpy()[:-1] - 1.0) ** 2).sum()
    assert row["cost"] == pytest.approx(stage + 10.0 * (frame["position_m"].iloc[-1] - 1.0) ** 2, rel=1e-12)


def test_a_nan_plant_state_in_a_suite_is_an_error_row_with_its_trajectory_and_exit_code_1(tmp_path):
    out = tmp_path / "out"
    proc = run_cli(
        "run", "--scenario", VEHICLE, "--solver", "fixed[mode=brake]", "--solver", "fixed[mode=gear2]",
        "--out", str(out), "--json", "--no-report",
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "1 of 2 runs failed" in proc.stderr and "Traceback" not in proc.stderr
    rows = {json.loads(r["options"])["mode"]: r for r in map(json.loads, proc.stdout.splitlines())}
    assert rows["gear2"]["status"] == "ok" and rows["gear2"]["n_steps"] == 6
    brake = rows["brake"]
    assert brake["status"] == "error" and brake["n_steps"] == 3
    assert "velocity_mps = nan" in brake["error"] and "t = 0.400 s" in brake["error"]
    stored = pd.read_parquet(out / "trajectories" / f"{brake['run_id']}.parquet")
    np.testing.assert_allclose(stored["velocity_mps"], braking_by_hand()[0][:, 1], rtol=1e-12)


def test_a_scenario_that_does_not_build_is_one_error_row_per_solver_and_the_others_run(tmp_path):
    """The Problem's own check (NaN at x0, N < 1) fails in the builder: that scenario's runs are
    error rows naming it with its options; the other scenario runs; ``run`` exits 1."""
    out = tmp_path / "out"
    proc = run_cli(
        "run", "--scenario", f"{VEHICLE}[v0_mps=-0.1]", "--scenario", "egerstedt[n_intervals=0]",
        "--scenario", VEHICLE, "--solver", "fixed[mode=gear1]", "--solver", "fixed[mode=gear2]",
        "--mode", "open_loop", "--out", str(out), "--json", "--no-report",
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "4 of 6 runs failed" in proc.stderr and "Traceback" not in proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    by_scenario: dict[str, list[dict]] = {}
    for row in rows:
        by_scenario.setdefault(f"{row['scenario']} {row['scenario_options']}", []).append(row)
    nan_at_x0 = by_scenario[f'{VEHICLE} {{"v0_mps": -0.1}}']
    assert sorted(r["options"] for r in nan_at_x0) == ['{"mode": "gear1"}', '{"mode": "gear2"}']
    for row in nan_at_x0:
        assert row["status"] == "error"
        assert (
            f"scenario {VEHICLE}[v0_mps=-0.1] does not build: mode_dynamics: evaluate to NaN or inf at x0"
            in (row["error"])
        )
    zero = by_scenario['egerstedt {"n_intervals": 0}']
    assert len(zero) == 2 and all(r["status"] == "error" for r in zero)
    assert all("scenario egerstedt[n_intervals=0] does not build: n_intervals: must be" in r["error"] for r in zero)
    good = by_scenario[f"{VEHICLE} {{}}"]
    assert [r["status"] for r in good] == ["ok", "ok"] and all(r["n_steps"] == 1 for r in good)


def test_expand_keeps_the_runs_of_a_scenario_that_does_not_build_and_still_refuses_unknown_options():
    cases = expand([(VEHICLE, {"v0_mps": -0.1}), (VEHICLE, {})], ["fixed"], "open_loop")
    by_scenario = [(c.scenario_options, c.options) for c in cases]
    assert by_scenario == [  # fixed: one run per mode where the problem builds, one run where it does not
        ({"v0_mps": -0.1}, {}),
        ({}, {"mode": "gear1"}),
        ({}, {"mode": "gear2"}),
        ({}, {"mode": "brake"}),
    ]
    with pytest.raises(ProblemError, match="v0_mpz: unknown option"):
        expand([(VEHICLE, {"v0_mpz": 1.0})], ["fixed"])
