"""The checks a :class:`~formulations.problem.Problem` runs on its inputs when it is built.

Each step takes what the constructor was given (lists, scalars, numbers as CasADi or Python
values) and sets the problem's attribute to its one normalised type (float arrays, SX columns,
lists, tuples), or raises :class:`~formulations.errors.ProblemError` naming the field. The
Problem calls them in order: grid, symbols, numbers, expressions; each later step relies on the
attributes the earlier ones set.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .errors import ProblemError
from .limits import check_grid
from .parts import PathConstraint
from .settings import check_t_final

if TYPE_CHECKING:
    from .problem import Problem

Numbers = Sequence[float] | np.ndarray | float | None
"""What a bound, an initial guess or a default may be given as: one number for all, or one per entry."""


def as_column(value: Any, length: int, field_name: str, default: float | None = None) -> np.ndarray:
    """``value`` as a float array of shape (length,): a scalar broadcast, a row or column flattened."""
    if value is None:
        if default is None:
            raise ProblemError(f"{field_name}: a value is required")
        value = default
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{field_name}: expected numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(length, float(arr))
    arr = arr.reshape(-1) if arr.ndim == 2 and 1 in arr.shape else arr
    if arr.shape != (length,):
        raise ProblemError(f"{field_name}: expected shape ({length},), got {np.shape(value)}")
    return arr.copy()


def check_finite(arr: np.ndarray, field_name: str, allow_inf: bool = False) -> None:
    """A ProblemError at the first NaN (or inf, unless ``allow_inf``) of ``arr``."""
    bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if bad.any():
        raise ProblemError(
            f"{field_name}: contains {'NaN' if allow_inf else 'NaN or inf'} at index {int(np.flatnonzero(bad)[0])}"
        )


def _symbols(name: str, expr: ca.SX, size_name: str) -> ca.SX:
    if not isinstance(expr, ca.SX):
        raise ProblemError(f"{name}: expected a casadi.SX column of symbols, got {type(expr).__name__}")
    if expr.numel() and (expr.size2() != 1 or not expr.is_valid_input()):
        raise ProblemError(f"{name}: must be a column of purely symbolic casadi.SX entries ({size_name})")
    return expr


def grid(horizon_s: float, n_intervals: int, free_end_time: Any) -> tuple[float, int, tuple[float, float] | None]:
    """The horizon T > 0, the number of intervals N >= 1 and the free end-time bounds, checked."""
    if not isinstance(horizon_s, (int, float)) or not math.isfinite(horizon_s) or horizon_s <= 0:
        raise ProblemError(f"horizon_s: must be a finite number > 0, got {horizon_s!r}")
    if isinstance(n_intervals, bool) or not isinstance(n_intervals, (int, np.integer)) or n_intervals < 1:
        raise ProblemError(f"n_intervals: must be an integer >= 1, got {n_intervals!r}")
    horizon_s = float(horizon_s)
    if free_end_time is None:
        return horizon_s, int(n_intervals), None
    bounds = tuple(free_end_time) if isinstance(free_end_time, (tuple, list)) else ()
    if not (len(bounds) == 2 and all(isinstance(b, (int, float)) and math.isfinite(b) for b in bounds)
            and 0 < bounds[0] <= horizon_s <= bounds[1]):  # fmt: skip
        raise ProblemError(
            f"free_end_time: expected (T_min_s, T_max_s) with 0 < T_min_s <= horizon_s <= T_max_s, "
            f"got {free_end_time!r} (horizon_s = {horizon_s})"
        )
    return horizon_s, int(n_intervals), (float(bounds[0]), float(bounds[1]))


def check_settings(problem: Problem) -> None:
    """The run length at least one sample, and the grid with the settings' sub-steps within the limits."""
    settings = problem.settings
    check_t_final(settings.t_final_s, problem.dt_s)
    check_grid(
        problem.n_intervals,
        settings.discretisation.substeps,
        settings.plant.substeps,
        settings.run_length_s(problem.horizon_s) / problem.dt_s,
    )


