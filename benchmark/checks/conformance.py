"""The shared conformance suite: what every solver must do, as ``check_*`` functions.

Every registered solver passes it (``tests/test_conformance.py``). The checks are plain functions
that raise AssertionError naming the breach, or :class:`NotApplicable` where a check does not
apply (the solver is unavailable here, declines the instance, or does not claim the mode);
:mod:`benchmark.testing` wraps them as pytest tests. A plugin runs them in its own CI with one
test file that star-imports the tests and says which solver(s) to check::

    # tests/test_myplugin_conformance.py (a basename of its own: pytest needs unique test module names)
    import pytest
    from benchmark.checks.testing import *  # noqa: F401,F403 - the test_* functions

    @pytest.fixture(params=["greedy"])   # registered names or module:Class paths
    def solver_name(request):
        return request.param

(``pytest_generate_tests`` parametrizing ``solver_name`` works as well.) Two more fixtures are
read if you define them, anywhere (test module or conftest):

- ``solver_options`` (default ``{}``): the options of every ``Solver(**options)``, e.g. a short
  ``time_limit_s`` for a slow backend.
- ``conformance_budget_s`` (default 60): the time budget of one closed-loop test. The first solve
  of the instance is timed; if the closed loop would take longer, the test is skipped with the
  estimate in its reason (raise the budget to run it). Everything else is a few solves of tiny
  instances and always runs.

The instances (:data:`INSTANCES`) are tiny members of the problem library, ``nsb_encounter``
(one robot before its obstacle, N = 6 over 0.3 s) and ``lotka_volterra`` (N = 6 over 3 s, at
most 2 switches), plus ``linear``, a one-state MILP for linear-only backends (the library has
no linear problem). Each has a feasible plan from every state the checks reach (the NSB one has
only soft constraints; mode ``down`` keeps ``linear`` under its ceiling), so every solve must
come back with a plan. A solver may decline an instance at compile time with a SolverError
(``highs`` refuses nonlinear models, ``logic`` needs a rule supervisor): those tests are skipped
with its message (NotApplicable), but it must accept at least one.
A solver whose ``available()`` says it cannot run here is skipped with the reason.

What is checked: the class (name, summary, typed capabilities, options with defaults,
``options_json`` is JSON, ``available()`` is an Availability, ``expand_options`` gives runs that
construct); compile once and solve twice (status from the allowed set, ``ok`` or ``limit`` on
these feasible instances, binary SOS1 mode plan of shape (N, n_w), finite controls (N, n_u)
within bounds and held at ``u_init`` unless the solver claims ``continuous_controls``, also on
``linear`` with a control added; inputs left unchanged, relaxed value <= objective, the switch
limit where the solver claims ``switch_limits``); ``reset()`` then solving again reproduces the
first solve, and a solver that claims ``warm_start`` has a ``reset()`` of its own;
NaN in x0 or p is a ValueError (e.g. ProblemError) or a non-ok status, never a crash from inside
a backend; open and closed loop through the harness (``benchmark.simulate``) complete without an
``error`` step and give finite metrics.

The checks need no pytest: they can be called from a script or another test framework.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import unittest
from collections.abc import Callable, Mapping
from typing import Any

import casadi as ca
import numpy as np

import formulations
from formulations import ModeGroup, PathConstraint, Problem
from formulations.errors import MiocpBenchError
from formulations.integrators import plant_step_function
from solvers import registry
from solvers.base import Availability, Capabilities, Compiled, Solution, Solver, SolverError
from solvers.status import PLANNED, STATUSES

from ..run.metrics import metrics
from ..run.simulate import _valid_plan, closed_loop, open_loop  # the harness's own rules, so the two cannot drift

__all__ = [
    "DEFAULT_BUDGET_S",
    "INSTANCES",
    "NotApplicable",
    "check_accepts_an_instance",
    "check_bad_input",
    "check_closed_loop",
    "check_controls_held",
    "check_expand_options",
    "check_open_loop",
    "check_reset",
    "check_solve_twice",
    "check_solver_class",
    "switch_problem",
]

CLOSED_LOOP_STEPS = 4
"""Samples of each closed-loop test."""
DEFAULT_BUDGET_S = 60.0
"""Default of the ``conformance_budget_s`` fixture (seconds per closed-loop test)."""
SolverRef = str | type[Solver]
"""A registered name, a ``module:Class`` path, or the Solver class itself."""


class NotApplicable(MiocpBenchError, unittest.SkipTest):
    """A check that does not apply to this solver here. It is a ``unittest.SkipTest``, so pytest
    (and unittest) report a ``check_*`` called from a test as skipped, with this reason."""


def switch_problem(name: str, costs: Callable[[ca.SX], Mapping[str, Any]], **fields: Any) -> Problem:
    """x' = w_up - w_down (plus a ``drift`` in ``fields``) from x0 = 0, one group (up, down), Euler
    steps in the NLP and the plant: the smallest switched problem, for checks and tests. ``costs(x)``
    gives the fields written with the state symbol (stage_cost, terminal_cost, path_constraints),
    ``fields`` the others (horizon_s, n_intervals, bounds) and any change to the defaults."""
    x, w, t = ca.SX.sym("x"), ca.SX.sym("w", 2), ca.SX.sym("t")
    base = dict(
        name=name,
        scenario=name,
        x=x,
        w=w,
        t=t,
        mode_dynamics=[ca.SX(1.0), ca.SX(-1.0)],
        mode_groups=[ModeGroup("switch", ("up", "down"))],
        state_names=["x"],
        x0=[0.0],
        integrator="euler",
        plant_integrator="euler",
        plant_substeps=1,
    )
    return Problem(**{**base, **costs(x), **fields})


def _linear() -> Problem:
    """x' = w_up - w_down, maximise the integral of x with x <= 0.25 (hard): a tiny MILP whose optimum
    keeps switching under the ceiling. Linear dynamics, cost and constraint, so MILP-only backends run."""
    return switch_problem(
        "linear",
        lambda x: {"stage_cost": -x, "path_constraints": [PathConstraint("ceiling", 0.25 - x)]},
        scenario="conformance_linear",
        x_lb=-5.0,
        x_ub=5.0,
        horizon_s=0.6,
        n_intervals=6,
        t_final_s=0.6,
    )


def _with_a_control(problem: Problem) -> Problem:
    """``problem`` (one state) with a control added to every mode's rate: u in [-0.5, 0.5], u_init 0.25."""
    u = ca.SX.sym("u")
    return dataclasses.replace(
        problem,
        u=u,
        control_names=["rate"],
        mode_dynamics=[f + u for f in problem.mode_dynamics],
        u_lb=np.array([-0.5]),
        u_ub=np.array([0.5]),
        u_init=np.array([0.25]),
    )


