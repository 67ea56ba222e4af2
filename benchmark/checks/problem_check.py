"""The problem conformance check: what every scenario must do, for your own problems as for ours.

Call it from Python (each ``check_*`` raises AssertionError naming the breach, or skips)::

    from benchmark.checks.problem_check import check_all
    check_all("mypkg.problems:build[horizon_s=4]")

or run it in your CI as pytest tests, with one test file that star-imports them and says which
scenario(s) to check (registered names, templates' instances, ``module:function``, with options)::

    # tests/test_my_problem_conformance.py
    import pytest
    from benchmark.checks.problem_check import *  # noqa: F401,F403 - the test_* functions

    @pytest.fixture(params=["switched_double_integrator", "switched_double_integrator[v_max_mps=2]"])
    def scenario_spec(request):
        return request.param

What is checked: the scenario builds (a Problem, from its spec's options); everything the problem
defines is finite at x0 with its default parameters (each mode's dynamics, the costs, every
constraint, the outputs, what its environment measures); every registered, available backend
compiles it or declines with a reason (a SolverError with a message, never another exception);
an open-loop ``sur`` solve gives a plan with finite metrics; a short closed-loop run of the
problem's ``logic`` supervisor (``fixed`` in its first mode when it has no rule) completes without
a failed step; a seeded scenario built twice with the same seed is the same problem.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

import formulations
import solvers
from formulations.problem import Problem
from solvers.status import PLANNED

from ..run.metrics import metrics
from ..run.simulate import closed_loop, open_loop

__all__ = [
    "CLOSED_LOOP_STEPS",
    "build_spec",
    "check_all",
    "check_backends",
    "check_builds",
    "check_closed_loop",
    "check_finite_at_x0",
    "check_open_loop",
    "check_seeded_reproducible",
    "fingerprint",
    "test_backends",
    "test_builds",
    "test_closed_loop",
    "test_finite_at_x0",
    "test_open_loop",
    "test_seeded_reproducible",
]

try:  # pytest is a test dependency only: without it a skipped check raises SkippedCheck
    import pytest

    SkippedCheck = pytest.skip.Exception
    skip = pytest.skip
except ImportError:  # pragma: no cover - exercised where pytest is not installed

    class SkippedCheck(Exception):  # type: ignore[no-redef]
        """A check that does not apply (its message says why)."""

        @property
        def msg(self) -> str:
            return str(self)

    def skip(reason: str) -> None:  # type: ignore[misc]
        raise SkippedCheck(reason)


CLOSED_LOOP_STEPS = 4
"""Samples of the closed-loop check."""


def build_spec(spec: str, seed: int | None = None) -> Problem:
    """The problem of a scenario spec (``NAME[k=v,...]``), built as a run builds it."""
    name, options = formulations.registry.parse(spec)
    return formulations.get(name).build(options, seed=seed)


def _finite(label: str, value) -> list[str]:
    arr = np.asarray(value, dtype=float)
    return [] if np.isfinite(arr).all() else [f"{label} is not finite at x0: {arr.ravel()[:6]}"]


def check_builds(spec: str) -> Problem:
    """The spec builds a Problem (any failure is the breach, with its message)."""
    try:
        problem = build_spec(spec)
    except Exception as exc:  # noqa: BLE001 - the breach is the message
        raise AssertionError(f"{spec}: does not build: {type(exc).__name__}: {exc}") from exc
    assert isinstance(problem, Problem), f"{spec}: built {type(problem).__name__}, not a formulations.Problem"
    return problem


def check_finite_at_x0(spec: str) -> None:
    """Each mode's dynamics, the costs, every constraint and output, and what the environment
    measures are finite at x0 (controls at u_init, default parameters, t = 0)."""
    pr = check_builds(spec)
    x, u, p = pr.x0, pr.u_init, pr.p_default
    breaches = []
    for g, sl in enumerate(pr.group_slices):
        for j in range(sl.start, sl.stop):
            w = pr.modes_to_w([0] * pr.n_groups)
            w[sl] = 0.0
            w[j] = 1.0
            breaches += _finite(
                f"dynamics with mode {j} of group {pr.mode_groups[g].name}", pr.xdot_function(x, w, u, p, 0.0)
            )
    breaches += _finite("stage cost", pr.stage_cost_function(x, u, p, 0.0))
    breaches += _finite("mode costs", pr.mode_cost_function(x, u, p, 0.0))
    breaches += _finite("terminal cost", pr.terminal_cost_function(x, p, 0.0))
    breaches += _finite("soft path constraints", pr.soft_constraint_function(x, u, p, 0.0))
    breaches += _finite("hard path constraints", pr.hard_constraint_function(x, u, p, 0.0))
    breaches += _finite("terminal constraints", pr.terminal_constraint_function(x, p, 0.0))
    if pr.outputs:
        for name, value in zip(pr.outputs, pr.output_function(x, u, p, 0.0)):
            value = np.asarray(value, dtype=float)
            if np.isnan(value).any():  # inf is a valid output (e.g. no obstacle: infinitely far)
                breaches.append(f"output {name!r} is NaN at x0")
    if pr.environment is not None:
        measured = np.asarray(pr.environment.measure(0.0, x.copy(), {}), dtype=float)
        if measured.shape != (pr.np_,) or not np.isfinite(measured).all():
            breaches.append(
                f"environment.measure at x0 gives {measured.shape} {measured.ravel()[:6]}, "
                f"expected {pr.np_} finite parameters"
            )
    assert not breaches, f"{spec}: " + "; ".join(breaches)


def _backends() -> list[str]:
    loaded, _ = solvers.load_all()
    return sorted(name for name, cls in loaded.items() if cls.available())


def check_backends(spec: str, names: list[str] | None = None) -> dict[str, str]:
    """Every registered, available backend (or those in ``names``) compiles the problem or
    declines it with a SolverError that says why; returns what each did ("compiled" or the
    reason)."""
    outcome, breaches = {}, []
    for name in names or _backends():
        problem = check_builds(spec)
        try:
            solver = solvers.create(name)
            solver.compile(problem)
            outcome[name] = "compiled"
        except solvers.SolverError as exc:
            outcome[name] = f"declines: {exc}"
            if not str(exc).strip():
                breaches.append(f"{name} declines without a reason")
        except Exception as exc:  # noqa: BLE001 - the breach is the message
            breaches.append(f"{name} raised {type(exc).__name__}: {exc}")
    assert not breaches, f"{spec}: " + "; ".join(breaches)
    return outcome


def _finite_row(row: dict, where: str) -> None:
    for key in ("cost", "max_violation", "integral_violation", "switches"):
        assert np.isfinite(row[key]), f"{where}: metric {key} = {row[key]!r}"


def check_open_loop(spec: str, solver: str = "sur") -> None:
    """One open-loop solve by ``solver`` (default sur) gives a plan and finite metrics."""
    problem = check_builds(spec)
    try:
        compiled = solvers.create(solver).compile(problem)
    except solvers.SolverError as exc:
        skip(f"{solver} declines {spec}: {exc}")
    try:
        traj = open_loop(problem, compiled)
    except Exception as exc:  # noqa: BLE001 - NoPlanError or a crash: the breach is the message
        raise AssertionError(f"{spec}: open loop with {solver}: {type(exc).__name__}: {exc}") from exc
    assert traj.step_status[0] in PLANNED, (
        f"{spec}: open loop with {solver}: {traj.step_status[0]} {traj.step_message[0]}"
    )
    assert np.isfinite(traj.x).all(), f"{spec}: open loop with {solver}: the plant trajectory is not finite"
    _finite_row(metrics(problem, traj), f"{spec}: open loop with {solver}")


def check_closed_loop(spec: str) -> None:
    """A closed loop of CLOSED_LOOP_STEPS samples with the problem's ``logic`` supervisor (or
    ``fixed`` in each group's first mode without one) completes, every step planned."""
    problem = check_builds(spec)
    if problem.free_end_time is not None:
        skip(f"{spec} has a free end time: it runs open loop only")
    if problem.rule is not None:
        name, options = "logic", {}
    else:
        name, options = "fixed", {"mode": problem.mode_groups[0].modes[0]}
    try:
        compiled = solvers.create(name, **options).compile(problem)
    except solvers.SolverError as exc:
        skip(f"{name} declines {spec}: {exc}")
    steps = max(1, min(CLOSED_LOOP_STEPS, int(round(problem.settings.run_length_s(problem.horizon_s) / problem.dt_s))))
    try:
        traj = closed_loop(problem, compiled, t_final_s=steps * problem.dt_s)
    except Exception as exc:  # noqa: BLE001 - the breach is the message
        raise AssertionError(f"{spec}: closed loop with {name}: {type(exc).__name__}: {exc}") from exc
    bad = traj.steps_without_plan(PLANNED)
    assert not bad, f"{spec}: closed loop with {name}: steps without a plan: {bad}"
    assert np.isfinite(traj.x).all(), f"{spec}: closed loop with {name}: the plant trajectory is not finite"
    _finite_row(metrics(problem, traj), f"{spec}: closed loop with {name}")