def check_symbols(problem: Problem, n_mode_dynamics: int) -> None:
    """The symbols, their names, the mode groups and the agents' indices fit together."""
    pr = problem
    _symbols("x", pr.x, "states")
    _symbols("w", pr.w, "modes")
    _symbols("u", pr.u, "controls")
    _symbols("p", pr.p, "parameters")
    if not (isinstance(pr.t, ca.SX) and pr.t.numel() == 1 and pr.t.is_valid_input()):
        raise ProblemError("t: must be a scalar casadi.SX symbol (absolute time in s)")
    if pr.nx < 1:
        raise ProblemError("x: a problem needs at least one state")
    if len(pr.state_names) != pr.nx:
        raise ProblemError(f"state_names: expected {pr.nx} names, got {len(pr.state_names)}")
    if len(pr.control_names) not in (0, pr.nu) or (pr.nu and not pr.control_names):
        raise ProblemError(f"control_names: expected {pr.nu} names, got {len(pr.control_names)}")
    if len(pr.parameter_names) != pr.np_:
        raise ProblemError(f"parameter_names: expected {pr.np_} names, got {len(pr.parameter_names)}")
    if not pr.mode_groups:
        raise ProblemError("mode_groups: at least one SOS1 group of modes is required")
    for g, group in enumerate(pr.mode_groups):
        if not group.modes:
            raise ProblemError(f"mode_groups[{g}] ({group.name}): has no modes")
        if len(set(group.modes)) != len(group.modes):
            raise ProblemError(f"mode_groups[{g}] ({group.name}): mode names must be unique, got {group.modes}")
    n_modes = sum(len(g.modes) for g in pr.mode_groups)
    if pr.nw != n_modes:
        raise ProblemError(f"w: {pr.nw} mode symbols but mode_groups declare {n_modes} modes")
    if n_mode_dynamics != pr.nw:
        raise ProblemError(f"mode_dynamics: expected one vector field per mode ({pr.nw}), got {n_mode_dynamics}")
    for a, agent in enumerate(pr.agents):
        if not 0 <= agent.mode_group < len(pr.mode_groups):
            raise ProblemError(f"agents[{a}] ({agent.name}): mode_group {agent.mode_group} out of range")
        for label, idx, size in (
            ("states", agent.states, pr.nx),
            ("parameters", agent.parameters, pr.np_),
            ("controls", agent.controls, pr.nu),
        ):
            if any(not 0 <= i < size for i in idx):
                raise ProblemError(f"agents[{a}] ({agent.name}): {label} index out of range 0..{size - 1}")


def switch_limits(max_switches: int | Sequence[int] | None, n_groups: int) -> tuple[int, ...] | None:
    """The switch limit of each mode group (one number is every group's), or None for no limit."""
    if max_switches is None:
        return None
    limits = (
        np.broadcast_to(np.asarray(max_switches), (n_groups,))
        if np.ndim(max_switches) == 0
        else np.asarray(max_switches)
    )
    if limits.shape != (n_groups,) or not np.issubdtype(limits.dtype, np.integer) or (limits < 0).any():
        raise ProblemError(
            f"max_switches: expected an integer >= 0 or one per mode group ({n_groups}), got {max_switches!r}"
        )
    return tuple(int(v) for v in limits)


def set_numbers(
    problem: Problem,
    x0: Numbers,
    bounds: tuple[Numbers, Numbers, Numbers, Numbers],
    u_init: Numbers,
    p_default: Numbers,
) -> None:
    """The initial state, the bounds (x_lb, x_ub, u_lb, u_ub), u_init and p_default as float arrays."""
    pr = problem
    pr.x0 = as_column(x0, pr.nx, "x0")
    check_finite(pr.x0, "x0")
    pr.x_lb = as_column(bounds[0], pr.nx, "x_lb", -np.inf)
    pr.x_ub = as_column(bounds[1], pr.nx, "x_ub", np.inf)
    pr.u_lb = as_column(bounds[2], pr.nu, "u_lb", -np.inf)
    pr.u_ub = as_column(bounds[3], pr.nu, "u_ub", np.inf)
    for name in ("x_lb", "x_ub", "u_lb", "u_ub"):
        check_finite(getattr(pr, name), name, allow_inf=True)
    for lo, hi in (("x_lb", "x_ub"), ("u_lb", "u_ub")):
        if (getattr(pr, lo) > getattr(pr, hi)).any():
            raise ProblemError(
                f"{lo}: lower bound above {hi} at index {int(np.argmax(getattr(pr, lo) > getattr(pr, hi)))}"
            )
    outside = (pr.x0 < pr.x_lb) | (pr.x0 > pr.x_ub)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise ProblemError(f"x0: {pr.state_names[i]} = {pr.x0[i]} is outside its bounds [{pr.x_lb[i]}, {pr.x_ub[i]}]")
    mid = np.where(np.isfinite(pr.u_lb) & np.isfinite(pr.u_ub), 0.5 * (pr.u_lb + pr.u_ub), 0.0)
    pr.u_init = as_column(u_init, pr.nu, "u_init", 0.0) if u_init is not None else np.clip(mid, pr.u_lb, pr.u_ub)
    check_finite(pr.u_init, "u_init")
    pr.p_default = as_column(p_default, pr.np_, "p_default", 0.0 if pr.np_ == 0 else None)
    check_finite(pr.p_default, "p_default")


