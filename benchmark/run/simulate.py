"""Open-loop and closed-loop simulation of a compiled solver on its problem.

Closed loop is Algorithm 1 of Chen et al. (2020), generic over problems and solvers: at every
sample measure (the problem's environment), solve, apply the first interval's modes, integrate
the plant over one sample. The plant is the problem's own dynamics integrated by the problem's
``plant_integrator`` (RK4 with sub-steps unless the problem says otherwise), the measured
parameters held over the sample.
Open loop solves once at t = 0 and applies the whole plan.

Each solve is timed here, around ``Compiled.solve``, so that every backend is timed alike.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pandas as pd

from formulations.errors import MiocpBenchError
from formulations.integrators import NumericCall, plant_step_function
from formulations.problem import Problem, ProblemError
from solvers.base import Compiled, Solution
from solvers.status import PLANNED, STATUSES, VERDICTS, worst_status

__all__ = [
    "MODES",
    "NoPlanError",
    "PlantStateError",
    "Trajectory",
    "closed_loop",
    "open_loop",
    "evaluate_outputs",
    "at_nodes",
    "worst_status",
]

MODES = ("closed_loop", "open_loop")
"""How a case runs: closed-loop MPC (:func:`closed_loop`) or one open-loop solve (:func:`open_loop`)."""


class NoPlanError(MiocpBenchError, RuntimeError):
    """A step gave no usable plan and there was none to fall back on; ``status`` says why
    (the solver's own ``infeasible``, ``timeout`` or ``limit``, else ``error``)."""

    def __init__(self, message: str, status: str = "error"):
        super().__init__(message)
        self.status = status


class PlantStateError(MiocpBenchError, RuntimeError):
    """The simulated plant state turned NaN or inf: the run stopped there. The message names the
    states, the sample and its time; ``trajectory`` holds what the run did before (every state
    finite), so that its row still has the metrics of those steps."""

    def __init__(self, message: str, trajectory: Trajectory):
        super().__init__(message)
        self.trajectory = trajectory


@dataclass
class Trajectory:
    """What a run did, per sample: states at the n + 1 sample times, and per interval the applied
    modes, relaxed controls (first interval, NaN without), controls, measured parameters, solve
    time and status. ``p_true`` are the ground-truth parameters at each sample time (metrics);
    ``stage_cost`` is the integral of L + sum_j w_j L_j over each interval, from the plant."""

    mode: str
    t_s: np.ndarray
    x: np.ndarray
    w: np.ndarray
    w_rel: np.ndarray
    u: np.ndarray
    p: np.ndarray
    p_true: np.ndarray
    step_ms: np.ndarray
    step_status: list[str]
    step_message: list[str]
    eta: np.ndarray
    relaxed_objective: np.ndarray
    compile_s: float = float("nan")
    stage_cost: np.ndarray = field(default_factory=lambda: np.zeros(0))
    extra: dict = field(default_factory=dict)
    dt_s: float = float("nan")
    """The length of its intervals: the problem's dt, or T / N of a free-end-time plan."""
    interval_s: np.ndarray | None = None
    """The durations of an open-loop plan's intervals where the solver chose them (``Solution.interval_s``,
    switching-time optimisation); None: every interval lasts ``dt_s``."""
    fell_back: list[bool] = field(default_factory=list)
    """Per step: it gave no plan of its own (its status says why), the previous plan, shifted, was applied."""
    stopped: str = ""
    """Why the run ended before its end (the plant state turned non-finite), "" when it ran to the end."""

    @property
    def n_steps(self) -> int:
        return len(self.step_ms)

    def steps_without_plan(self, planned: tuple[str, ...] = PLANNED) -> list[tuple[float, str, str]]:
        """(t_s to the ms, status, message) of every step whose status is not in ``planned`` or
        that gave no plan of its own (the previous one applied)."""
        fell_back = self.fell_back or [False] * self.n_steps
        return [
            (round(float(t), 3), s, m)
            for t, s, m, back in zip(self.t_s, self.step_status, self.step_message, fell_back)
            if back or s not in planned
        ]

    def node_controls(self, problem: Problem) -> np.ndarray:
        """Controls at each sample time: those of the interval starting there, the last one repeated."""
        if len(self.u):
            return np.vstack([self.u, self.u[-1:]])
        return np.tile(problem.u_init, (len(self.t_s), 1))

    def to_frame(self, problem: Problem) -> pd.DataFrame:
        """One row per sample time (the last row holds only the final state)."""
        n, rows = len(self.w), len(self.t_s)
        frame = {"t_s": self.t_s}
        for i, name in enumerate(problem.state_names):
            frame[name] = self.x[:, i]

        def pad(values, fill=np.nan) -> np.ndarray:
            values = np.asarray(values, dtype=object if isinstance(fill, str) else float)
            return np.concatenate([values, np.full((rows - len(values), *values.shape[1:]), fill, dtype=values.dtype)])

        active = np.array([problem.w_to_modes(w) for w in self.w]).reshape(n, problem.n_groups)
        for g, group in enumerate(problem.mode_groups):
            frame[f"mode_{group.name}"] = pad(active[:, g])
        mode_labels = [f"{g.name}_{m}" for g in problem.mode_groups for m in g.modes]
        for j, label in enumerate(mode_labels):
            frame[f"w_{label}"] = pad(self.w[:, j])
            frame[f"w_rel_{label}"] = pad(self.w_rel[:, j])
        for j, name in enumerate(problem.control_names):
            frame[name] = pad(self.u[:, j])
        for j, name in enumerate(problem.parameter_names):
            frame[f"measured_{name}"] = pad(self.p[:, j])
        if problem.outputs:
            outs = evaluate_outputs(problem, self)
            for key, values in outs.items():
                for i in range(values.shape[1]):
                    frame[f"{key}_{i + 1}" if values.shape[1] > 1 else key] = values[:, i]
        frame["stage_cost"] = pad(self.stage_cost)
        frame["step_ms"] = pad(self.step_ms)
        frame["eta"] = pad(self.eta)
        frame["relaxed_objective"] = pad(self.relaxed_objective)
        for key in sorted({k for step in self.extra.get("steps", []) for k in step}):
            column = [step.get(key) for step in self.extra["steps"]]
            numeric = all(isinstance(v, (int, float, np.number)) or v is None for v in column)
            frame[f"solver_{key}"] = (
                pad([np.nan if v is None else v for v in column])
                if numeric
                else pad(["" if v is None else str(v) for v in column], "")
            )
        frame["step_status"] = pad(self.step_status, "")
        frame["step_message"] = pad(self.step_message, "")
        return pd.DataFrame(frame)


def at_nodes(function: ca.Function, problem: Problem, traj: Trajectory) -> list[np.ndarray]:
    """A function f(x, u, p, t) of the problem at every sample time of ``traj``, with the ground-truth
    parameters: one (n_nodes, size) array per output (entries of a matrix output row by row). One
    call of the function mapped over the nodes: the numbers of one call per node, without the
    conversions of a call per node."""
    u = traj.node_controls(problem)
    n = len(traj.t_s)
    args = [np.asarray(a, float).reshape(n, -1).T for a in (traj.x, u, traj.p_true, traj.t_s)]
    outputs = function.map(n)(*args)
    outputs = outputs if isinstance(outputs, (list, tuple)) else [outputs]
    values = []
    for k, value in enumerate(outputs):
        rows, cols = function.size_out(k)
        values.append(np.asarray(value, float).reshape(rows, n, cols).transpose(1, 0, 2).reshape(n, -1))
    return values


def evaluate_outputs(problem: Problem, traj: Trajectory) -> dict[str, np.ndarray]:
    """The problem's named outputs at each sample time, with the ground-truth parameters."""
    if not problem.outputs:
        return {}
    return dict(zip(problem.outputs, at_nodes(problem.output_function, problem, traj)))


def _valid_plan(problem: Problem, sol: Solution) -> str:
    """An empty string if ``sol`` is a usable plan, else what is wrong with it."""
    w = np.asarray(sol.w, dtype=float)
    if sol.status not in STATUSES:
        return f"status {sol.status!r} is not one of {', '.join(STATUSES)}"
    if w.shape != (problem.n_intervals, problem.nw):
        return f"mode plan has shape {w.shape}, expected {(problem.n_intervals, problem.nw)}"
    if not np.isfinite(w).all():
        return "mode plan is not finite"
    binary = (w == 0.0) | (w == 1.0)
    starts = [sl.start for sl in problem.group_slices]
    one_per_group = np.abs(np.add.reduceat(w, starts, axis=1) - 1.0) <= 1e-8 + 1e-5  # np.allclose's test
    if not (binary.all() and one_per_group.all()):
        bad = np.flatnonzero(~(np.logical_and.reduceat(binary, starts, axis=1) & one_per_group).all(axis=0))[0]
        return f"mode plan of group {problem.mode_groups[bad].name!r} is not binary SOS1"
    if np.shape(sol.u) != (problem.n_intervals, problem.nu) or not np.isfinite(sol.u).all():
        return (
            f"control plan has shape {np.shape(sol.u)} or is not finite, expected {(problem.n_intervals, problem.nu)}"
        )
    if sol.interval_s is not None:
        h = np.asarray(sol.interval_s, dtype=float)
        if h.shape != (problem.n_intervals,) or not np.isfinite(h).all() or (h < 0).any() or not h.sum() > 0:
            return (
                f"interval durations have shape {h.shape} or are not finite and >= 0, expected ({problem.n_intervals},)"
            )
    return ""


class _Recorder:
    """Collects one run's per-sample records."""

    def __init__(self, problem: Problem):
        self.problem = problem
        self.x: list[np.ndarray] = []  # per sample: the plant's state, time, inputs, parameters
        self.t: list[float] = []
        self.w: list[np.ndarray] = []
        self.u: list[np.ndarray] = []
        self.p: list[np.ndarray] = []
        self.p_true: list[np.ndarray] = []
        self.w_rel: list[np.ndarray] = []  # per step: what the solver returned
        self.step_ms: list[float] = []
        self.status: list[str] = []
        self.message: list[str] = []
        self.eta: list[float] = []
        self.relaxed: list[float] = []
        self.fell_back: list[bool] = []  # per step: no plan of its own, the previous one applied
        self.last: Solution | None = None
        self.stage_cost: list[float] = []
        self.extra: list[dict] = []  # per step, what a solver reports beyond the contract (nodes, gap, bound)

    def advance(self, plant, x, w, u, p, t_s: float, dt_s: float) -> np.ndarray:
        """Integrate the plant over one interval; keep the stage-cost integral of the interval."""
        x_next, q = plant(x, w, u, p, t_s, dt_s)
        self.stage_cost.append(float(q[0]))
        return x_next

    def truncate(self, intervals: int, steps: int) -> None:
        """Keep the first ``intervals`` intervals (with their states, one more) and ``steps`` solves."""
        for rows in (self.w, self.u, self.p, self.stage_cost):
            del rows[intervals:]
        for nodes in (self.x, self.t, self.p_true):
            del nodes[intervals + 1 :]
        per_step = (self.step_ms, self.status, self.message, self.fell_back, self.extra, self.w_rel, self.eta)
        for solves in (*per_step, self.relaxed):
            del solves[steps:]

    def non_finite(self, x_next: np.ndarray, k: int, t_next_s: float, steps: int) -> str:
        """If the state after interval ``k`` (at sample k + 1, ``t_next_s``) is NaN or inf: the
        records cut back to the ``k`` intervals and ``steps`` solves before, and the message naming
        the states; else ""."""
        bad = ~np.isfinite(x_next)
        if not bad.any():
            return ""
        names = ", ".join(f"{n} = {v}" for n, v, b in zip(self.problem.state_names, x_next, bad) if b)
        self.truncate(k, steps)
        kept = f"the {k} interval{'s' if k > 1 else ''} before {'are' if k > 1 else 'is'} kept" if k else "none before"
        return (
            f"the plant state turned non-finite at sample {k + 1} (t = {t_next_s:.3f} s), integrating the "
            f"plan from t = {self.t[-1]:.3f} s: {names}; the run stopped there ({kept})"
        )

    def solve(
        self,
        compiled: Compiled,
        x: np.ndarray,
        t_s: float,
        p: np.ndarray,
        fallback: tuple[np.ndarray, np.ndarray] | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Time one solve; return the mode and control plans to apply (a fallback on failure)."""
        start = time.perf_counter()
        try:
            sol = compiled.solve(x, t_s, p)
            breach = _valid_plan(self.problem, sol)
            if breach and sol.message:
                breach = f"{breach} ({sol.message})"
        except Exception as exc:  # noqa: BLE001 - a solver crash is a failed step, recorded
            sol, breach = None, f"{type(exc).__name__}: {exc}"
        self.step_ms.append(1e3 * (time.perf_counter() - start))
        self.last = sol
        nw = self.problem.nw
        if breach:  # the solver's own verdict (infeasible, timeout, limit) if it gave one, in both modes
            status = sol.status if sol is not None and sol.status in VERDICTS else "error"
            if fallback is None:
                raise NoPlanError(
                    f"step at t = {t_s:.3f} s gave no plan and there is none to fall back on: {breach}", status
                )
            self.status.append(status)
            self.fell_back.append(True)
            self.message.append(f"{breach}; the previous plan, shifted, was applied")
            self.extra.append({})
            self.w_rel.append(np.full(nw, np.nan))
            self.eta.append(np.nan)
            self.relaxed.append(np.nan)
            return fallback
        assert sol is not None  # a solve without a breach returned a plan
        self.status.append(sol.status)
        self.fell_back.append(False)
        self.message.append(sol.message)
        self.extra.append(dict(sol.extra))
        self.w_rel.append(np.asarray(sol.w_rel[0], float) if sol.w_rel is not None else np.full(nw, np.nan))
        self.eta.append(sol.eta)
        self.relaxed.append(sol.relaxed_objective)
        return np.asarray(sol.w, float), np.asarray(sol.u, float).reshape(self.problem.n_intervals, self.problem.nu)

    def trajectory(self, mode: str, compile_s: float) -> Trajectory:
        pr = self.problem

        def stack(rows: list, width: int) -> np.ndarray:
            return np.asarray(rows, dtype=float).reshape(len(rows), width)

        return Trajectory(
            mode=mode,
            t_s=np.asarray(self.t, float),
            x=stack(self.x, pr.nx),
            w=stack(self.w, pr.nw),
            w_rel=stack(self.w_rel, pr.nw),
            u=stack(self.u, pr.nu),
            p=stack(self.p, pr.np_),
            p_true=stack(self.p_true, pr.np_),
            step_ms=np.asarray(self.step_ms, float),
            step_status=self.status,
            step_message=self.message,
            fell_back=list(self.fell_back),
            eta=np.asarray(self.eta, float),
            relaxed_objective=np.asarray(self.relaxed, float),
            compile_s=compile_s,
            dt_s=pr.dt_s,
            stage_cost=np.asarray(self.stage_cost, float),
            extra={"steps": self.extra},
        )


def _environment(problem: Problem):
    env = problem.environment
    if env is None:
        return (lambda t, x, memory: problem.p_default), (lambda t, x: problem.p_default)
    return env.measure, env.truth


def closed_loop(
    problem: Problem,
    compiled: Compiled,
    t_final_s: float | None = None,
    compile_s: float = float("nan"),
    t0_s: float = 0.0,
) -> Trajectory:
    """Algorithm 1: measure, solve, apply the first interval, integrate; from x0 at t0_s for
    t_final_s seconds (default the problem's)."""
    if problem.free_end_time is not None:
        raise ProblemError("free_end_time: a free-end-time problem runs open loop only (its horizon is the answer)")
    t_final_s = t_final_s if t_final_s is not None else problem.settings.run_length_s(problem.horizon_s)
    if not (np.isfinite(t_final_s) and t_final_s >= problem.dt_s):
        raise ProblemError(f"t_final_s: must be at least one sample ({problem.dt_s} s), got {t_final_s!r}")
    n_steps = int(round(t_final_s / problem.dt_s))
    plant = NumericCall(plant_step_function(problem))
    measure, truth = _environment(problem)
    memory: dict = {}
    compiled.reset()
    rec = _Recorder(problem)
    x, dt = problem.x0.copy(), problem.dt_s
    plan = None
    for k in range(n_steps + 1):
        t = t0_s + k * dt
        rec.x.append(x)
        rec.t.append(t)
        rec.p_true.append(truth(t, x))
        if k == n_steps:
            break
        p = measure(t, x, memory)
        rec.p.append(p)
        fallback = (
            None if plan is None else (np.vstack([plan[0][1:], plan[0][-1:]]), np.vstack([plan[1][1:], plan[1][-1:]]))
        )
        plan = rec.solve(compiled, x, t, p, fallback)
        w0, u0 = plan[0][0], plan[1][0]
        rec.w.append(w0)
        rec.u.append(u0)
        x = rec.advance(plant, x, w0, u0, p, t, dt)
        stopped = rec.non_finite(x, k, t + dt, steps=k)
        if stopped:
            traj = rec.trajectory("closed_loop", compile_s)
            traj.stopped = stopped
            raise PlantStateError(stopped, traj)
    return rec.trajectory("closed_loop", compile_s)


def open_loop(
    problem: Problem,
    compiled: Compiled,
    compile_s: float = float("nan"),
    x0: np.ndarray | None = None,
    t0_s: float = 0.0,
) -> Trajectory:
    """One solve from x0 (default: the problem's) at t0_s; the whole plan is applied to the plant
    over the horizon. With a state and time of a closed loop, it is one MPC step, evaluated.

    The OCP is evaluated as posed: the parameters measured at t0_s hold over the horizon, for
    the plant and for the metrics, so that ``cost`` and the solver's ``relaxed_cost`` compare.
    """
    plant = NumericCall(plant_step_function(problem))
    measure, _ = _environment(problem)
    compiled.reset()
    rec = _Recorder(problem)
    x = problem.x0.copy() if x0 is None else problem.check_state(x0).copy()
    p = measure(t0_s, x, {})
    w_plan, u_plan = rec.solve(compiled, x, t0_s, p, None)
    dt = problem.dt_s
    if problem.free_end_time is not None:  # the plan's own intervals, T / N
        last = rec.last
        end_time_s = last.end_time_s if last is not None else float("nan")
        if not (np.isfinite(end_time_s) and end_time_s > 0):  # the solver's verdict, if it gave one
            status = last.status if last is not None and last.status != "ok" else "error"
            why = last.message if last is not None and last.message else f"end time {end_time_s!r}"
            raise NoPlanError(f"free end time: the plan has no end time ({why})", status)
        dt = end_time_s / problem.n_intervals
    chosen = rec.last.interval_s if rec.last is not None else None  # a plan of unequal intervals (sto)
    durations = np.full(problem.n_intervals, dt) if chosen is None else np.asarray(chosen, float)
    times = t0_s + (np.arange(problem.n_intervals + 1) * dt if chosen is None else np.r_[0.0, np.cumsum(durations)])
    stopped = ""
    for k in range(problem.n_intervals + 1):
        t = float(times[k])
        rec.x.append(x)
        rec.t.append(t)
        rec.p_true.append(p)  # the OCP as posed: metrics use the parameters the solver saw
        if k == problem.n_intervals:
            break
        rec.p.append(p)
        rec.w.append(w_plan[k])
        rec.u.append(u_plan[k])
        x = rec.advance(plant, x, w_plan[k], u_plan[k], p, t, float(durations[k]))
        stopped = rec.non_finite(x, k, float(times[k + 1]), steps=1)
        if stopped:
            break
    traj = rec.trajectory("open_loop", compile_s)
    n = len(traj.w)  # the plan's intervals applied (fewer if the plant state turned non-finite)
    traj.dt_s = dt if chosen is None else float(durations.mean())
    traj.interval_s = None if chosen is None else durations[:n]
    if rec.last is not None and rec.last.w_rel is not None:
        traj.w_rel = np.asarray(rec.last.w_rel, float).reshape(problem.n_intervals, problem.nw)[:n]
    if stopped:
        traj.stopped = stopped
        raise PlantStateError(stopped, traj)
    return traj
