"""Deliberately broken solvers, loaded by tests through ``module:Class`` paths."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formulations.spec import FloatOrInf
from solvers.base import Capabilities, Compiled, Solution, Solver


class _Raises(Compiled):
    def solve(self, x0, t0_s, p):
        raise RuntimeError("solver exploded")


class CrashingSolver(Solver):
    """Raises inside every solve."""

    name = "crashing"

    def compile(self, problem):
        return _Raises(problem)


class _BadShape(Compiled):
    def solve(self, x0, t0_s, p):
        return Solution("ok", np.ones((1, 1)), np.zeros((1, 0)))


class BadShapeSolver(Solver):
    """Returns a plan of the wrong shape."""

    name = "bad_shape"

    def compile(self, problem):
        return _BadShape(problem)


class _FailsLater(Compiled):
    """A good plan (always mode 0) on the first solve, then exceptions: the harness falls back."""

    def __init__(self, problem):
        super().__init__(problem)
        self.calls = 0

    def solve(self, x0, t0_s, p):
        self.calls += 1
        if self.calls > 1:
            raise RuntimeError("lost the licence server")
        pr = self.problem
        w = np.tile(pr.modes_to_w([0] * pr.n_groups), (pr.n_intervals, 1))
        return Solution("ok", w, np.zeros((pr.n_intervals, pr.nu)))


class FailsLaterSolver(Solver):
    name = "fails_later"

    def compile(self, problem):
        return _FailsLater(problem)


class UnavailableSolver(Solver):
    """Says it cannot run here, as a solver without its package would."""

    name = "unavailable"

    @classmethod
    def available(cls):
        from solvers.base import Availability

        return Availability.MISSING_PACKAGE

    def compile(self, problem):
        raise ImportError("no module named 'imaginary_solver'")


class OpenLoopOnlySolver(Solver):
    """Declares that it cannot run in closed loop."""

    name = "open_loop_only"
    capabilities = Capabilities(closed_loop=False)

    def compile(self, problem):
        return _BadShape(problem)


# ----------------------------------------------------------------- process-level faults (harness tests)


def _first_mode_plan(problem) -> Solution:
    w = np.tile(problem.modes_to_w([0] * problem.n_groups), (problem.n_intervals, 1))
    return Solution("ok", w, np.tile(problem.u_init, (problem.n_intervals, 1)))


class _Fault(Compiled):
    def __init__(self, problem, fault):
        super().__init__(problem)
        self.fault = fault

    def solve(self, x0, t0_s, p):
        self.fault()
        return _first_mode_plan(self.problem)


def _abort():
    import os

    print("about to abort", flush=True)
    os.abort()


def _segfault():
    import ctypes

    ctypes.string_at(0)


def _sigkill():  # what the kernel's out-of-memory killer does
    import os
    import signal

    os.kill(os.getpid(), signal.SIGKILL)


def _hang():
    import time

    while True:
        time.sleep(1)


class AbortingSolver(Solver):
    """Calls os.abort() inside the solve, as a native solver hitting an assertion does."""

    name = "aborting"

    def compile(self, problem):
        return _Fault(problem, _abort)


class SegfaultingSolver(Solver):
    """Dereferences a null pointer inside the solve."""

    name = "segfaulting"

    def compile(self, problem):
        return _Fault(problem, _segfault)


class OomKilledSolver(Solver):
    """Gets SIGKILL inside the solve, as from the out-of-memory killer."""

    name = "oom_killed"

    def compile(self, problem):
        return _Fault(problem, _sigkill)


class HangingSolver(Solver):
    """Never returns from its solve."""

    name = "hanging"

    def compile(self, problem):
        return _Fault(problem, _hang)


@dataclass(frozen=True)
class SleepyOptions:
    seconds: float = 0.3


class SleepySolver(Solver):
    """Sleeps, then applies the first mode: a slow but well-behaved solver (for kill -9 tests)."""

    name = "sleepy"
    Options = SleepyOptions

    def compile(self, problem):
        import time

        return _Fault(problem, lambda: time.sleep(self.options.seconds))


@dataclass(frozen=True)
class WaitingOptions:
    flag: str = ""
    max_wait_s: float = 120.0


class WaitingSolver(Solver):
    """Waits until the file ``flag`` exists (at most ``max_wait_s``), then applies the first mode:
    a run that lasts exactly as long as a test needs it to."""

    name = "waiting"
    Options = WaitingOptions

    def compile(self, problem):
        import os
        import time

        def wait():
            deadline = time.monotonic() + self.options.max_wait_s
            while not os.path.exists(self.options.flag) and time.monotonic() < deadline:
                time.sleep(0.05)

        return _Fault(problem, wait)


# ----------------------------------------------------------------- problem plugins, seeds, notices


def small_problem(n_intervals: int = 6, v_max_mps: float = 1.0, horizon_s: float = 0.6):
    """A one-state problem with a speed bound (for problem-plugin tests)."""
    from tests_helpers import switch_problem

    return switch_problem(
        "small",
        lambda x: {"stage_cost": (x - 0.5) ** 2},
        x_lb=-v_max_mps,
        x_ub=v_max_mps,
        horizon_s=horizon_s,
        n_intervals=n_intervals,
    )


def unbounded_small_problem(v_max_mps: FloatOrInf = math.inf, n_intervals: int = 6):
    """small_problem whose speed bound may be inf (no bound): an option that takes inf, never NaN."""
    return small_problem(n_intervals, v_max_mps)


def any_options_problem(**options):
    """small_problem, taking any keyword (unchecked: no annotation says what they are)."""
    return small_problem()


def seeded_small_problem(seed: int = 0, n_intervals: int = 6):
    """small_problem with a start drawn from the seed: a generated scenario."""
    problem = small_problem(n_intervals)
    x0 = float(np.random.default_rng(seed).uniform(-0.5, 0.5))
    return problem.with_changes(x0=[x0], scenario=f"seeded_small_{seed}")


COST_WEIGHT_ENV = "MIOCP_TEST_COST_WEIGHT"


def weighted_small_problem():
    """small_problem with its stage cost times a weight read from the environment (default 3): one
    name for two problems, as when a scenario's definition changes between two runs."""
    import os

    problem = small_problem()
    weight = float(os.environ.get(COST_WEIGHT_ENV, "3.0"))
    return problem.with_changes(stage_cost=weight * problem.stage_cost, scenario="weighted_small")