INSTANCES: dict[str, Callable[[], Problem]] = {
    "nsb_encounter": lambda: formulations.build("nsb_encounter", n_intervals=6, horizon_s=0.3),
    "lotka_volterra": lambda: formulations.build(
        "lotka_volterra", n_intervals=6, horizon_s=3.0, substeps=2, plant_substeps=2
    ),
    "linear": _linear,
}
"""The conformance instances by name: each call builds a fresh Problem."""


# --------------------------------------------------------------------------- helpers
def _show(solver_name: SolverRef) -> str:
    return solver_name if isinstance(solver_name, str) else f"{solver_name.__module__}:{solver_name.__qualname__}"


def _solver(solver_name: SolverRef, options: Mapping[str, Any] | None) -> Solver:
    """The solver constructed through the registry; skipped where it cannot run here."""
    status = registry.availability(solver_name)
    if not status:
        raise NotApplicable(f"{_show(solver_name)} is not available here: {status.value}")
    return registry.create(solver_name, **dict(options or {}))


def _compile(
    solver_name: SolverRef, instance: str, options: Mapping[str, Any] | None
) -> tuple[Problem, Compiled, float]:
    """A fresh instance compiled once; a solver that declines it (SolverError) skips the test."""
    problem = INSTANCES[instance]()
    solver = _solver(solver_name, options)
    start = time.perf_counter()
    try:
        compiled = solver.compile(problem)
    except SolverError as exc:
        raise NotApplicable(f"{_show(solver_name)} declines {instance}: {exc}") from exc
    compile_s = time.perf_counter() - start
    assert isinstance(compiled, Compiled), f"compile returned {type(compiled).__name__}, not a solvers.Compiled"
    assert compiled.problem is problem, "Compiled.problem is not the problem it was compiled from"
    return problem, compiled, compile_s


