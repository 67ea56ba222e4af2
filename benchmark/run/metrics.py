"""Metrics of a trajectory, named as the results contract names them (:mod:`benchmark.contract`:
a name outside it is refused when the runner sets it on its :class:`~benchmark.contract.ResultRow`).

Everything is evaluated with the problem's own functions and the ground-truth parameters:

- ``cost``: the integral of L + sum_j w_j L_j along the plant (as the plant integrates it) plus
  dt sum_c P_c max(0, -g_c)^2 at each sample, i.e. eq. (10) over the run with the slack at its
  smallest feasible value u = max(0, d - distance); open loop adds the terminal cost.
- ``max_violation``: the largest violation of any constraint of the problem, in the unit of that
  constraint: path constraints g(x, u, p, t) >= 0, hard and soft (max(0, -g) at every sample
  time), the state bounds (max(0, x_lb - x, x - x_ub) at every sample time), the control bounds
  (per interval), and in open loop the terminal constraints g_T(x(T)) >= 0 on the final state
  (in closed loop every solve's horizon ends beyond the run, so they do not apply).
  ``worst_constraint`` names where it is (``safe_distance[1]``, ``x_ub[velocity_mps]``,
  ``u_lb[heat]``, ``terminal:x_final[0]``; empty when nothing is violated).
- ``integral_violation``: the same violations integrated over the run, dt times their sum over
  components and intervals (the terminal ones excluded). For the NSB problems the unit is metres
  (metre-seconds).
- ``min_distance``: minimum of the problem's ``distance`` output (metres) where it has one.
- ``switches``: changes of the applied mode, over all groups; ``switches_per_agent`` per group.
- ``mean_step_ms`` / ``median_step_ms`` / ``max_step_ms``: time of one sampling instant (all agents
  together), over the run's solves (open loop: its one solve).
"""

from __future__ import annotations

import json

import numpy as np

from formulations.mode_rules import count_violations
from formulations.problem import Problem

from .simulate import Trajectory, at_nodes, evaluate_outputs

__all__ = [
    "metrics",
    "trajectory_cost",
    "violations",
]


def _constraint_values(problem: Problem, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Soft and hard constraint values at every sample time, shapes (n + 1, n_soft) and (n + 1, n_hard);
    a mode-dependent row is w_j g there, w_j of the interval that starts at the node (0 where the plan
    has its mode off, and at the last node: it cannot be violated there)."""
    n = len(traj.t_s)
    w = np.vstack([np.asarray(traj.w, float).reshape(-1, problem.nw), np.zeros((1, problem.nw))])[:n]
    w = np.nan_to_num(w, nan=1.0)  # no plan known: the row counts
    values = []
    for soft, function in ((True, problem.soft_constraint_function), (False, problem.hard_constraint_function)):
        modes = problem.constraint_modes(soft)
        factor = np.where(modes >= 0, w[:, np.maximum(modes, 0)], 1.0) if modes.size else np.ones((n, 0))
        values.append(at_nodes(function, problem, traj)[0].reshape(n, -1) * factor)
    return values[0], values[1]


def _dt(problem: Problem, traj: Trajectory) -> float:
    """The trajectory's interval length (a free-end-time plan's T / N), else the problem's."""
    return traj.dt_s if np.isfinite(traj.dt_s) else problem.dt_s


def _node_durations(problem: Problem, traj: Trajectory, n_nodes: int) -> np.ndarray | None:
    """The weight of each of the first ``n_nodes`` nodes in the penalty and violation integrals: the
    duration of the interval it starts (the last node: the last interval's), where the plan's
    intervals are unequal; None where they are all ``_dt``."""
    if traj.interval_s is None:
        return None
    h = np.asarray(traj.interval_s, float)
    return np.r_[h, h[-1:]][:n_nodes]


def trajectory_cost(problem: Problem, traj: Trajectory, soft: np.ndarray) -> float:
    """Eq. (10) over the trajectory: the plant's stage-cost integrals plus dt * P * max(0, -g)^2 at
    every sample of an interval (ground-truth parameters); in open loop, like the OCP, also at the
    last node, plus the terminal cost (not for a run that stopped before the horizon's end)."""
    ocp_end = _reaches_ocp_end(traj)
    n = len(traj.w) + (1 if ocp_end else 0)  # the OCP penalises node N too
    weights = problem.slack_weights
    per_node = np.maximum(0.0, -soft[:n]) ** 2 @ weights if weights.size else np.zeros(n)
    h = _node_durations(problem, traj, n)
    penalty = _dt(problem, traj) * float(per_node.sum()) if h is None else float(h @ per_node)
    cost = float(traj.stage_cost.sum()) + penalty
    if ocp_end:
        cost += float(problem.terminal_cost_function(traj.x[-1], traj.p_true[-1], traj.t_s[-1]))
    return cost


def _reaches_ocp_end(traj: Trajectory) -> bool:
    """An open-loop run that applied its whole plan: the OCP's own end (terminal cost and
    constraints) is its last state."""
    return traj.mode == "open_loop" and not traj.stopped


def _labels(name: str, rows: int) -> list[str]:
    return [name] if rows == 1 else [f"{name}[{i}]" for i in range(rows)]