def raising_problem():
    """A builder that fails in its own code."""
    raise RuntimeError("builder exploded")


def not_a_problem():
    """A builder that returns something else."""
    return {"x": 1}


class _Random(Compiled):
    def __init__(self, problem, seed):
        super().__init__(problem)
        self.seed = seed
        self.reset()

    def reset(self):
        self.rng = np.random.default_rng(self.seed)

    def solve(self, x0, t0_s, p):
        pr = self.problem
        active = self.rng.integers(0, len(pr.mode_groups[0].modes), size=pr.n_intervals)
        w = np.array([pr.modes_to_w([a] * pr.n_groups) for a in active])
        return Solution("ok", w, np.tile(pr.u_init, (pr.n_intervals, 1)))


class RandomSolver(Solver):
    """Random modes drawn from the run's seed (Solver.seed): one distinct row per repetition."""

    name = "random"

    def compile(self, problem):
        return _Random(problem, self.seed)


class NoticeSolver(Solver):
    """Announces a (pretend) long compile step through solvers.base.notify."""

    name = "notice"

    def compile(self, problem):
        from solvers.base import notify

        notify("pretending to compile the NLP functions to C (about 1 s)")
        return _Fault(problem, lambda: None)


class HintedUnavailableSolver(UnavailableSolver):
    """Unavailable, and says what to install."""

    name = "hinted_unavailable"
    install_hint = "pip install imaginary-solver"


def needs_a_horizon(horizon_s: float, n_intervals: int = 6):
    """A builder with a required option."""
    return small_problem(n_intervals, horizon_s=horizon_s)


def geared_vehicle(
    n_intervals: int = 6,
    horizon_s: float = 0.6,
    v0_mps: float = 0.5,
    gear1_top_mps: float = 1.0,
    terminal_weight: float = 0.0,
):
    """A vehicle in gear1, gear2 or braking: position_m' = velocity_mps, velocity_mps' = the mode's
    acceleration minus a drag of 0.1 sqrt(velocity_mps), which is NaN once the velocity is negative
    (braking through a standstill turns the plant state NaN; a negative v0_mps fails the build's
    check at x0). gear1's top speed is a vanishing constraint: it holds only in gear1. Cost: the
    integral of (position_m - 1)^2, plus terminal_weight times it at the end."""
    import casadi as ca

    from formulations import ModeGroup, PathConstraint, Problem

    x, w, t = ca.SX.sym("x", 2), ca.SX.sym("w", 3), ca.SX.sym("t")
    return Problem(
        name="geared_vehicle",
        scenario="geared_vehicle",
        x=x,
        w=w,
        t=t,
        drift=ca.vertcat(x[1], -0.1 * ca.sqrt(x[1])),
        mode_dynamics=[ca.vertcat(0, 1.0), ca.vertcat(0, 0.5), ca.vertcat(0, -2.0)],
        mode_groups=[ModeGroup("gear", ("gear1", "gear2", "brake"))],
        state_names=["position_m", "velocity_mps"],
        x0=[0.0, v0_mps],
        path_constraints=[PathConstraint("gear1_top_speed", gear1_top_mps - x[1], mode="gear1")],
        stage_cost=(x[0] - 1.0) ** 2,
        terminal_cost=terminal_weight * (x[0] - 1.0) ** 2,
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        integrator="euler",
        plant_integrator="euler",
        plant_substeps=1,
    )


# ----------------------------------------------------------------- hooks (tests/test_hooks.py)
THREADS_ENV = "PLUGIN_TEST_THREADS"
"""The variable ThreadCappedSolver's hook sets in its workers' environment."""


class EnvReportingSolver(Solver):
    """Says, as a notice at compile time, what $PLUGIN_TEST_THREADS its worker got; plans mode 0."""

    name = "env_reporting"

    def compile(self, problem):
        import os

        from solvers.base import notify

        notify(f"{self.name}: {THREADS_ENV}={os.environ.get(THREADS_ENV, 'unset')}")
        return _Fault(problem, lambda: None)


class ThreadCappedSolver(EnvReportingSolver):
    """Caps its (pretend) threads through the hook: $PLUGIN_TEST_THREADS = the cores of one run."""

    name = "thread_capped"

    @classmethod
    def limit_threads(cls, env, cores):
        env.setdefault(THREADS_ENV, str(cores))


class PluginBaselineSolver(Solver):
    """A baseline of a plugin: the report draws the other solvers beside it."""

    name = "plugin_baseline"
    baseline = True

    def compile(self, problem):
        return _Fault(problem, lambda: None)


class NoFiguresSolver(Solver):
    """Runs that stay out of per-solver trajectory figures when there are others to draw."""

    name = "no_figures"
    trajectory_figures = False

    def compile(self, problem):
        return _Fault(problem, lambda: None)


class ExplainingSolver(Solver):
    """Says how its defaults solve a problem (``show SCENARIO``)."""

    name = "explaining"

    @classmethod
    def explain_defaults(cls, problem):
        return f"one guess per interval ({problem.n_intervals})"

    def compile(self, problem):
        return _Fault(problem, lambda: None)