def _measure(problem: Problem, t_s: float, x: np.ndarray) -> np.ndarray:
    """What the closed loop would measure at (t, x): the problem's environment, else its defaults."""
    if problem.environment is None:
        return problem.p_default.copy()
    return np.asarray(problem.environment.measure(t_s, x, {}), float)


def _solve(compiled: Compiled, x0: np.ndarray, t0_s: float, p: np.ndarray, where: str) -> Solution:
    """One solve with the inputs copied and checked unchanged afterwards; a crash is a breach."""
    x_in, p_in = x0.copy(), p.copy()
    try:
        sol = compiled.solve(x_in, t0_s, p_in)
    except Exception as exc:  # noqa: BLE001 - the breach is reported, not raised
        raise AssertionError(f"{where}: solve raised {type(exc).__name__}: {exc}") from exc
    assert isinstance(sol, Solution), f"{where}: solve returned {type(sol).__name__}, not a solvers.Solution"
    assert np.array_equal(x_in, x0, equal_nan=True) and np.array_equal(p_in, p, equal_nan=True), (
        f"{where}: solve modified its x0 or p argument in place"
    )
    return sol


def _next_state(problem: Problem, sol: Solution, p: np.ndarray) -> np.ndarray:
    """The plant's state one interval after x0 with the first interval of ``sol`` applied."""
    plant = plant_step_function(problem)
    return np.asarray(plant(problem.x0, sol.w[0], sol.u[0], p, 0.0, problem.dt_s)[0], float).reshape(-1)


def plan_breaches(problem: Problem, sol: Solution, capabilities: Capabilities | None = None) -> list[str]:
    """What is wrong with a solution that claims a plan (empty if nothing)."""

    out = []
    n, nw, nu = problem.n_intervals, problem.nw, problem.nu
    if sol.status not in STATUSES:
        return [f"status {sol.status!r} is not one of {', '.join(STATUSES)}"]
    w, u = np.asarray(sol.w, float), np.asarray(sol.u, float)
    if w.shape != (n, nw):
        return [f"mode plan w has shape {w.shape}, expected (N, n_w) = {(n, nw)}"]
    if not np.isfinite(w).all():
        return ["mode plan w is not finite"]
    for sl, group in zip(problem.group_slices, problem.mode_groups):
        part = w[:, sl]
        if not np.isin(part, (0.0, 1.0)).all():
            out.append(f"mode plan of group {group.name!r} is not binary (values {np.unique(part)[:4]})")
        elif not (part.sum(axis=1) == 1).all():
            out.append(f"mode plan of group {group.name!r} is not SOS1 (row sums {part.sum(axis=1)})")
    if u.shape != (n, nu):
        out.append(f"control plan u has shape {u.shape}, expected (N, n_u) = {(n, nu)}")
    elif not np.isfinite(u).all():
        out.append("control plan u is not finite")
    elif ((u < problem.u_lb - 1e-6) | (u > problem.u_ub + 1e-6)).any():
        out.append("control plan u is outside [u_lb, u_ub]")
    elif capabilities is not None and not capabilities.continuous_controls and not np.allclose(u, problem.u_init):
        out.append("control plan u is not u_init, but the solver does not claim continuous_controls")
    if sol.w_rel is not None and np.shape(sol.w_rel) != (n, nw):
        out.append(f"w_rel has shape {np.shape(sol.w_rel)}, expected {(n, nw)}")
    if sol.x is not None and np.shape(sol.x) != (n + 1, problem.nx):
        out.append(f"x has shape {np.shape(sol.x)}, expected (N + 1, n_x) = {(n + 1, problem.nx)}")
    for label in ("objective", "relaxed_objective", "eta"):
        if not isinstance(getattr(sol, label), (int, float, np.floating, np.integer)):
            out.append(f"{label} is {type(getattr(sol, label)).__name__}, not a number")
    if not out and math.isfinite(sol.objective) and math.isfinite(sol.relaxed_objective):
        if sol.relaxed_objective > sol.objective + 1e-6 * max(1.0, abs(sol.objective)):
            out.append(
                f"relaxed_objective {sol.relaxed_objective} is above objective {sol.objective} (not a lower bound)"
            )
    if not out and capabilities is not None and capabilities.switch_limits and problem.max_switches is not None:
        for count, limit, group in zip(problem.switch_counts(w), problem.max_switches, problem.mode_groups):
            if count > limit:
                out.append(f"group {group.name!r} switches {count} times, above max_switches = {limit} (switch_limits)")
    if not out and _valid_plan(problem, sol):
        out.append(f"the harness rejects the plan: {_valid_plan(problem, sol)}")
    return out