def fingerprint(problem: Problem) -> list[np.ndarray]:
    """Numbers that differ when two problems differ: grid, initial state, bounds, default
    parameters, and the dynamics, costs and constraints at x0 and at seeded points around it."""
    rng = np.random.default_rng(0)
    out = [
        np.array([problem.horizon_s, problem.n_intervals, problem.nx, problem.nw, problem.nu, problem.np_]),
        problem.x0,
        problem.x_lb,
        problem.x_ub,
        problem.u_lb,
        problem.u_ub,
        problem.p_default,
    ]
    for k in range(3):
        x = problem.x0 + (0.0 if k == 0 else rng.normal(scale=0.1, size=problem.nx))
        w = np.concatenate([np.full(len(g.modes), 1.0 / len(g.modes)) for g in problem.mode_groups])
        u, p, t = problem.u_init, problem.p_default, 0.1 * k
        for fn, args in (
            (problem.xdot_function, (x, w, problem.u_init, p, t)),
            (problem.stage_cost_function, (x, u, p, t)),
            (problem.terminal_cost_function, (x, p, t)),
            (problem.soft_constraint_function, (x, u, p, t)),
            (problem.hard_constraint_function, (x, u, p, t)),
        ):
            out.append(np.asarray(fn(*args), dtype=float).ravel())
    if problem.environment is not None:
        out.append(np.asarray(problem.environment.measure(0.0, problem.x0.copy(), {}), dtype=float))
    return out


