"""The three-gear car: options checked, its physics against the equations typed again, its
full-throttle speeds, the safe gear keeping 0 <= v <= v_max (SciPy's solve_ivp and the problem's
own integrator), solvable with and without a throttle, and built from specs."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import closed_loop, open_loop
from formulations import registry
from formulations.integrators import step_function
from formulations.library.vehicle import vehicle_gears
from formulations.problem import ProblemError
from formulations.shapes import _function, _structure

SPEC = "formulations.library.vehicle:vehicle_gears"
ROOT = Path(__file__).resolve().parents[1]


def speed_rate(v: float, gear: int, theta: float, mass_kg: float = 1200.0) -> tuple[float, float]:
    """dv/dt (m/s^2) and fuel flow (kg/s), the module docstring's equations typed again."""
    ratio = (3.5, 2.1, 1.4)[gear] * 4.0 / 0.3  # gearbox x final drive / wheel radius, 1/m
    omega = v * ratio  # engine rad/s
    s = omega / 630.0
    torque = 160.0 * (0.5 + 2 * s - 2.5 * s * s) / 0.9
    force = 0.9 * torque * ratio * theta
    resistance = 0.5 * 1.2 * 0.66 * v * v + 0.01 * mass_kg * 9.81 * np.tanh(v / 0.5)
    return (force - resistance) / mass_kg, 2.5e-4 + 1.1e-5 * theta * omega


@pytest.mark.parametrize(
    "options, word",
    [
        ({"throttle": "yes"}, "throttle"),
        ({"v_max_mps": 0.0}, "v_max_mps"),
        ({"mass_kg": -1.0}, "mass_kg"),
        ({"mass_kg": float("nan")}, "mass_kg"),
        ({"target_mps": 40.0}, "target_mps"),
        ({"v0_mps": -1.0}, "v0_mps"),
        ({"fuel_weight": -1.0}, "fuel_weight"),
        ({"seed": -3}, "seed"),
        ({"n_intervals": 0}, "n_intervals"),
        ({"horizon_s": 0.0}, "horizon_s"),
    ],
)
def test_bad_options_are_problem_errors_naming_the_option(options, word):
    with pytest.raises(ProblemError) as exc:
        vehicle_gears(**options)
    assert str(exc.value).startswith(f"{word}:"), str(exc.value)


@pytest.mark.parametrize("throttle", [False, True])
def test_the_dynamics_and_fuel_costs_are_the_equations(throttle):
    problem = vehicle_gears(seed=4, throttle=throttle, fuel_weight=50.0)
    assert problem.state_names == ["position_m", "speed_mps", "fuel_kg"]
    assert problem.mode_groups[0].modes == ("gear1", "gear2", "gear3")
    for v, gear, theta in [(0.0, 0, 1.0), (5.0, 0, 0.7), (12.0, 1, 0.3), (25.0, 2, 1.0), (31.0, 0, 0.5)]:
        theta = theta if throttle else 1.0
        u = [theta] if throttle else []
        xdot = np.asarray(problem.xdot_function([7.0, v, 0.2], np.eye(3)[gear], u, [], 0.0)).ravel()
        accel, fuel = speed_rate(v, gear, theta)
        np.testing.assert_allclose(xdot, [v, accel, fuel], rtol=1e-12, atol=1e-15)
        cost = float(problem.stage_cost_function([0, v, 0], u, [], 0.0))
        cost += float(np.asarray(problem.mode_cost_function([0, v, 0], u, [], 0.0)).ravel()[gear])
        target = problem.metadata["target_mps"]
        assert cost == pytest.approx((v - target) ** 2 + 50.0 * fuel, rel=1e-12)
    g = problem.hard_constraint_function([0, 9.5, 0], problem.u_init, [], 0.0)
    assert float(g) == pytest.approx(-1.5)  # 8 - v
    assert list(problem.constraint_modes(False)) == [0]  # only while gear1 is engaged


def test_full_throttle_speeds_make_gear2_safe_gear3_break_v_max_and_gear1_need_its_limit():
    problem = vehicle_gears()
    v_eq = [brentq(lambda v, g=g: speed_rate(v, g, 1.0)[0], 1.0, 60.0) for g in range(3)]
    np.testing.assert_allclose(v_eq, [13.4, 22.0, 31.7], atol=0.05)  # as the module docstring says
    assert 8.0 < v_eq[0] and v_eq[1] < problem.x_ub[1] < v_eq[2]