def _assert_planned(problem: Problem, sol: Solution, caps: Capabilities, where: str) -> None:
    assert sol.status in STATUSES, f"{where}: status {sol.status!r} is not one of {', '.join(STATUSES)}"
    assert sol.status in PLANNED, (
        f"{where}: status {sol.status!r} on a feasible instance ({sol.message or 'no message'})"
    )
    breaches = plan_breaches(problem, sol, caps)
    assert not breaches, f"{where}: " + "; ".join(breaches)


# --------------------------------------------------------------------------- checks
def check_solver_class(solver_name: SolverRef, options: Mapping[str, Any] | None = None) -> None:
    """The class: a Solver with a name, summary, typed capabilities and options that all have
    defaults; ``available()`` answers an Availability; ``options_json`` is a JSON object."""
    cls = registry.get(solver_name)
    assert isinstance(cls, type) and issubclass(cls, Solver), f"{_show(solver_name)} is not a solvers.Solver subclass"
    assert isinstance(getattr(cls, "name", None), str) and cls.name, "Solver.name must be a non-empty str"
    if isinstance(solver_name, str) and ":" not in solver_name:
        assert cls.name == solver_name, f"Solver.name is {cls.name!r} but it is registered as {_show(solver_name)!r}"
    assert isinstance(cls.summary, str) and cls.summary.strip(), "Solver.summary must be one non-empty line"
    assert isinstance(cls.capabilities, Capabilities), (
        f"Solver.capabilities is {type(cls.capabilities).__name__}, not a solvers.base.Capabilities"
    )
    assert cls.capabilities.open_loop or cls.capabilities.closed_loop, "capabilities: neither open nor closed loop"
    assert dataclasses.is_dataclass(cls.Options), "Solver.Options must be a dataclass"
    try:
        cls.Options()
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(f"Solver.Options() must construct with its defaults: {type(exc).__name__}: {exc}") from exc
    try:
        status = registry.availability(solver_name)
        solver = registry.create(solver_name, **dict(options or {}))
        default = registry.create(solver_name)
    except registry.PluginError as exc:
        raise AssertionError(str(exc)) from exc
    assert isinstance(status, Availability), f"available() returned {status!r}"
    for label, s in (("with the options", solver), ("with no options", default)):
        text = s.options_json()
        try:
            decoded = json.loads(text)
        except (TypeError, ValueError) as exc:
            raise AssertionError(f"options_json() {label} is not JSON: {text!r}") from exc
        assert isinstance(decoded, dict), f"options_json() {label} is not a JSON object: {text!r}"
    assert json.loads(default.options_json()) == {}, (
        f"options_json() with no options should be {{}} (only changed options), got {default.options_json()!r}"
    )


def check_expand_options(solver_name: SolverRef, instance: str, options: Mapping[str, Any] | None = None) -> None:
    """``expand_options`` gives a non-empty list of option dicts, each of which constructs."""
    problem = INSTANCES[instance]()
    cls = registry.get(solver_name)
    try:
        runs = cls.expand_options(problem, dict(options or {}))
    except (SolverError, formulations.ProblemError) as exc:
        raise NotApplicable(f"{_show(solver_name)} declines {instance}: {exc}") from exc
    assert isinstance(runs, list) and runs, f"expand_options returned {runs!r}, expected a non-empty list"
    for run in runs:
        assert isinstance(run, dict), f"expand_options returned {run!r} in its list, expected dicts"
        assert isinstance(registry.create(solver_name, **run), cls)