def check_seeded_reproducible(spec: str) -> None:
    """A seeded scenario built twice with the same seed is the same problem (skipped when the
    scenario is not seeded)."""
    name, options = formulations.registry.parse(spec)
    if not formulations.get(name).seeded:
        skip(f"{spec} is not seeded")
    first, again = fingerprint(build_spec(spec, seed=1)), fingerprint(build_spec(spec, seed=1))
    same = all(a.shape == b.shape and np.array_equal(a, b, equal_nan=True) for a, b in zip(first, again))
    assert same and len(first) == len(again), f"{spec}: two builds with seed 1 differ"


def check_all(spec: str) -> dict[str, str]:
    """Every check on one scenario spec, in order; returns what each did ("ok", "skipped: why")."""
    results: dict[str, str] = {}
    checks: dict[str, Callable[[str], object]] = {
        "builds": check_builds,
        "finite_at_x0": check_finite_at_x0,
        "backends": check_backends,
        "open_loop": check_open_loop,
        "closed_loop": check_closed_loop,
        "seeded_reproducible": check_seeded_reproducible,
    }
    for label, check in checks.items():
        try:
            check(spec)
            results[label] = "ok"
        except SkippedCheck as exc:
            results[label] = f"skipped: {exc.msg}"
    return results


# --------------------------------------------------------------------------- pytest tests
def test_builds(scenario_spec: str) -> None:
    check_builds(scenario_spec)


def test_finite_at_x0(scenario_spec: str) -> None:
    check_finite_at_x0(scenario_spec)


def test_backends(scenario_spec: str) -> None:
    outcome = check_backends(scenario_spec)
    assert any(v == "compiled" for v in outcome.values()), f"{scenario_spec}: no backend compiles it: {outcome}"


def test_open_loop(scenario_spec: str) -> None:
    check_open_loop(scenario_spec)


def test_closed_loop(scenario_spec: str) -> None:
    check_closed_loop(scenario_spec)


def test_seeded_reproducible(scenario_spec: str) -> None:
    check_seeded_reproducible(scenario_spec)