def _held(problem, gear: int, theta: float, t_final_s: float):
    w, u = np.eye(3)[gear], np.full(problem.nu, theta)

    def rhs(t, x):
        return np.asarray(problem.xdot_function(x, w, u, [], t)).ravel()

    n = int(round(t_final_s / problem.dt_s))
    times = np.arange(n + 1) * problem.dt_s
    sol = solve_ivp(rhs, (0.0, times[-1]), problem.x0, method="DOP853", rtol=1e-10, atol=1e-10, dense_output=True)
    step, x, ours = step_function(problem, "rk4", 4), problem.x0.copy(), [problem.x0.copy()]
    for k in range(n):
        x = np.asarray(step(x, w, u, [], times[k], problem.dt_s)[0]).ravel()
        ours.append(x)
    return sol, times, np.array(ours)


@pytest.mark.parametrize("seed, throttle, theta", [(0, False, 1.0), (1, True, 1.0), (2, True, 0.0), (3, True, 0.4)])
def test_gear2_held_from_x0_keeps_the_speed_within_its_bounds(seed, throttle, theta):
    problem = vehicle_gears(seed=seed, throttle=throttle)
    assert 0 < problem.x0[1] < 8.0 and problem.x0[1] < problem.x_ub[1]
    sol, times, ours = _held(problem, 1, theta, problem.t_final_s)
    speed = sol.sol(np.linspace(0, times[-1], 3001))[1]
    assert (speed >= 0).all() and (speed <= problem.x_ub[1]).all()
    np.testing.assert_allclose(ours, sol.sol(times).T, rtol=1e-5, atol=1e-6)
    assert (np.diff(sol.y[2]) > 0).all()  # fuel is burnt, never made


def test_gear3_held_at_full_throttle_breaks_v_max():
    problem = vehicle_gears(seed=0)
    sol, _, _ = _held(problem, 2, 1.0, 60.0)
    assert sol.y[1].max() > problem.x_ub[1]


def test_the_seed_draws_target_and_initial_speed_and_nothing_else():
    problems = [vehicle_gears(seed=s) for s in range(8)]
    targets = [p.metadata["target_mps"] for p in problems]
    assert len(set(targets)) == 8 and all(23.0 <= t <= 29.0 for t in targets)
    assert all(1.0 <= p.x0[1] <= 6.0 for p in problems)
    traces = [_structure(_function(p)) for p in problems]
    assert all(trace[0] == traces[0][0] for trace in traces)
    assert all(10.0 <= vehicle_gears(seed=s, throttle=True).metadata["target_mps"] <= 29.0 for s in range(8))
    assert vehicle_gears(seed=5, target_mps=12.0, v0_mps=0.0).metadata["target_mps"] == 12.0


def test_open_loop_solves_are_ok_with_and_without_throttle():
    problem = vehicle_gears(seed=1, n_intervals=10, horizon_s=5.0)
    traj = open_loop(problem, solvers.create("sur", nlp="ipopt").compile(problem))
    assert traj.step_status == ["ok"], traj.step_message
    assert traj.x[-1, 1] > problem.x0[1] + 5  # it accelerates towards the target
    with_throttle = vehicle_gears(seed=1, n_intervals=10, horizon_s=5.0, throttle=True)
    traj = open_loop(with_throttle, solvers.create("cia").compile(with_throttle))
    assert traj.step_status == ["ok"], traj.step_message
    assert ((traj.u >= -1e-8) & (traj.u <= 1 + 1e-8)).all()


def test_the_registry_builds_it_by_spec():
    name, options = registry.parse(f"{SPEC}[seed=2,throttle=true]")
    scenario = registry.get(name)
    assert scenario.seeded
    problem = scenario.build(options)
    assert problem.control_names == ["throttle"]
    assert problem.metadata["target_mps"] == vehicle_gears(seed=2, throttle=True).metadata["target_mps"]
    entry = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["miocp_bench.problems"]
    assert entry["vehicle_gears"] == SPEC


@pytest.mark.parametrize("name", ["sur", "cia"])
def test_a_closed_loop_with_the_throttle_keeps_gear1_below_8_mps(name):
    """The throttle beside the gears: sur and cia round the gears, then re-solve the throttle with
    them fixed; in closed loop gear1 runs only up to 8 m/s (its vanishing constraint, first interval
    included) and the throttle stays in [0, 1]."""
    problem = vehicle_gears(seed=3, n_intervals=10, horizon_s=5.0, t_final_s=6.0, throttle=True, v0_mps=6.0)
    traj = closed_loop(problem, solvers.create(name).compile(problem))
    assert all(s == "ok" for s in traj.step_status), traj.step_message
    row = metrics(problem, traj)
    assert row["max_violation"] <= 1e-6, row["worst_constraint"]
    gear1 = np.asarray(traj.w)[:, 0] > 0.5
    assert gear1.any() and np.all(traj.x[:-1][gear1, 1] <= 8.0 + 1e-6)  # it uses gear1, never above 8 m/s
    assert ((traj.u >= -1e-8) & (traj.u <= 1 + 1e-8)).all()
    assert traj.x[-1, 1] > 8.0  # and leaves it to go faster
