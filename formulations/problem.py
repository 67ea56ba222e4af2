"""The one solver-neutral problem definition of a mixed-integer optimal control problem.

A :class:`Problem` holds CasADi symbolic expressions (the intermediate representation every
backend compiles from) plus the numbers around them: initial state, bounds, time grid, the
problem's own rule supervisor and its environment (perception). Dynamics are in partial outer
convexification form

    x' = f0(x, u, p, t) + sum_j w_j f_j(x, u, p, t),      w in {0, 1}^{n_w},

and stage cost L(x, u, p, t) + sum_j w_j L_j(x, u, p, t) (mode costs default to zero),

with the binary modes split into SOS1 groups (one group per agent: exactly one mode of each
group is active). The paper's convex combination (Chen et al. 2020, eq. 7) is the special case
f0 = 0. Path constraints g(x, u, p, t) >= 0 are hard, or soft with a slack s >= 0, g + s >= 0
and the penalty weight * s**2 added to the stage cost (eqs. 11c-d).

Everything is validated when the object is built: a malformed definition raises
:class:`ProblemError` whose message names the offending field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from .errors import ProblemError
from .limits import check_grid
from .mode_rules import ModeRules
from .parts import Agent, Environment, ModeGroup, PathConstraint, RuleSupervisor

INTEGRATORS = ("euler", "rk4")


def mode_changes(active: np.ndarray, previous: np.ndarray | int | None = None) -> np.ndarray:
    """Switch count, the one definition of the project: the number of intervals k whose active mode
    differs from interval k-1's, per column of ``active`` (shape (N,) or (N, groups), mode indices).
    With ``previous`` (the mode before interval 0, one per column) k = 0 counts too."""
    active = np.asarray(active)
    squeeze = active.ndim == 1
    active = active[:, None] if squeeze else active.reshape(len(active), -1) if active.ndim != 2 else active
    if previous is not None:
        active = np.vstack([np.broadcast_to(np.asarray(previous), (1, active.shape[1])), active])
    counts = (np.diff(active, axis=0) != 0).sum(axis=0) if len(active) > 1 else np.zeros(active.shape[1], np.int64)
    counts = counts.astype(np.int64)
    return counts[0] if squeeze else counts


def _as_column(value, length: int, field_name: str, default: float | None = None) -> np.ndarray:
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


def _check_finite(arr: np.ndarray, field_name: str, allow_inf: bool = False) -> None:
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


@dataclass(eq=False)
class Problem:
    """A mixed-integer optimal control problem on a uniform grid of N intervals over [t0, t0 + T].

    Symbols: ``x`` states, ``w`` modes (all groups stacked), ``u`` continuous controls (may be
    empty), ``p`` parameters held constant over one horizon (references that vary in time are
    expressions of ``t``, the absolute time in seconds). Numbers: ``x0`` initial state, bounds,
    ``p_default``. Grid: ``horizon_s`` (T) and ``n_intervals`` (N); the sample time of the closed
    loop is ``dt_s = T / N`` (paper: MPC at 20 Hz, T = 3 s, N = 60).
    """

    name: str
    scenario: str
    x: ca.SX
    w: ca.SX
    t: ca.SX
    mode_dynamics: Sequence[ca.SX | ca.DM]
    mode_groups: Sequence[ModeGroup]
    state_names: Sequence[str]
    x0: Sequence[float] | np.ndarray
    horizon_s: float
    n_intervals: int
    stage_cost: ca.SX | float
    terminal_cost: ca.SX | float = 0.0
    mode_costs: Sequence[ca.SX] | None = None
    drift: ca.SX | None = None
    u: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    p: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    control_names: Sequence[str] = ()
    parameter_names: Sequence[str] = ()
    x_lb: Sequence[float] | np.ndarray | float | None = None
    x_ub: Sequence[float] | np.ndarray | float | None = None
    u_lb: Sequence[float] | np.ndarray | float | None = None
    u_ub: Sequence[float] | np.ndarray | float | None = None
    u_init: Sequence[float] | np.ndarray | float | None = None
    p_default: Sequence[float] | np.ndarray | None = None
    path_constraints: Sequence[PathConstraint] = ()
    terminal_constraints: Sequence[PathConstraint] = ()
    """Hard constraints g(x, p, t) >= 0 on the last node of the horizon (e.g. Fuller's x(1) = x_T as
    two inequalities); they must not depend on u or w. Open-loop metrics check them on the final state."""
    outputs: Mapping[str, ca.SX] = field(default_factory=dict)
    agents: Sequence[Agent] = ()
    rule: RuleSupervisor | None = None
    environment: Environment | None = None
    integrator: str = "euler"
    substeps: int = 1
    plant_integrator: str = "rk4"
    plant_substeps: int = 4
    t_final_s: float | None = None
    max_switches: int | Sequence[int] | None = None
    mode_rules: ModeRules | None = None
    """Dwell times, up-time budgets, allowed transitions, forbidden times (:mod:`formulations.mode_rules`)."""
    free_end_time: tuple[float, float] | None = None
    """(T_min_s, T_max_s): the horizon's length T is a decision variable in these bounds (``horizon_s``
    its first guess; time-scaling transcription, intervals of T / N). The terminal cost and terminal
    constraints are evaluated at t = T, so ``terminal_cost=t`` minimises T. Open loop only."""
    description: str = ""
    metadata: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._validate_grid()
        self._validate_symbols()
        self._validate_numbers()
        self._validate_expressions()
        if self.mode_rules is not None:
            if not isinstance(self.mode_rules, ModeRules):
                raise ProblemError(f"mode_rules: expected a ModeRules, got {type(self.mode_rules).__name__}")
            if self.free_end_time is not None:  # durations on a grid of T / N are not linear in the modes
                raise ProblemError("mode_rules: not with a free end time (their durations need a fixed grid)")
            self.mode_rules.check(self)

    # ----------------------------------------------------------------- validation
    def _validate_grid(self) -> None:
        if not isinstance(self.horizon_s, (int, float)) or not math.isfinite(self.horizon_s) or self.horizon_s <= 0:
            raise ProblemError(f"horizon_s: must be a finite number > 0, got {self.horizon_s!r}")
        if (
            isinstance(self.n_intervals, bool)
            or not isinstance(self.n_intervals, (int, np.integer))
            or self.n_intervals < 1
        ):
            raise ProblemError(f"n_intervals: must be an integer >= 1, got {self.n_intervals!r}")
        self.n_intervals = int(self.n_intervals)
        self.horizon_s = float(self.horizon_s)
        if self.free_end_time is not None:
            bounds = tuple(self.free_end_time) if isinstance(self.free_end_time, (tuple, list)) else ()
            if not (len(bounds) == 2 and all(isinstance(b, (int, float)) and math.isfinite(b) for b in bounds)
                    and 0 < bounds[0] <= self.horizon_s <= bounds[1]):  # fmt: skip
                raise ProblemError(
                    f"free_end_time: expected (T_min_s, T_max_s) with 0 < T_min_s <= horizon_s <= T_max_s, "
                    f"got {self.free_end_time!r} (horizon_s = {self.horizon_s})"
                )
            self.free_end_time = (float(bounds[0]), float(bounds[1]))
        for name in ("integrator", "plant_integrator"):
            if getattr(self, name) not in INTEGRATORS:
                raise ProblemError(
                    f"{name}: unknown integrator {getattr(self, name)!r} (known: {', '.join(INTEGRATORS)})"
                )
        for name in ("substeps", "plant_substeps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ProblemError(f"{name}: must be an integer >= 1, got {value!r}")
        if self.t_final_s is not None and (not math.isfinite(self.t_final_s) or self.t_final_s < self.dt_s):
            raise ProblemError(f"t_final_s: must be at least one sample ({self.dt_s} s), got {self.t_final_s!r}")
        check_grid(
            self.n_intervals,
            int(self.substeps),
            int(self.plant_substeps),
            (self.t_final_s or self.horizon_s) / self.dt_s,
        )

    def _validate_symbols(self) -> None:
        _symbols("x", self.x, "states")
        _symbols("w", self.w, "modes")
        _symbols("u", self.u, "controls")
        _symbols("p", self.p, "parameters")
        if not (isinstance(self.t, ca.SX) and self.t.numel() == 1 and self.t.is_valid_input()):
            raise ProblemError("t: must be a scalar casadi.SX symbol (absolute time in s)")
        if self.nx < 1:
            raise ProblemError("x: a problem needs at least one state")
        if len(self.state_names) != self.nx:
            raise ProblemError(f"state_names: expected {self.nx} names, got {len(self.state_names)}")
        if len(self.control_names) not in (0, self.nu) or (self.nu and not self.control_names):
            raise ProblemError(f"control_names: expected {self.nu} names, got {len(self.control_names)}")
        if len(self.parameter_names) != self.np_:
            raise ProblemError(f"parameter_names: expected {self.np_} names, got {len(self.parameter_names)}")
        if not self.mode_groups:
            raise ProblemError("mode_groups: at least one SOS1 group of modes is required")
        for g, group in enumerate(self.mode_groups):
            if not group.modes:
                raise ProblemError(f"mode_groups[{g}] ({group.name}): has no modes")
            if len(set(group.modes)) != len(group.modes):
                raise ProblemError(f"mode_groups[{g}] ({group.name}): mode names must be unique, got {group.modes}")
        n_modes = sum(len(g.modes) for g in self.mode_groups)
        if self.nw != n_modes:
            raise ProblemError(f"w: {self.nw} mode symbols but mode_groups declare {n_modes} modes")
        if len(self.mode_dynamics) != self.nw:
            raise ProblemError(
                f"mode_dynamics: expected one vector field per mode ({self.nw}), got {len(self.mode_dynamics)}"
            )
        for a, agent in enumerate(self.agents):
            if not 0 <= agent.mode_group < len(self.mode_groups):
                raise ProblemError(f"agents[{a}] ({agent.name}): mode_group {agent.mode_group} out of range")
            for label, idx, size in (
                ("states", agent.states, self.nx),
                ("parameters", agent.parameters, self.np_),
                ("controls", agent.controls, self.nu),
            ):
                if any(not 0 <= i < size for i in idx):
                    raise ProblemError(f"agents[{a}] ({agent.name}): {label} index out of range 0..{size - 1}")

    def _validate_numbers(self) -> None:
        if self.max_switches is not None:
            limits = (
                np.broadcast_to(np.asarray(self.max_switches), (self.n_groups,))
                if np.ndim(self.max_switches) == 0
                else np.asarray(self.max_switches)
            )
            if limits.shape != (self.n_groups,) or not np.issubdtype(limits.dtype, np.integer) or (limits < 0).any():
                raise ProblemError(
                    f"max_switches: expected an integer >= 0 or one per mode group ({self.n_groups}), "
                    f"got {self.max_switches!r}"
                )
            self.max_switches = tuple(int(v) for v in limits)
        self.x0 = _as_column(self.x0, self.nx, "x0")
        _check_finite(self.x0, "x0")
        self.x_lb = _as_column(self.x_lb, self.nx, "x_lb", -np.inf)
        self.x_ub = _as_column(self.x_ub, self.nx, "x_ub", np.inf)
        self.u_lb = _as_column(self.u_lb, self.nu, "u_lb", -np.inf)
        self.u_ub = _as_column(self.u_ub, self.nu, "u_ub", np.inf)
        for name in ("x_lb", "x_ub", "u_lb", "u_ub"):
            _check_finite(getattr(self, name), name, allow_inf=True)
        for lo, hi in (("x_lb", "x_ub"), ("u_lb", "u_ub")):
            if (getattr(self, lo) > getattr(self, hi)).any():
                raise ProblemError(
                    f"{lo}: lower bound above {hi} at index {int(np.argmax(getattr(self, lo) > getattr(self, hi)))}"
                )
        outside = (self.x0 < self.x_lb) | (self.x0 > self.x_ub)
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise ProblemError(
                f"x0: {self.state_names[i]} = {self.x0[i]} is outside its bounds [{self.x_lb[i]}, {self.x_ub[i]}]"
            )
        mid = np.where(np.isfinite(self.u_lb) & np.isfinite(self.u_ub), 0.5 * (self.u_lb + self.u_ub), 0.0)
        self.u_init = (
            _as_column(self.u_init, self.nu, "u_init", 0.0)
            if self.u_init is not None
            else np.clip(mid, self.u_lb, self.u_ub)
        )
        _check_finite(self.u_init, "u_init")
        self.p_default = _as_column(self.p_default, self.np_, "p_default", 0.0 if self.np_ == 0 else None)
        _check_finite(self.p_default, "p_default")

    def _validate_expressions(self) -> None:
        allowed = ca.vertcat(self.x, self.u, self.p, self.t, self.w)

        def check(name: str, expr, rows: int | None, cols: int = 1, with_w: bool = False) -> ca.SX:
            expr = ca.SX(expr)
            if rows is not None and expr.shape != (rows, cols):
                raise ProblemError(f"{name}: expected shape ({rows}, {cols}), got {expr.shape}")
            if expr.size2() != cols:
                raise ProblemError(f"{name}: expected a column, got shape {expr.shape}")
            # by identity, not by name: a symbol of another problem may share a state's name
            foreign = {str(s) for s in ca.symvar(expr) if not ca.depends_on(allowed, s)}
            if foreign:
                raise ProblemError(
                    f"{name}: depends on symbols that are not states, controls, parameters or t: {sorted(foreign)}"
                )
            if not with_w and expr.numel() and ca.depends_on(expr, self.w):
                raise ProblemError(
                    f"{name}: must not depend on the modes w "
                    "(outer convexification puts w only in front of the mode dynamics)"
                )
            return expr

        self.mode_dynamics = [check(f"mode_dynamics[{j}]", f, self.nx) for j, f in enumerate(self.mode_dynamics)]
        self.drift = check("drift", self.drift if self.drift is not None else ca.SX.zeros(self.nx), self.nx)
        self.stage_cost = check("stage_cost", self.stage_cost, 1)
        self.terminal_cost = check("terminal_cost", self.terminal_cost, 1)
        if self.mode_costs is None:
            self.mode_costs = [ca.SX(0.0)] * self.nw
        if len(self.mode_costs) != self.nw:
            raise ProblemError(f"mode_costs: expected one stage cost per mode ({self.nw}), got {len(self.mode_costs)}")
        self.mode_costs = [check(f"mode_costs[{j}]", c, 1) for j, c in enumerate(self.mode_costs)]
        checked = []
        for c, con in enumerate(self.path_constraints):
            label = f"path_constraints[{c}] ({con.name})"
            expr = check(label, con.expr, None)
            weight = _as_column(con.slack_weight, expr.numel(), f"{label}.slack_weight")
            _check_finite(weight, f"{label}.slack_weight")
            if (weight < 0).any():
                raise ProblemError(f"{label}.slack_weight: must be >= 0")
            if con.mode is not None:
                self.global_mode_index(con.mode, f"{label}.mode")
            checked.append(PathConstraint(con.name, expr, con.soft, tuple(weight), con.mode))
        self.path_constraints = checked
        terminal = []
        for c, con in enumerate(self.terminal_constraints):
            label = f"terminal_constraints[{c}] ({con.name})"
            if con.soft:
                raise ProblemError(f"{label}: terminal constraints are hard; put a soft one in terminal_cost")
            if con.mode is not None:
                raise ProblemError(f"{label}.mode: no mode is on at the end of the horizon; use a path constraint")
            expr = check(label, con.expr, None)
            if self.nu and expr.numel() and ca.depends_on(expr, self.u):
                raise ProblemError(f"{label}: must not depend on the controls u (the last node has none)")
            terminal.append(PathConstraint(con.name, expr))
        self.terminal_constraints = terminal
        self.outputs = {k: check(f"outputs[{k!r}]", v, None) for k, v in self.outputs.items()}
        w_mid = np.concatenate([np.full(len(g.modes), 1.0 / len(g.modes)) for g in self.mode_groups])
        assert self.u_init is not None and self.p_default is not None  # arrays since _validate_numbers
        at_x0 = (self.x0, self.u_init, self.p_default, 0.0)
        xdot = np.asarray(self.xdot_function(self.x0, w_mid, self.u_init, self.p_default, 0.0))
        if not np.isfinite(xdot).all():
            raise ProblemError("mode_dynamics: evaluate to NaN or inf at x0 with the default parameters")
        for name, fn in (("stage_cost", self.stage_cost_function), ("mode_costs", self.mode_cost_function)):
            if not np.isfinite(np.asarray(fn(*at_x0))).all():
                raise ProblemError(f"{name}: evaluates to NaN or inf at x0 with the default parameters")
        if not np.isfinite(np.asarray(self.terminal_cost_function(self.x0, self.p_default, 0.0))).all():
            raise ProblemError("terminal_cost: evaluates to NaN or inf at x0 with the default parameters")

    # ----------------------------------------------------------------- sizes and grid
    @cached_property
    def nx(self) -> int:
        return int(self.x.numel())

    @cached_property
    def nw(self) -> int:
        return int(self.w.numel())

    @cached_property
    def nu(self) -> int:
        return int(self.u.numel())

    @cached_property
    def np_(self) -> int:
        return int(self.p.numel())

    @property
    def dt_s(self) -> float:
        """Interval length T / N in seconds; also the sample time of the closed loop."""
        return self.horizon_s / self.n_intervals

    @property
    def n_groups(self) -> int:
        return len(self.mode_groups)

    @cached_property
    def group_slices(self) -> list[slice]:
        """Slice of ``w`` for each SOS1 group."""
        out, start = [], 0
        for group in self.mode_groups:
            out.append(slice(start, start + len(group.modes)))
            start += len(group.modes)
        return out

    def mode_index(self, name: str, group: int | None = None) -> int:
        """Index of a mode within its group, by name; raises ProblemError for an unknown name."""
        groups = self.mode_groups if group is None else [self.mode_groups[group]]
        for g in groups:
            if name in g.modes:
                return g.modes.index(name)
        known = sorted({m for g in groups for m in g.modes})
        raise ProblemError(f"mode: unknown mode name {name!r} (known: {', '.join(known)})")

    def global_mode_index(self, name: str, field_name: str = "mode") -> int:
        """The index in w of ``"mode"`` (unique across groups) or ``"group.mode"``."""
        group, _, mode = name.rpartition(".") if "." in name else ("", "", name)
        found = [
            sl.start + g.modes.index(mode)
            for sl, g in zip(self.group_slices, self.mode_groups)
            if mode in g.modes and group in ("", g.name)
        ]
        if len(found) != 1:
            why = "is in several groups: write group.mode" if found else "names no mode"
            raise ProblemError(f"{field_name}: {name!r} {why} (groups: {', '.join(g.name for g in self.mode_groups)})")
        return found[0]

    def modes_to_w(self, active: Sequence[int] | np.ndarray) -> np.ndarray:
        """Binary w vector from the active mode index of each group."""
        active = np.asarray(active, dtype=int).reshape(-1)
        if active.shape != (self.n_groups,):
            raise ProblemError(f"mode: expected one active mode per group ({self.n_groups}), got shape {active.shape}")
        w = np.zeros(self.nw)
        for sl, j, group in zip(self.group_slices, active, self.mode_groups):
            if not 0 <= j < len(group.modes):
                raise ProblemError(f"mode: index {j} out of range for group {group.name!r}")
            w[sl.start + j] = 1.0
        return w

    def w_to_modes(self, w: np.ndarray) -> np.ndarray:
        """Active mode index per group (argmax of each group's slice) for one w vector."""
        w = np.asarray(w, dtype=float).reshape(-1)
        return np.array([int(np.argmax(w[sl])) for sl in self.group_slices])

    def switch_counts(self, w: np.ndarray) -> list[int]:
        """Changes of the active mode in each group along a plan ``w`` (rows = intervals, columns = w)."""
        w = np.asarray(w, dtype=float).reshape(-1, self.nw)
        active = np.array([self.w_to_modes(row) for row in w], dtype=np.int64).reshape(len(w), self.n_groups)
        return [int(n) for n in mode_changes(active)]

    # ----------------------------------------------------------------- compiled CasADi functions
    @cached_property
    def xdot_expr(self) -> ca.SX:
        """x' = f0 + sum_j w_j f_j as one expression."""
        assert self.drift is not None  # _validate_expressions sets it (zeros if not given)
        out = self.drift
        for j, f in enumerate(self.mode_dynamics):
            out = out + self.w[j] * f
        return out

    @cached_property
    def xdot_function(self) -> ca.Function:
        return ca.Function(
            "xdot", [self.x, self.w, self.u, self.p, self.t], [self.xdot_expr], ["x", "w", "u", "p", "t"], ["xdot"]
        )

    @cached_property
    def stage_cost_function(self) -> ca.Function:
        return ca.Function(
            "stage_cost", [self.x, self.u, self.p, self.t], [self.stage_cost], ["x", "u", "p", "t"], ["l"]
        )

    @cached_property
    def mode_cost_function(self) -> ca.Function:
        """Stage cost of each mode, (n_w x 1): the stage cost is L + sum_j w_j L_j."""
        assert self.mode_costs is not None  # _validate_expressions sets it (zeros if not given)
        return ca.Function(
            "mode_costs",
            [self.x, self.u, self.p, self.t],
            [ca.vertcat(*self.mode_costs)],
            ["x", "u", "p", "t"],
            ["l_modes"],
        )

    @cached_property
    def terminal_cost_function(self) -> ca.Function:
        return ca.Function("terminal_cost", [self.x, self.p, self.t], [self.terminal_cost], ["x", "p", "t"], ["phi"])

    @cached_property
    def terminal_constraint_function(self) -> ca.Function:
        """g_T(x, p, t) stacked over all terminal constraints (>= 0)."""
        return ca.Function(
            "g_terminal",
            [self.x, self.p, self.t],
            [ca.vertcat(ca.SX(0, 1), *[c.expr for c in self.terminal_constraints])],
            ["x", "p", "t"],
            ["g"],
        )

    def _constraints(self, soft: bool) -> list[PathConstraint]:
        return [c for c in self.path_constraints if c.soft == soft]

    @cached_property
    def soft_constraint_function(self) -> ca.Function:
        """g_soft(x, u, p, t) stacked over all soft constraints (>= -slack)."""
        return ca.Function(
            "g_soft",
            [self.x, self.u, self.p, self.t],
            [ca.vertcat(ca.SX(0, 1), *[c.expr for c in self._constraints(True)])],
        )

    @cached_property
    def hard_constraint_function(self) -> ca.Function:
        return ca.Function(
            "g_hard",
            [self.x, self.u, self.p, self.t],
            [ca.vertcat(ca.SX(0, 1), *[c.expr for c in self._constraints(False)])],
        )

    def constraint_modes(self, soft: bool) -> np.ndarray:
        """Per row of the soft (or hard) constraint function: the index in w of the mode it depends
        on (see :class:`PathConstraint`), -1 for a constraint that always holds."""
        return self._constraint_modes[soft]

    @cached_property
    def _constraint_modes(self) -> dict[bool, np.ndarray]:
        """:meth:`constraint_modes` of both kinds, resolved once (the metrics ask at every node)."""
        out = {}
        for soft in (True, False):
            rows = [
                np.full(c.expr.numel(), -1 if c.mode is None else self.global_mode_index(c.mode))
                for c in self._constraints(soft)
            ]
            out[soft] = np.concatenate(rows).astype(np.int64) if rows else np.zeros(0, np.int64)
        return out

    def mode_factor(self, w: ca.SX | np.ndarray, soft: bool) -> ca.SX | np.ndarray:
        """1, or w_j for a row that holds only while mode j is on: the factor of each constraint row
        (outer convexification). ``w`` is CasADi SX (the NLP's w_k) or NumPy (a plan's row)."""
        modes = self.constraint_modes(soft)
        if isinstance(w, ca.SX):
            return ca.vertcat(ca.SX(0, 1), *[w[int(j)] if j >= 0 else ca.SX(1.0) for j in modes])
        w = np.nan_to_num(np.asarray(w, float).reshape(-1), nan=1.0)  # no plan known: the row counts
        return np.where(modes >= 0, w[np.maximum(modes, 0)], 1.0)

    @cached_property
    def slack_weights(self) -> np.ndarray:
        return np.concatenate([np.asarray(c.slack_weight, float) for c in self._constraints(True)] or [np.zeros(0)])

    @cached_property
    def output_function(self) -> ca.Function:
        names = list(self.outputs)
        return ca.Function(
            "outputs", [self.x, self.u, self.p, self.t], [self.outputs[k] for k in names], ["x", "u", "p", "t"], names
        )

    def check_params(self, p: np.ndarray, field_name: str = "p") -> np.ndarray:
        """Validate a parameter vector given at solve time (shape and finiteness)."""
        p = _as_column(p, self.np_, field_name)
        _check_finite(p, field_name)
        return p

    def check_state(self, x: np.ndarray, field_name: str = "x0") -> np.ndarray:
        """Validate a state vector given at solve time (shape and finiteness)."""
        x = _as_column(x, self.nx, field_name)
        _check_finite(x, field_name)
        return x

    def separability(self) -> str:
        """Why the problem does not split into one problem per agent, or "" if it does (Remark 2).

        Checked on the expression graph: the agents partition the states; each agent's dynamics,
        path constraints and cost terms depend only on its own states, modes, controls and
        parameters (no global task couples them).
        """
        if not self.agents:
            return "no agents declared"
        owner_x = np.full(self.nx, -1)
        for a, agent in enumerate(self.agents):
            if (owner_x[list(agent.states)] >= 0).any():
                return f"agents[{a}] ({agent.name}) shares states with another agent"
            owner_x[list(agent.states)] = a
        if (owner_x < 0).any():
            return f"state {self.state_names[int(np.argmax(owner_x < 0))]} belongs to no agent"

        owner = self.symbol_owners()
        variables = {s.element_hash() for s in ca.symvar(ca.vertcat(self.x, self.w, self.u, self.p))}

        def depends(expr: ca.SX) -> set:
            """The owners (agent index, or None for no agent) of the variables ``expr`` depends on."""
            hashes = [s.element_hash() for s in ca.symvar(expr)]
            return {a for h in hashes if h in variables for a in owner.get(h, {None})}

        for a, agent in enumerate(self.agents):
            if depends(self.xdot_expr[list(agent.states)]) - {a}:
                return f"the dynamics of {agent.name} depend on another agent's variables"
        rows = [c.expr for c in [*self.path_constraints, *self.terminal_constraints]] + [
            ca.gradient(self.stage_cost, self.x),
            ca.gradient(ca.SX(self.terminal_cost), self.x),
        ]
        for expr in rows:
            for r in range(expr.numel()):
                owners = depends(expr[r]) - {None}
                if len(owners) > 1:
                    return "a cost or constraint term couples agents " + ", ".join(
                        self.agents[a].name for a in sorted(owners)
                    )
        return ""

    def symbol_owners(self) -> dict[int, set[int]]:
        """The agents (indices) owning each state, mode, control and parameter, by ``element_hash``."""
        owner: dict[int, set[int]] = {}
        for a, agent in enumerate(self.agents):
            modes = ca.vertsplit(self.w[self.group_slices[agent.mode_group]])
            mine = [*(self.x[i] for i in agent.states), *modes, *(self.u[i] for i in agent.controls)]
            for s in [*mine, *(self.p[i] for i in agent.parameters)]:
                owner.setdefault(s.element_hash(), set()).add(a)
        return owner

    def with_changes(self, **changes) -> Problem:
        """A copy with some fields replaced, validated again (e.g. ``with_changes(n_intervals=20)``)."""
        fields = {k: getattr(self, k) for k in self.__dataclass_fields__}
        fields.update(changes)
        return Problem(**fields)
