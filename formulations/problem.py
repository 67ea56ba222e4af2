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

Everything is validated when the object is built (:mod:`formulations.problem_checks`): a
malformed definition raises :class:`ProblemError` whose message names the offending field. How the
scenario runs around the problem (the NLP's integrator, the plant simulation, the run length) is
its ``settings`` (:mod:`formulations.settings`).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from functools import cached_property

import casadi as ca
import numpy as np

from . import problem_checks as checks
from .errors import ProblemError
from .mode_rules import ModeRules
from .parts import Agent, Environment, ModeGroup, PathConstraint, RuleSupervisor
from .problem_checks import Numbers, as_column, check_finite
from .settings import INTEGRATORS, ScenarioSettings

__all__ = [
    "INTEGRATORS",
    "Agent",
    "Environment",
    "ModeGroup",
    "PathConstraint",
    "Problem",
    "ProblemError",
    "RuleSupervisor",
    "ScenarioSettings",
    "mode_changes",
]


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


@dataclass(eq=False, init=False)
class Problem:
    """A mixed-integer optimal control problem on a uniform grid of N intervals over [t0, t0 + T].

    Symbols: ``x`` states, ``w`` modes (all groups stacked), ``u`` continuous controls (may be
    empty), ``p`` parameters held constant over one horizon (references that vary in time are
    expressions of ``t``, the absolute time in seconds). Numbers: ``x0`` initial state, bounds,
    ``p_default``. Grid: ``horizon_s`` (T) and ``n_intervals`` (N); the sample time of the closed
    loop is ``dt_s = T / N`` (paper: MPC at 20 Hz, T = 3 s, N = 60).

    What is not the OCP but how its scenario runs is ``settings`` (:class:`ScenarioSettings`: the
    NLP's integrator and sub-steps, the plant's, the closed-loop run length). The keywords
    ``integrator``, ``substeps``, ``plant_integrator``, ``plant_substeps`` and ``t_final_s`` are
    accepted too and go into it (over ``settings`` where both are given); the properties of those
    names read it.

    The constructor takes numbers as lists, scalars or arrays and expressions as SX or numbers;
    once built, every attribute has its one type (float arrays, SX columns, lists, tuples).
    """

    name: str
    scenario: str
    x: ca.SX
    w: ca.SX
    t: ca.SX
    mode_dynamics: list[ca.SX]
    mode_groups: Sequence[ModeGroup]
    state_names: Sequence[str]
    x0: np.ndarray
    horizon_s: float
    n_intervals: int
    stage_cost: ca.SX
    terminal_cost: ca.SX
    mode_costs: list[ca.SX]
    """Stage cost L_j of each mode (zeros where not given): the stage cost is L + sum_j w_j L_j."""
    drift: ca.SX
    """f0, the dynamics without a mode's term (zeros where not given)."""
    u: ca.SX
    p: ca.SX
    control_names: Sequence[str]
    parameter_names: Sequence[str]
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    u_init: np.ndarray
    p_default: np.ndarray
    path_constraints: list[PathConstraint]
    terminal_constraints: list[PathConstraint]
    """Hard constraints g(x, p, t) >= 0 on the last node of the horizon (e.g. Fuller's x(1) = x_T as
    two inequalities); they must not depend on u or w. Open-loop metrics check them on the final state."""
    outputs: dict[str, ca.SX]
    agents: Sequence[Agent]
    rule: RuleSupervisor | None
    environment: Environment | None
    max_switches: tuple[int, ...] | None
    """The switch limit of each mode group (the ``cia`` solver's), None for none."""
    mode_rules: ModeRules | None
    """Dwell times, up-time budgets, allowed transitions, forbidden times (:mod:`formulations.mode_rules`)."""
    free_end_time: tuple[float, float] | None
    """(T_min_s, T_max_s): the horizon's length T is a decision variable in these bounds (``horizon_s``
    its first guess; time-scaling transcription, intervals of T / N). The terminal cost and terminal
    constraints are evaluated at t = T, so ``terminal_cost=t`` minimises T. Open loop only."""
    description: str
    metadata: Mapping[str, object]
    settings: ScenarioSettings
    """How the scenario runs around the OCP: discretisation, plant simulation, run length."""

    def __init__(
        self,
        name: str,
        scenario: str,
        x: ca.SX,
        w: ca.SX,
        t: ca.SX,
        mode_dynamics: Sequence[ca.SX | ca.DM],
        mode_groups: Sequence[ModeGroup],
        state_names: Sequence[str],
        x0: Sequence[float] | np.ndarray,
        horizon_s: float,
        n_intervals: int,
        stage_cost: ca.SX | float,
        terminal_cost: ca.SX | float = 0.0,
        mode_costs: Sequence[ca.SX | float] | None = None,
        drift: ca.SX | None = None,
        u: ca.SX | None = None,
        p: ca.SX | None = None,
        control_names: Sequence[str] = (),
        parameter_names: Sequence[str] = (),
        x_lb: Numbers = None,
        x_ub: Numbers = None,
        u_lb: Numbers = None,
        u_ub: Numbers = None,
        u_init: Numbers = None,
        p_default: Sequence[float] | np.ndarray | None = None,
        path_constraints: Sequence[PathConstraint] = (),
        terminal_constraints: Sequence[PathConstraint] = (),
        outputs: Mapping[str, ca.SX] | None = None,
        agents: Sequence[Agent] = (),
        rule: RuleSupervisor | None = None,
        environment: Environment | None = None,
        integrator: str | None = None,
        substeps: int | None = None,
        plant_integrator: str | None = None,
        plant_substeps: int | None = None,
        t_final_s: float | None = None,
        max_switches: int | Sequence[int] | None = None,
        mode_rules: ModeRules | None = None,
        free_end_time: tuple[float, float] | None = None,
        description: str = "",
        metadata: Mapping[str, object] | None = None,
        settings: ScenarioSettings | None = None,
    ) -> None:
        self.name, self.scenario, self.description = name, scenario, description
        self.metadata = {} if metadata is None else metadata
        self.x, self.w, self.t = x, w, t
        self.u = ca.SX(0, 1) if u is None else u
        self.p = ca.SX(0, 1) if p is None else p
        self.mode_groups, self.state_names = mode_groups, state_names
        self.control_names, self.parameter_names = control_names, parameter_names
        self.agents, self.rule, self.environment = agents, rule, environment
        self.horizon_s, self.n_intervals, self.free_end_time = checks.grid(horizon_s, n_intervals, free_end_time)
        if settings is not None and not isinstance(settings, ScenarioSettings):
            raise ProblemError(f"settings: expected a ScenarioSettings, got {type(settings).__name__}")
        self.settings = (settings or ScenarioSettings()).override(
            integrator, substeps, plant_integrator, plant_substeps, t_final_s
        )
        checks.check_settings(self)
        checks.check_symbols(self, len(mode_dynamics))
        self.max_switches = checks.switch_limits(max_switches, self.n_groups)
        checks.set_numbers(self, x0, (x_lb, x_ub, u_lb, u_ub), u_init, p_default)
        checks.set_expressions(
            self,
            (mode_dynamics, drift),
            (stage_cost, terminal_cost, mode_costs),
            (path_constraints, terminal_constraints),
            {} if outputs is None else outputs,
        )
        self.mode_rules = mode_rules
        if mode_rules is not None:
            if not isinstance(mode_rules, ModeRules):
                raise ProblemError(f"mode_rules: expected a ModeRules, got {type(mode_rules).__name__}")
            if self.free_end_time is not None:  # durations on a grid of T / N are not linear in the modes
                raise ProblemError("mode_rules: not with a free end time (their durations need a fixed grid)")
            mode_rules.check(self)

    # ----------------------------------------------------------------- settings, by their former names
    @property
    def integrator(self) -> str:
        """The NLP's integrator, ``settings.discretisation.integrator``."""
        return self.settings.discretisation.integrator

    @property
    def substeps(self) -> int:
        """The NLP's integrator steps per interval, ``settings.discretisation.substeps``."""
        return self.settings.discretisation.substeps

    @property
    def plant_integrator(self) -> str:
        """The plant's integrator, ``settings.plant.integrator``."""
        return self.settings.plant.integrator

    @property
    def plant_substeps(self) -> int:
        """The plant's integrator steps per sample, ``settings.plant.substeps``."""
        return self.settings.plant.substeps

    @property
    def t_final_s(self) -> float | None:
        """The closed-loop run length in s (None: one horizon), ``settings.t_final_s``."""
        return self.settings.t_final_s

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
        p = as_column(p, self.np_, field_name)
        check_finite(p, field_name)
        return p

    def check_state(self, x: np.ndarray, field_name: str = "x0") -> np.ndarray:
        """Validate a state vector given at solve time (shape and finiteness)."""
        x = as_column(x, self.nx, field_name)
        check_finite(x, field_name)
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
        """A copy with some fields replaced, validated again (e.g. ``with_changes(n_intervals=20)``;
        ``integrator=`` and the other settings keywords change ``settings``)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return Problem(**values)

    def with_settings(self, settings: ScenarioSettings) -> Problem:
        """A copy with other settings, the OCP shared (not rebuilt: settings do not enter it),
        checked against the grid (run length, sub-step limits)."""
        if not isinstance(settings, ScenarioSettings):
            raise ProblemError(f"settings: expected a ScenarioSettings, got {type(settings).__name__}")
        other = copy.copy(self)
        other.settings = settings
        checks.check_settings(other)
        return other