def violations(
    problem: Problem, traj: Trajectory, values: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, list[str], np.ndarray, list[str]]:
    """Every constraint's violation along the run: per sample time (n + 1 rows; control bounds
    per interval, repeated at the last sample) one column per constraint row, with its label;
    and the terminal constraints' violations (open loop) with theirs. All are >= 0. ``values``:
    the soft and hard path-constraint values if already evaluated."""
    soft, hard = values if values is not None else _constraint_values(problem, traj)
    columns, labels = [], []
    for kind, rows_of_kind in ((True, soft), (False, hard)):
        start = 0
        for con in [c for c in problem.path_constraints if c.soft == kind]:
            rows = con.expr.numel()
            columns.append(np.maximum(0.0, -rows_of_kind[:, start : start + rows]))
            labels += _labels(con.name, rows)
            start += rows
    x = traj.x
    for side, excess in (("x_lb", problem.x_lb - x), ("x_ub", x - problem.x_ub)):
        bounded = np.isfinite(problem.x_lb if side == "x_lb" else problem.x_ub)
        columns.append(np.maximum(0.0, excess[:, bounded]))
        labels += [f"{side}[{name}]" for name, b in zip(problem.state_names, bounded) if b]
    u = traj.node_controls(problem)
    for side, excess in (("u_lb", problem.u_lb - u), ("u_ub", u - problem.u_ub)):
        bounded = np.isfinite(problem.u_lb if side == "u_lb" else problem.u_ub)
        columns.append(np.maximum(0.0, excess[:, bounded]))
        labels += [f"{side}[{name}]" for name, b in zip(problem.control_names, bounded) if b]
    path = np.hstack([c.reshape(len(traj.t_s), -1) for c in columns]) + 0.0  # + 0.0: no -0.0
    terminal, terminal_labels = np.zeros(0), []
    if _reaches_ocp_end(traj) and problem.terminal_constraints:  # the OCP's own end, not the run's
        g_t = np.asarray(problem.terminal_constraint_function(traj.x[-1], traj.p_true[-1], traj.t_s[-1])).ravel()
        terminal = np.maximum(0.0, -g_t) + 0.0
        terminal_labels = [
            f"terminal:{label}" for con in problem.terminal_constraints for label in _labels(con.name, con.expr.numel())
        ]
    return path, labels, terminal, terminal_labels


def worst(path: np.ndarray, labels: list[str], terminal: np.ndarray, terminal_labels: list[str]) -> tuple[float, str]:
    """The largest violation and the label of the constraint it belongs to ("" when none)."""
    values = np.concatenate([path.max(axis=0) if path.size else np.zeros(0), terminal])
    if not values.size or values.max() <= 0.0:
        return 0.0, ""
    k = int(np.argmax(values))
    return float(values[k]), [*labels, *terminal_labels][k]


def _integral(problem: Problem, traj: Trajectory, path: np.ndarray, dt: float) -> float:
    """The path violation integrated over the intervals (the value at each interval's start node)."""
    if not path.size:
        return 0.0
    h = _node_durations(problem, traj, len(path) - 1)
    return float(dt * path[:-1].sum()) if h is None else float(h @ path[:-1].sum(axis=1))


def metrics(problem: Problem, traj: Trajectory) -> dict:
    """The metric columns of one results row (columns of :class:`~benchmark.contract.ResultRow`)."""
    values = _constraint_values(problem, traj)
    path, labels, terminal, terminal_labels = violations(problem, traj, values)
    max_violation, worst_constraint = worst(path, labels, terminal, terminal_labels)
    dt = _dt(problem, traj)
    per_agent = problem.switch_counts(traj.w)
    outputs = evaluate_outputs(problem, traj) if "distance" in problem.outputs else {}
    step_ms = traj.step_ms
    finite_eta = traj.eta[np.isfinite(traj.eta)]
    cost = trajectory_cost(problem, traj, values[0])
    row = {
        "cost": cost,
        "switches": int(sum(per_agent)),
        "switches_per_agent": json.dumps(per_agent),
        "max_violation": max_violation,
        "worst_constraint": worst_constraint,
        "mode_violations": int(sum(count_violations(problem, traj.w).values())),
        "integral_violation": _integral(problem, traj, path, dt),
        "min_distance": float(outputs["distance"].min()) if outputs else float("nan"),
        "eta": float(finite_eta.max()) if finite_eta.size else float("nan"),
        "mean_step_ms": float(step_ms.mean()) if step_ms.size else float("nan"),
        "median_step_ms": float(np.median(step_ms)) if step_ms.size else float("nan"),
        "max_step_ms": float(step_ms.max()) if step_ms.size else float("nan"),
        "solve_s": float(step_ms.sum() / 1e3),
        "compile_s": float(traj.compile_s),
        "n_steps": int(traj.n_steps),
    }
    if traj.mode == "open_loop" and np.isfinite(traj.relaxed_objective).any():
        relaxed = float(traj.relaxed_objective[0])
        row["relaxed_cost"] = relaxed
        if _reaches_ocp_end(traj):  # a plan applied in part has no cost to compare with the OCP's
            row["gap"] = (cost - relaxed) / max(abs(cost), 1e-12)
    return row
