"""The random switched family: options checked, one operation sequence per structure (numbers
differ by seed), feasible from x0 by construction (the safe mode keeps every bound, checked with
SciPy's solve_ivp and the problem's own integrators), solvable, and built from specs."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import solvers
from benchmark.run.simulate import open_loop
from formulations import registry
from formulations.integrators import step_function
from formulations.library.random_switched import INTERVALS_DRAWN, MODES_DRAWN, STATES_DRAWN, random_switched
from formulations.problem import ProblemError
from formulations.shapes import _function, _structure

SPEC = "formulations.library.random_switched:random_switched"
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "options, word",
    [
        ({"n_states": 1}, "n_states"),
        ({"n_states": 2.5}, "n_states"),
        ({"n_states": True}, "n_states"),
        ({"n_modes": 1}, "n_modes"),
        ({"n_intervals": 0}, "n_intervals"),
        ({"seed": -1}, "seed"),
        ({"seed": 2**32}, "seed"),
        ({"controls": "yes"}, "controls"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"dt_s": 0.8}, "dt_s"),
        ({"t_final_s": 0.01}, "t_final_s"),
        ({"integrator": "midpoint"}, "integrator"),
    ],
)
def test_bad_options_are_problem_errors_naming_the_option(options, word):
    with pytest.raises(ProblemError) as exc:
        random_switched(**options)
    assert str(exc.value).startswith(f"{word}:"), str(exc.value)


def test_the_seed_draws_the_sizes_in_their_ranges_and_giving_them_keeps_the_instance():
    sizes = set()
    for seed in range(30):
        problem = random_switched(seed=seed)
        sizes.add((problem.nx, problem.nw, problem.n_intervals))
        assert STATES_DRAWN[0] <= problem.nx <= STATES_DRAWN[1]
        assert MODES_DRAWN[0] <= problem.nw <= MODES_DRAWN[1]
        assert INTERVALS_DRAWN[0] <= problem.n_intervals <= INTERVALS_DRAWN[1]
        assert problem.nu == 0  # no control unless asked
        assert problem.dt_s == pytest.approx(0.1) and problem.t_final_s == pytest.approx(problem.horizon_s)
    assert len({s[0] for s in sizes}) == 3 and len({s[1] for s in sizes}) == 3 and len(sizes) > 10
    drawn = random_switched(seed=11)
    given = random_switched(seed=11, n_states=drawn.nx, n_modes=drawn.nw, n_intervals=drawn.n_intervals)
    np.testing.assert_array_equal(drawn.x0, given.x0)
    assert _structure(_function(drawn))[0] == _structure(_function(given))[0]
    np.testing.assert_array_equal(_structure(_function(drawn))[1], _structure(_function(given))[1])


def _op_ids(function) -> list[int]:
    return [function.instruction_id(k) for k in range(function.n_instructions())]


@pytest.mark.parametrize("n_states, n_modes, controls", [(2, 2, False), (3, 4, False), (4, 3, True)])
def test_fixed_structure_gives_one_operation_sequence_and_the_seed_only_numbers(n_states, n_modes, controls):
    problems = [
        random_switched(seed=s, n_states=n_states, n_modes=n_modes, n_intervals=12, controls=controls)
        for s in range(12)
    ]
    traces = [_structure(_function(p)) for p in problems]
    assert all(trace[0] == traces[0][0] for trace in traces)
    for fn in ("xdot_function", "stage_cost_function", "hard_constraint_function"):
        ids = [_op_ids(getattr(p, fn)) for p in problems]
        assert all(i == ids[0] for i in ids), fn
    numbers = np.array([trace[1] for trace in traces])
    varying = (numbers != numbers[0]).any(axis=0)
    assert varying.sum() > 3 * n_states  # rates, bounds, pushes, weights, references: all seeded
    seeded = numbers[:, varying]
    assert (np.abs(seeded) > 1e-3).all() and (np.abs(np.abs(seeded) - 1) > 1e-6).all()
    assert len({tuple(p.x0) for p in problems}) == len(problems)
    assert len({tuple(p.x_ub) for p in problems}) == len(problems)


def test_the_vanishing_constraints_belong_to_their_modes_and_hold_at_x0():
    for seed in range(20):
        problem = random_switched(seed=seed)
        names = [c.name for c in problem.path_constraints]
        assert names == (["m0_x1_max", "m1_x2_min"] if problem.nw >= 3 else ["m0_x1_max"])
        assert list(problem.constraint_modes(False)) == list(range(len(names)))
        assert problem.mode_groups[0].modes[-1] == "safe"
        assert (problem.x_lb < problem.x0).all() and (problem.x0 < problem.x_ub).all()
        g = np.asarray(problem.hard_constraint_function(problem.x0, problem.u_init, problem.p_default, 0.0)).ravel()
        assert (g > 0).all(), seed  # the constrained modes may start


def _held(problem, mode: int, u: float, t_final_s: float):
    """The states under one mode held from x0 (SciPy, dense), and the same by the problem's own
    integrator (RK4 x 4 and explicit Euler, one sample at a time), at the sample times."""
    w = np.eye(problem.nw)[mode]
    uu = np.full(problem.nu, u)

    def rhs(t, x):
        return np.asarray(problem.xdot_function(x, w, uu, problem.p_default, t)).ravel()

    n = int(round(t_final_s / problem.dt_s))
    times = np.arange(n + 1) * problem.dt_s
    sol = solve_ivp(rhs, (0.0, times[-1]), problem.x0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    ours = {}
    for method, substeps in (("rk4", 4), ("euler", 1)):
        step, x = step_function(problem, method, substeps), problem.x0.copy()
        states = [x]
        for k in range(n):
            x = np.asarray(step(x, w, uu, problem.p_default, times[k], problem.dt_s)[0]).ravel()
            states.append(x)
        ours[method] = np.array(states)
    return sol, times, ours


@pytest.mark.parametrize("seed, controls, u", [(0, False, 0.0), (1, False, 0.0), (2, True, 1.0), (3, True, -1.0)])
def test_the_safe_mode_alone_keeps_every_bound_and_the_raising_mode_breaks_x1s(seed, controls, u):
    problem = random_switched(seed=seed, controls=controls)
    sol, times, ours = _held(problem, problem.nw - 1, u, 10.0)
    dense = sol.sol(np.linspace(0.0, times[-1], 2001))
    assert (dense.T < problem.x_ub).all() and (dense.T > problem.x_lb).all()
    np.testing.assert_allclose(ours["rk4"], sol.sol(times).T, atol=1e-6)
    assert (ours["euler"] < problem.x_ub).all() and (ours["euler"] > problem.x_lb).all()
    # without its constraint, m0 held drives x1 past its upper bound: a bad plan breaks it
    sol, _, _ = _held(problem, 0, u, 10.0)
    assert sol.y[0].max() > problem.x_ub[0]
    if problem.nw >= 3:
        sol, _, _ = _held(problem, 1, u, 10.0)
        assert sol.y[1].min() < problem.x_lb[1]


def test_an_open_loop_sur_solve_of_a_few_instances_is_ok():
    for seed in range(3):
        problem = random_switched(seed=seed, n_intervals=10)
        compiled = solvers.create("sur", nlp="ipopt").compile(problem)
        traj = open_loop(problem, compiled)
        assert traj.step_status == ["ok"], (seed, traj.step_message)
        assert np.isfinite(traj.x).all() and np.isfinite(traj.relaxed_objective).all()
        w = np.asarray(traj.w)
        assert set(np.unique(w)) <= {0.0, 1.0} and (w.sum(axis=1) == 1).all()


def test_the_registry_builds_it_by_spec_seeded_by_the_run():
    name, options = registry.parse(f"{SPEC}[seed=3,n_states=3]")
    scenario = registry.get(name)
    assert scenario.seeded
    problem = scenario.build(options, seed=9)  # the spec's seed wins over the run's
    direct = random_switched(seed=3, n_states=3)
    assert problem.nx == 3
    np.testing.assert_array_equal(problem.x0, direct.x0)
    by_run = scenario.build({"n_states": "3"}, seed=9)
    np.testing.assert_array_equal(by_run.x0, random_switched(seed=9, n_states=3).x0)
    with pytest.raises(ProblemError, match="n_states"):
        scenario.build({"n_states": "many"})
    entry = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["miocp_bench.problems"]
    assert entry["random_switched"] == SPEC