class _Expressions:
    """Checks an expression of ``problem``: its shape, its symbols (the problem's own) and w only where allowed."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.allowed = ca.vertcat(problem.x, problem.u, problem.p, problem.t, problem.w)

    def __call__(self, name: str, expr: Any, rows: int | None, cols: int = 1, with_w: bool = False) -> ca.SX:
        expr = ca.SX(expr)
        if rows is not None and expr.shape != (rows, cols):
            raise ProblemError(f"{name}: expected shape ({rows}, {cols}), got {expr.shape}")
        if expr.size2() != cols:
            raise ProblemError(f"{name}: expected a column, got shape {expr.shape}")
        # by identity, not by name: a symbol of another problem may share a state's name
        foreign = {str(s) for s in ca.symvar(expr) if not ca.depends_on(self.allowed, s)}
        if foreign:
            raise ProblemError(
                f"{name}: depends on symbols that are not states, controls, parameters or t: {sorted(foreign)}"
            )
        if not with_w and expr.numel() and ca.depends_on(expr, self.problem.w):
            raise ProblemError(
                f"{name}: must not depend on the modes w "
                "(outer convexification puts w only in front of the mode dynamics)"
            )
        return expr


def set_expressions(
    problem: Problem,
    dynamics: tuple[Sequence[Any], ca.SX | None],
    costs: tuple[Any, Any, Sequence[Any] | None],
    constraints: tuple[Sequence[PathConstraint], Sequence[PathConstraint]],
    outputs: Mapping[str, Any],
) -> None:
    """The dynamics (mode fields, drift), costs (stage, terminal, per mode), path and terminal
    constraints and outputs as SX columns of the problem's symbols; then each evaluated at x0."""
    pr, check = problem, _Expressions(problem)
    mode_dynamics, drift = dynamics
    stage_cost, terminal_cost, mode_costs = costs
    pr.mode_dynamics = [check(f"mode_dynamics[{j}]", f, pr.nx) for j, f in enumerate(mode_dynamics)]
    pr.drift = check("drift", drift if drift is not None else ca.SX.zeros(pr.nx), pr.nx)
    pr.stage_cost = check("stage_cost", stage_cost, 1)
    pr.terminal_cost = check("terminal_cost", terminal_cost, 1)
    mode_costs = [ca.SX(0.0)] * pr.nw if mode_costs is None else mode_costs
    if len(mode_costs) != pr.nw:
        raise ProblemError(f"mode_costs: expected one stage cost per mode ({pr.nw}), got {len(mode_costs)}")
    pr.mode_costs = [check(f"mode_costs[{j}]", c, 1) for j, c in enumerate(mode_costs)]
    pr.path_constraints = [_path_constraint(pr, check, c, con) for c, con in enumerate(constraints[0])]
    pr.terminal_constraints = [_terminal_constraint(pr, check, c, con) for c, con in enumerate(constraints[1])]
    pr.outputs = {k: check(f"outputs[{k!r}]", v, None) for k, v in outputs.items()}
    _check_at_x0(pr)


def _path_constraint(pr: Problem, check: _Expressions, c: int, con: PathConstraint) -> PathConstraint:
    label = f"path_constraints[{c}] ({con.name})"
    expr = check(label, con.expr, None)
    weight = as_column(con.slack_weight, expr.numel(), f"{label}.slack_weight")
    check_finite(weight, f"{label}.slack_weight")
    if (weight < 0).any():
        raise ProblemError(f"{label}.slack_weight: must be >= 0")
    if con.mode is not None:
        pr.global_mode_index(con.mode, f"{label}.mode")
    return PathConstraint(con.name, expr, con.soft, tuple(weight), con.mode)


def _terminal_constraint(pr: Problem, check: _Expressions, c: int, con: PathConstraint) -> PathConstraint:
    label = f"terminal_constraints[{c}] ({con.name})"
    if con.soft:
        raise ProblemError(f"{label}: terminal constraints are hard; put a soft one in terminal_cost")
    if con.mode is not None:
        raise ProblemError(f"{label}.mode: no mode is on at the end of the horizon; use a path constraint")
    expr = check(label, con.expr, None)
    if pr.nu and expr.numel() and ca.depends_on(expr, pr.u):
        raise ProblemError(f"{label}: must not depend on the controls u (the last node has none)")
    return PathConstraint(con.name, expr)


def _check_at_x0(pr: Problem) -> None:
    """Dynamics and costs finite at x0 with the middle of every mode group and the default parameters."""
    w_mid = np.concatenate([np.full(len(g.modes), 1.0 / len(g.modes)) for g in pr.mode_groups])
    at_x0 = (pr.x0, pr.u_init, pr.p_default, 0.0)
    xdot = np.asarray(pr.xdot_function(pr.x0, w_mid, pr.u_init, pr.p_default, 0.0))
    if not np.isfinite(xdot).all():
        raise ProblemError("mode_dynamics: evaluate to NaN or inf at x0 with the default parameters")
    for name, fn in (("stage_cost", pr.stage_cost_function), ("mode_costs", pr.mode_cost_function)):
        if not np.isfinite(np.asarray(fn(*at_x0))).all():
            raise ProblemError(f"{name}: evaluates to NaN or inf at x0 with the default parameters")
    if not np.isfinite(np.asarray(pr.terminal_cost_function(pr.x0, pr.p_default, 0.0))).all():
        raise ProblemError("terminal_cost: evaluates to NaN or inf at x0 with the default parameters")