def _two_solves(solver_name: SolverRef, instance: str, options: Mapping[str, Any] | None):
    """Compile once, solve at x0 and again one interval later, checking both plans."""
    problem, compiled, _ = _compile(solver_name, instance, options)
    caps = registry.get(solver_name).capabilities
    p0 = _measure(problem, 0.0, problem.x0)
    first = _solve(compiled, problem.x0, 0.0, p0, "first solve")
    _assert_planned(problem, first, caps, "first solve")
    x1 = _next_state(problem, first, p0)
    p1 = _measure(problem, problem.dt_s, x1)
    second = _solve(compiled, x1, problem.dt_s, p1, "second solve (one interval later)")
    _assert_planned(problem, second, caps, "second solve (one interval later)")
    return problem, compiled, caps, p0, first


def check_solve_twice(solver_name: SolverRef, instance: str, options: Mapping[str, Any] | None = None) -> None:
    """Compile once, solve at x0 and again one interval later: both valid plans."""
    _two_solves(solver_name, instance, options)


def check_reset(solver_name: SolverRef, instance: str, options: Mapping[str, Any] | None = None) -> None:
    """Solve at x0, then one interval later, ``reset()``, and the first solve again: the same
    status and plan (what a new closed-loop run relies on). A solver that claims ``warm_start``
    has a ``reset()`` of its own (the default forgets nothing)."""
    problem, compiled, caps, p0, first = _two_solves(solver_name, instance, options)
    assert not caps.warm_start or type(compiled).reset is not Compiled.reset, (
        f"capabilities.warm_start, but {type(compiled).__name__} has no reset() of its own to forget the warm start"
    )
    try:
        compiled.reset()
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(f"reset() raised {type(exc).__name__}: {exc}") from exc
    again = _solve(compiled, problem.x0, 0.0, p0, "solve after reset()")
    _assert_planned(problem, again, caps, "solve after reset()")
    assert again.status == first.status, f"after reset(): status {again.status!r}, first solve {first.status!r}"
    np.testing.assert_array_equal(
        np.asarray(again.w, float),
        np.asarray(first.w, float),
        err_msg="after reset(), the same solve gives another mode plan (warm start kept?)",
    )


def check_bad_input(
    solver_name: SolverRef, instance: str, field: str, options: Mapping[str, Any] | None = None
) -> None:
    """NaN in ``x0`` or ``p``: a ValueError (ProblemError, SolverError) or a non-ok status, never
    a RuntimeError or other crash from inside a backend."""
    problem, compiled, _ = _compile(solver_name, instance, options)
    x0, p = problem.x0.copy(), _measure(problem, 0.0, problem.x0)
    target = x0 if field == "x0" else p
    if not target.size:
        raise NotApplicable(f"{instance} has no {field}")
    target[0] = np.nan
    try:
        sol = compiled.solve(x0, 0.0, p)
    except ValueError:
        return
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(
            f"NaN in {field}: solve raised {type(exc).__name__}: {exc}; check the input first "
            f"(problem.check_state / check_params raise a ProblemError naming it)"
        ) from exc
    assert isinstance(sol, Solution), f"NaN in {field}: solve returned {type(sol).__name__}"
    assert sol.status != "ok", (
        f"NaN in {field}: solve returned status 'ok' (validate x0 and p, or return an error status)"
    )
    assert sol.status in STATUSES, f"NaN in {field}: status {sol.status!r} is not one of {', '.join(STATUSES)}"


def check_open_loop(solver_name: SolverRef, instance: str, options: Mapping[str, Any] | None = None) -> None:
    """``benchmark.simulate.open_loop``: one planned solve, a finite trajectory and finite metrics."""
    if not registry.get(solver_name).capabilities.open_loop:
        raise NotApplicable(f"{_show(solver_name)} does not claim open_loop")
    problem, compiled, compile_s = _compile(solver_name, instance, options)
    try:
        traj = open_loop(problem, compiled, compile_s=compile_s)
    except Exception as exc:  # noqa: BLE001 - NoPlanError or a crash: the breach is the message
        raise AssertionError(f"open loop: {type(exc).__name__}: {exc}") from exc
    assert traj.step_status[0] in PLANNED, f"open loop: step status {traj.step_status[0]!r} {traj.step_message[0]}"
    assert np.isfinite(traj.x).all(), "open loop: the plant trajectory is not finite"
    row = metrics(problem, traj)
    for key in ("cost", "max_violation", "switches"):
        assert np.isfinite(row[key]), f"open loop: metric {key} = {row[key]!r}"


def check_closed_loop(
    solver_name: SolverRef, instance: str, options: Mapping[str, Any] | None = None, budget_s: float = DEFAULT_BUDGET_S
) -> None:
    """``benchmark.simulate.closed_loop`` over a few samples: every step planned (no fallback)."""
    if not registry.get(solver_name).capabilities.closed_loop:
        raise NotApplicable(f"{_show(solver_name)} does not claim closed_loop")
    problem, compiled, compile_s = _compile(solver_name, instance, options)
    start = time.perf_counter()
    try:  # timed for the budget only; what a failure means is the closed loop's to say
        compiled.solve(problem.x0.copy(), 0.0, _measure(problem, 0.0, problem.x0))
    except Exception:  # noqa: BLE001
        pass
    estimate_s = CLOSED_LOOP_STEPS * (time.perf_counter() - start)
    if estimate_s > budget_s:
        raise NotApplicable(
            f"closed loop of {_show(solver_name)} on {instance} would take ~{estimate_s:.0f} s, "
            f"over conformance_budget_s = {budget_s:g}"
        )
    try:
        traj = closed_loop(problem, compiled, t_final_s=CLOSED_LOOP_STEPS * problem.dt_s, compile_s=compile_s)
    except Exception as exc:  # noqa: BLE001 - NoPlanError or a crash: the breach is the message
        raise AssertionError(f"closed loop: {type(exc).__name__}: {exc}") from exc
    assert traj.n_steps == CLOSED_LOOP_STEPS, f"closed loop: {traj.n_steps} steps, expected {CLOSED_LOOP_STEPS}"
    bad = traj.steps_without_plan(PLANNED)
    assert not bad, f"closed loop: steps without a plan (t_s, status, message): {bad}"
    assert np.isfinite(traj.x).all(), "closed loop: the plant trajectory is not finite"
    row = metrics(problem, traj)
    for key in ("cost", "max_violation", "switches"):
        assert np.isfinite(row[key]), f"closed loop: metric {key} = {row[key]!r}"


def check_controls_held(solver_name: SolverRef, options: Mapping[str, Any] | None = None) -> None:
    """A solver that does not claim ``continuous_controls`` holds the controls at ``Problem.u_init``
    (the harness applies a plan's u as it is), on ``linear`` with a control added to its rate."""
    if registry.get(solver_name).capabilities.continuous_controls:
        raise NotApplicable(f"{_show(solver_name)} claims continuous_controls: it optimises the controls")
    problem = _with_a_control(_linear())
    solver = _solver(solver_name, options)
    try:
        compiled = solver.compile(problem)
    except SolverError as exc:
        raise NotApplicable(f"{_show(solver_name)} declines linear with a control: {exc}") from exc
    sol = _solve(compiled, problem.x0, 0.0, problem.p_default.copy(), "solve with a control")
    _assert_planned(problem, sol, registry.get(solver_name).capabilities, "solve with a control")


def check_accepts_an_instance(solver_name: SolverRef, options: Mapping[str, Any] | None = None) -> None:
    """A solver may decline instances, not all of them (or the suite would pass vacuously)."""
    declined = []
    for instance, build in INSTANCES.items():
        solver = _solver(solver_name, options)
        try:
            solver.compile(build())
            return
        except SolverError as exc:
            declined.append(f"{instance}: {exc}")
    raise AssertionError(f"{_show(solver_name)} declines every conformance instance: " + "; ".join(declined))
