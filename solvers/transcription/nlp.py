"""The relaxed NLP of a Problem by direct multiple shooting (paper eq. 12), built once, solved many times.

Variables, stage-wise: ``[x_0, s_0, w_0, u_0, x_1, s_1, w_1, u_1, ..., x_N, s_N]`` with the relaxed
modes w_k in [0, 1], one SOS1 equality per group and interval, slacks s_k >= 0 of the soft path
constraints on every node, hard path constraints on nodes 1..N (node 0 is the measured state) and, at
node 0, those that hold only in one mode (a vanishing constraint decides the first interval's modes).
The objective is the stage-cost integral of every interval (a quadrature integrated with the
states), the terminal cost, and dt * P * s**2 on every node for the soft constraints.
NLP parameters ``[x_hat0, p, t0]``: nothing symbolic is rebuilt between solves. Mode bounds can
be tightened per solve (branch-and-bound nodes, fixed modes) through the variable bounds.

Constraint rows are stage-wise too: for each interval k the gap-closing rows
x_{k+1} - phi(x_k, w_k, u_k) first, then the path rows of node k (node 0 also x_0 = x_hat0), the
path rows of node N last. This is the order that fatrop's structure detection expects (its
Riccati recursion exploits the stages); Ipopt and the other backends do not care.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

import casadi as ca
import numpy as np

from formulations import mode_rules
from formulations.integrators import NumericCall, step_function
from formulations.limits import check_nlp_memory
from formulations.problem import Problem, ProblemError

from .nlp_result import NlpResult

SOLVER_STATUS = {
    # Bonmin
    "SUCCESS": "ok",
    "INFEASIBLE": "infeasible",
    "LIMIT_EXCEEDED": "limit",
    "TIME_LIMIT": "limit",
    # Ipopt
    "Solve_Succeeded": "ok",
    "Solved_To_Acceptable_Level": "ok",
    "Feasible_Point_Found": "ok",
    "Infeasible_Problem_Detected": "infeasible",
    "Maximum_Iterations_Exceeded": "limit",
    "Maximum_CpuTime_Exceeded": "timeout",
    "Maximum_WallTime_Exceeded": "timeout",
}

FATROP_RETURN_FLAGS = {
    0: ("Solve_Succeeded", "ok"),
    1: ("Maximum_Iterations_Exceeded", "limit"),
    2: ("Search_Direction_Becomes_Too_Small", "ok"),
    3: ("Solved_To_Acceptable_Level", "ok"),
    4: ("Infeasible_Problem_Detected", "infeasible"),
}
"""Fatrop's return flags (its ``stats()["fatrop"]["return_flag"]``, in the order of Ipopt's internal
SolverReturn) named as Ipopt names the same outcome, so that statuses and messages read alike for
both solvers, with our status. A tiny step (2) means the iterate cannot be improved; fatrop
stops there at optima Ipopt confirms (e.g. egerstedt, to 2e-8), so it counts as ok. Other flags
are ``fatrop_return_flag_<n>``, status error."""


def solver_status(stats: dict) -> tuple[str, str]:
    """(return status as the solver names it, our status) from an nlpsol's ``stats()``; fatrop's
    numeric return flags are named as Ipopt names them (FATROP_RETURN_FLAGS)."""
    if "fatrop" in stats:
        flag = int(stats["fatrop"].get("return_flag", -1))
        return FATROP_RETURN_FLAGS.get(flag, (f"fatrop_return_flag_{flag}", "error"))
    return_status = str(stats.get("return_status", "unknown"))
    return return_status, SOLVER_STATUS.get(return_status, "ok" if stats.get("success") else "error")


def plugin_name(solver: ca.Function) -> str:
    """The nlpsol plugin of ``solver`` as nlpsol names it (``ipopt``, ``fatrop``, ``sqpmethod``), also
    when it was loaded from a compiled library: its class (``IpoptInterface``) without the suffix."""
    return solver.class_name().removesuffix("Interface").lower()


class BufferedCall(NumericCall):
    """An nlpsol called through CasADi's FunctionBuffer (:class:`~formulations.integrators.NumericCall`):
    inputs copied into arrays it reads in place, outputs written into arrays it owns, no DM
    conversion; inputs and outputs by name, and the solver's stats.

    A call through ``solver(**args)`` converts every numpy input to a DM and every output back
    (~50 us per vector of a few hundred entries); for the ~1 ms warm-started MPC solves of one
    robot that was a third of the time. The results are the same bits.
    """

    def __init__(self, solver: ca.Function):
        super().__init__(solver)
        self.solver = solver
        self.plugin = plugin_name(solver)
        self.inputs = dict(zip(solver.name_in(), self._inputs))
        self.outputs = dict(zip(solver.name_out(), self._outputs))

    def __call__(self, **args: np.ndarray) -> tuple[dict[str, np.ndarray], dict]:  # type: ignore[override]
        """Solve with the given inputs (missing ones are 0, like nlpsol's defaults for the
        multipliers); returns copies of the outputs and the solver's stats."""
        outputs = super().__call__(*(args.get(name) for name in self.inputs))
        return dict(zip(self.outputs, outputs)), self._buffer.stats()


def _rule_rows(rows: _Rows, problem: Problem, ws: list[ca.SX]) -> None:
    """The problem's mode rules as linear rows on the relaxed modes (:func:`formulations.mode_rules.linear_rows`),
    after every stage's rows: they couple intervals, so only backends without a stage structure add them."""
    for coefficients, lower, upper in mode_rules.linear_rows(problem):
        expr = sum((c * ws[k][j] for (k, j), c in coefficients.items()), ca.SX(0.0))
        rows.add("rules", expr, lower, upper)


def _mode_dependent(problem: Problem, soft: bool):
    """g(x, w, u, p, t) of the soft (or hard) path constraints in outer convexification form: each
    row of a mode-dependent constraint times its mode's w_j (:meth:`Problem.mode_factor`); the
    problem's function itself where no constraint depends on a mode (the NLP is then unchanged)."""
    g = problem.soft_constraint_function if soft else problem.hard_constraint_function
    if not (problem.constraint_modes(soft) >= 0).any():
        return lambda x, w, u, p, t: g(x, u, p, t)
    return lambda x, w, u, p, t: g(x, u, p, t) * problem.mode_factor(w, soft)


def _node0_mask(problem: Problem) -> ca.DM | None:
    """Which hard rows hold at node 0: the mode-dependent ones (1), not the others (0); None when no
    hard row depends on a mode (node 0 then has no hard rows). At node 0 the state is the measured
    one, so a row that always holds could only make the NLP infeasible; a row of mode j decides
    whether mode j may run on the first interval (w_0j g(x_hat0) >= 0), a decision of this NLP."""
    modes = problem.constraint_modes(soft=False)
    if not (modes >= 0).any():
        return None
    return ca.DM((modes >= 0).astype(float))


class _Rows:
    """Constraint rows as they are added: expressions, bounds, and the row indices of each kind."""

    KINDS = ("dyn", "init", "soft", "hard", "sos1", "terminal", "rules", "stage", "horizon")

    def __init__(self) -> None:
        self.expressions: list[ca.SX] = []
        self.lower: list[np.ndarray] = []
        self.upper: list[np.ndarray] = []
        self.rows: dict[str, list[np.ndarray]] = {kind: [] for kind in self.KINDS}
        self.count = 0

    def add(self, kind: str, expr: ca.SX, lower: float, upper: float) -> None:
        size = expr.numel()
        self.expressions.append(expr)
        self.lower.append(np.full(size, lower))
        self.upper.append(np.full(size, upper))
        self.rows[kind].append(np.arange(self.count, self.count + size))
        self.count += size

    def index(self) -> dict[str, np.ndarray]:
        """The row indices by kind, one line per stage (``(stages, rows per stage)``)."""
        return {
            kind: np.array(blocks, dtype=int).reshape(len(blocks), len(blocks[0]) if blocks else 0)
            for kind, blocks in self.rows.items()
        }


class RelaxedNlp:
    """Multiple-shooting NLP of ``problem`` with ``integrator`` (euler | rk4) and ``substeps`` per
    interval (default: the problem's own)."""

    def __init__(
        self,
        problem: Problem,
        integrator: str | None = None,
        substeps: int | None = None,
        solver: str | None = "ipopt",
        solver_options: dict | None = None,
        with_mode_rules: bool = False,
    ):
        self.problem = problem
        pr = problem
        self.n_soft = int(pr.soft_constraint_function.size1_out(0))
        check_nlp_memory(pr, substeps)  # a ProblemError before a graph too big for this machine is built
        self._phi = step_function(
            pr, integrator or pr.settings.discretisation.integrator, substeps or pr.settings.discretisation.substeps
        )
        x_hat0 = ca.SX.sym("x_hat0", pr.nx)
        p = ca.SX.sym("p", pr.np_)
        t0 = ca.SX.sym("t0")
        blocks, stages = self._declare_variables()
        rows, objective = self._stage_rows(stages, x_hat0, p, t0)
        self._global_rows(rows, stages)
        self.with_mode_rules = with_mode_rules and pr.mode_rules is not None
        if self.with_mode_rules:
            _rule_rows(rows, pr, stages["w"])
        self.lbg = np.concatenate(rows.lower)
        self.ubg = np.concatenate(rows.upper)
        self.idx_g = rows.index()
        """Constraint rows by kind: ``dyn`` (N x nx, interval k), ``init`` (1 x nx), ``soft`` (N+1 x n_soft,
        node k), ``hard`` (N x n_hard, nodes 1..N; N+1 x n_hard, nodes 0..N, when a hard row depends on a
        mode: at node 0 only those rows, the others are 0), ``sos1`` (N x groups), ``terminal`` (1 x n_terminal)."""
        self._rollout: NumericCall | None = None
        self._calls: dict[int, BufferedCall] = {}
        self.last_stats: dict = {}
        """The solver's ``stats()`` of the last :meth:`solve` (iterations, timings, fatrop's structure)."""
        self.expressions = {
            "x": ca.vertcat(*blocks),
            "p": ca.vertcat(x_hat0, p, t0),
            "f": objective,
            "g": ca.vertcat(*rows.expressions),
        }
        """The NLP as SX expressions of the decision vector x and the parameters p = [x_hat0, p, t0]."""
        self.solver_name = solver
        self.solver = self.attach_solver(solver, solver_options) if solver else None
        self._variable_bounds()

    def _declare_variables(self) -> tuple[list[ca.SX], dict[str, list[ca.SX]]]:
        """The decision variables stage-wise, ``[x_0, s_0, w_0, u_0, ..., x_N, s_N]``: the blocks in
        order and the symbols by kind; sets ``n_var`` and the index arrays ``idx_x/s/w/u``."""
        pr = self.problem
        n, nx, nw, nu = pr.n_intervals, pr.nx, pr.nw, pr.nu
        blocks: list[ca.SX] = []
        stages: dict[str, list[ca.SX]] = {"x": [], "s": [], "w": [], "u": []}
        for k in range(n + 1):
            for kind, size in (("x", nx), ("s", self.n_soft)) + ((("w", nw), ("u", nu)) if k < n else ()):
                stages[kind].append(ca.SX.sym(f"{kind}_{k}", size))
                blocks.append(stages[kind][-1])
        for kind, size in self._global_variables().items():  # after every stage: not stage-wise
            stages[kind] = [ca.SX.sym(kind, size)]
            blocks.append(stages[kind][0])
        offsets = np.concatenate([[0], np.cumsum([b.numel() for b in blocks])])
        self.n_var = int(offsets[-1])
        start = int(offsets[4 * n + 2])  # the stages' blocks end after x_N, s_N
        self.idx_global: dict[str, np.ndarray] = {}
        """Indices of the global variables by name (:meth:`_global_variables`) in the decision vector."""
        for kind, size in self._global_variables().items():
            self.idx_global[kind], start = np.arange(start, start + size), start + size
        self.idx_T = int(self.idx_global["T"][0]) if "T" in self.idx_global else None
        """Index of the horizon length T in the decision vector (free-end-time problems), else None."""

        def index(kind: int, count: int, size: int) -> np.ndarray:
            per_stage = 4
            return np.array(
                [np.arange(offsets[per_stage * k + kind], offsets[per_stage * k + kind + 1]) for k in range(count)]
            ).reshape(count, size)

        self.idx_x = index(0, n + 1, nx)
        self.idx_s = index(1, n + 1, self.n_soft)
        self.idx_w = index(2, n, nw)
        self.idx_u = index(3, n, nu)
        return blocks, stages

    def _stage_rows(self, stages: dict[str, list[ca.SX]], x_hat0: ca.SX, p: ca.SX, t0: ca.SX) -> tuple[_Rows, ca.SX]:
        """Constraint rows and objective, stage-wise as structure-exploiting solvers (fatrop) detect
        them: for each interval k the gap-closing rows x_{k+1} - phi(x_k, w_k, u_k) first, then the
        path rows of node k (node 0 also x_0 = x_hat0); the path rows of node N last."""
        pr, phi = self.problem, self._phi
        n = pr.n_intervals
        durations, times = self._interval_times(stages, t0)
        xs, ss, ws, us = stages["x"], stages["s"], stages["w"], stages["u"]
        n_hard = int(pr.hard_constraint_function.size1_out(0))
        soft_g, hard_g = _mode_dependent(pr, soft=True), _mode_dependent(pr, soft=False)
        off = ca.SX.zeros(pr.nw)  # at node N no interval starts: mode-dependent rows do not hold there
        node0_hard = _node0_mask(pr)
        rows = _Rows()
        weights = ca.DM(pr.slack_weights)
        objective = ca.SX(0.0)
        for k in range(n + 1):
            tk, dt = times[k], durations[min(k, n - 1)]
            uk = us[min(k, n - 1)]
            if k < n:
                x_end, q = phi(xs[k], ws[k], us[k], p, tk, dt)
                objective = objective + q
                rows.add("dyn", xs[k + 1] - x_end, 0.0, 0.0)
            if k == 0:
                rows.add("init", xs[0] - x_hat0, 0.0, 0.0)
            if self.n_soft:
                rows.add("soft", soft_g(xs[k], ws[k] if k < n else off, uk, p, tk) + ss[k], 0.0, np.inf)
                objective = objective + dt * ca.dot(weights, ss[k] ** 2)
            if n_hard and (k > 0 or node0_hard is not None):
                if k > 0:
                    rows.add("hard", hard_g(xs[k], ws[k] if k < n else off, uk, p, tk), 0.0, np.inf)
                else:  # at the measured state x_hat0 (= x_0): linear in w_0 where g depends on x only
                    rows.add("hard", hard_g(x_hat0, ws[0], uk, p, tk) * node0_hard, 0.0, np.inf)
            if k < n:
                rows.add("sos1", ca.vertcat(*[ca.sum1(ws[k][sl]) for sl in pr.group_slices]), 1.0, 1.0)
            else:
                objective = objective + pr.terminal_cost_function(xs[k], p, tk)
                rows.add("terminal", pr.terminal_constraint_function(xs[k], p, tk), 0.0, np.inf)
        return rows, objective

    def _global_variables(self) -> dict[str, int]:
        """Decision variables that belong to no stage, by name and size: the horizon length ``T`` of a
        free-end-time problem (a subclass may declare others and use them in :meth:`_interval_times`)."""
        return {"T": 1} if self.problem.free_end_time is not None else {}

    def _interval_times(self, stages: dict[str, list[ca.SX]], t0: ca.SX) -> tuple[list, list]:
        """The N interval durations and the N + 1 node times: dt each, or T / N with a free end time
        (time scaling)."""
        n = self.problem.n_intervals
        dt = stages["T"][0] / n if "T" in stages else self.problem.dt_s
        return [dt] * n, [t0 + k * dt for k in range(n + 1)]

    def _global_rows(self, rows: _Rows, stages: dict[str, list[ca.SX]]) -> None:
        """Rows on the global variables, after every stage's rows (none here; see :meth:`_global_variables`)."""

    def _variable_bounds(self) -> None:
        """``lbx``/``ubx``: the problem's state and control bounds, slacks >= 0, relaxed modes in [0, 1]."""
        pr = self.problem
        n = pr.n_intervals
        self.lbx = np.full(self.n_var, -np.inf)
        self.ubx = np.full(self.n_var, np.inf)
        self.lbx[self.idx_x] = np.broadcast_to(pr.x_lb, (n + 1, pr.nx))
        self.ubx[self.idx_x] = np.broadcast_to(pr.x_ub, (n + 1, pr.nx))
        self.lbx[self.idx_s] = 0.0
        self.lbx[self.idx_w] = 0.0
        self.ubx[self.idx_w] = 1.0
        self.lbx[self.idx_u] = np.broadcast_to(pr.u_lb, (n, pr.nu))
        self.ubx[self.idx_u] = np.broadcast_to(pr.u_ub, (n, pr.nu))
        if self.idx_T is not None and pr.free_end_time is not None:
            self.lbx[self.idx_T], self.ubx[self.idx_T] = pr.free_end_time

    def attach_solver(self, solver: str, solver_options: dict | None = None) -> ca.Function:
        """Create the CasADi nlpsol of this NLP (``ipopt``, ``fatrop``, ``bonmin``, ...) and use it from now on.

        ``fatrop`` gets its structure detection (``structure_detection=auto`` with the equality
        mask of the rows): the stage-wise variable and row order lets it find the OCP stages.
        """
        self.solver = self.create_solver(solver, solver_options)
        self.solver_name = solver
        return self.solver

    def create_solver(
        self, solver: str, solver_options: dict | None = None, library: Path | None = None
    ) -> ca.Function:
        """A CasADi nlpsol of this NLP, without making it the one :meth:`solve` uses (see attach_solver);
        from ``library``, the NLP functions compiled to C (:mod:`solvers.transcription.jit`), if given."""
        # inputs_check off: fixing modes through lbx == ubx (B&B nodes) would warn "overconstrained"
        # on every solve; our bounds are consistent by construction and x0, p are validated first.
        opts: dict = {"print_time": False, "error_on_fail": False, "inputs_check": False}
        if solver == "ipopt":
            opts["ipopt"] = {"print_level": 0, "sb": "yes"}
        elif solver == "fatrop":
            opts.update(
                {"structure_detection": "auto", "equality": self.equality.tolist(), "fatrop": {"print_level": 0}}
            )
        for key, value in (solver_options or {}).items():
            if isinstance(value, dict) and isinstance(opts.get(key), dict):
                opts[key] = {**opts[key], **value}
            else:
                opts[key] = value
        return ca.nlpsol("relaxed_nlp", solver, str(library) if library else self.expressions, opts)

    @property
    def equality(self) -> np.ndarray:
        """True for the equality rows of g (lbg == ubg): dynamics, x_0 = x_hat0, SOS1."""
        return self.lbg == self.ubg

    @property
    def discrete(self) -> list[bool]:
        """True for the mode variables: the NLP's mask of integer variables (for MINLP solvers)."""
        mask = np.zeros(self.n_var, dtype=bool)
        mask[self.idx_w] = True
        return mask.tolist()

    def parameters(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> np.ndarray:
        """The NLP parameter vector [x_hat0, p, t0], validated (ProblemError naming a bad input)."""
        x0 = self.problem.check_state(x0, "x0")
        p = self.problem.check_params(p, "p")
        if not np.isfinite(t0_s):
            raise ProblemError(f"t0_s: must be finite, got {t0_s!r}")
        return np.concatenate([x0, p, [t0_s]])

    def mode_upper_bounds(self, t0_s: float) -> np.ndarray | None:
        """(N, nw): 0 where the problem's mode rules forbid mode j on interval k of the horizon from
        ``t0_s``, else 1; None when the NLP has no mode rules or they forbid nothing."""
        rules = self.problem.mode_rules
        if not self.with_mode_rules or rules is None or not rules.forbidden:
            return None
        return (~mode_rules.forbidden_mask(rules, self.problem, t0_s, self.problem.n_intervals)).astype(float)

    def initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """Cold start: x held at x0, modes uniform within their group, controls at u_init, slacks 0."""
        pr = self.problem
        guess = np.zeros(self.n_var)
        guess[self.idx_x] = x0
        for sl, group in zip(pr.group_slices, pr.mode_groups):
            guess[self.idx_w[:, sl]] = 1.0 / len(group.modes)
        guess[self.idx_u] = pr.u_init
        if self.idx_T is not None:
            guess[self.idx_T] = pr.horizon_s
        return guess

    def shift(self, primal: np.ndarray) -> np.ndarray:
        """Move a solution one interval ahead (the last interval and node are repeated)."""
        return primal[self._shift_order[0]]

    def warm_guess(
        self, primal: np.ndarray, x0: np.ndarray, t0_s: float, p: np.ndarray, warm_start: str = "shift"
    ) -> np.ndarray:
        """The primal warm start of the next solve from the last solution ``primal``, the one path
        every backend warm-starts by: shifted one interval ahead (``shift``), its states also
        simulated from the measured state x0 (``simulate``: :meth:`simulate`), or unshifted
        (``previous``); the first node is x0. A new array (``primal`` is not changed)."""
        if warm_start == "previous":
            guess = primal.copy()
        else:
            guess = self.shift(primal)
            if warm_start == "simulate":
                return self.simulate(guess, x0, t0_s, p)
        guess[self.idx_x[0]] = x0
        return guess

    def shift_duals(self, lam_x: np.ndarray, lam_g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The multipliers of a solution moved one interval ahead, like :meth:`shift` moves the primal:
        bound multipliers per variable block, constraint multipliers per row block (last repeated)."""
        by_variable, by_row = self._shift_order
        return lam_x[by_variable], lam_g[by_row]

    @functools.cached_property
    def _shift_order(self) -> tuple[np.ndarray, np.ndarray]:
        """Where :meth:`shift` takes each variable from, and :meth:`shift_duals` each row: one
        gather per vector at every sample instead of a copy per block."""
        by_variable = np.arange(self.n_var)
        for idx in (self.idx_x, self.idx_s, self.idx_w, self.idx_u):
            by_variable[idx[:-1]] = by_variable[idx[1:]]
        by_row = np.arange(len(self.lbg))
        for key in ("dyn", "soft", "hard", "sos1"):
            idx = self.idx_g[key]
            if len(idx) > 1:
                by_row[idx[:-1]] = by_row[idx[1:]]
        return by_variable, by_row

    def step(self, x: np.ndarray, w: np.ndarray, u: np.ndarray, p: np.ndarray, t_s: float) -> tuple[np.ndarray, float]:
        """One interval of the NLP's own integrator from x with modes w and controls u: the next
        state and the stage-cost integral."""
        x_next, q = self._phi(x, w, u, p, t_s, self.problem.dt_s)
        return np.asarray(x_next, float).reshape(-1), float(q)

    def build_rollout(self) -> None:
        """Build the Function behind :meth:`rollout_guess` now (at compile time) instead of on first use."""
        if self._rollout is None:
            self._rollout = NumericCall(self.rollout_function())

    def rollout_function(self) -> ca.Function:
        """rollout(x0, w (nw x N), u (nu x N), p, t0) -> (states nx x N+1, smallest slacks n_soft x N+1)."""
        pr = self.problem
        n = pr.n_intervals
        xs = ca.SX.sym("x0", pr.nx)
        ws = ca.SX.sym("w", pr.nw, n)
        us = ca.SX.sym("u", pr.nu, n)
        ps = ca.SX.sym("p", pr.np_)
        ts = ca.SX.sym("t0")
        nodes, x = [xs], xs
        for k in range(n):
            x = self._phi(x, ws[:, k], us[:, k], ps, ts + k * pr.dt_s, pr.dt_s)[0]
            nodes.append(x)
        soft_g, off = _mode_dependent(pr, soft=True), ca.SX.zeros(pr.nw)
        slack = [
            ca.fmax(0, -soft_g(nodes[k], ws[:, k] if k < n else off, us[:, min(k, n - 1)], ps, ts + k * pr.dt_s))
            for k in range(n + 1)
        ]
        return ca.Function("rollout", [xs, ws, us, ps, ts], [ca.horzcat(*nodes), ca.horzcat(*slack)])

    def rollout_guess(self, x0: np.ndarray, t0_s: float, p: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
        """Cold start that satisfies the dynamics: the states simulated from x0 by the NLP's own
        integrator with the modes ``w`` (N x nw, default uniform in each group) and u_init, slacks at
        their smallest feasible value max(0, -g_soft). Interior-point solvers need far fewer
        iterations from it than from :meth:`initial_guess` (x held at x0)."""
        guess = self.initial_guess(x0)
        if w is not None:
            guess[self.idx_w] = w
        x_nodes, s_nodes = self._simulated(guess, x0, t0_s, p)
        guess[self.idx_x] = x_nodes
        guess[self.idx_s] = s_nodes
        return guess

    def simulate(self, guess: np.ndarray, x0: np.ndarray, t0_s: float, p: np.ndarray) -> np.ndarray:
        """``guess`` (modified in place and returned) with its states simulated from x0 by the NLP's
        own integrator under its own modes and controls, and its slacks raised to the smallest
        feasible value where they are below it: a shifted warm start whose dynamics hold at the
        first iterate (the measured state differs from the predicted one: the plant applies the
        rounded modes, not the relaxed ones). A free-end-time NLP (its interval length is a
        variable) only gets x0 at its first node."""
        if self.idx_T is not None:
            guess[self.idx_x[0]] = x0
            return guess
        x_nodes, s_nodes = self._simulated(guess, x0, t0_s, p)
        guess[self.idx_x] = x_nodes
        guess[self.idx_s] = np.maximum(guess[self.idx_s], s_nodes)
        return guess

    def _simulated(
        self, guess: np.ndarray, x0: np.ndarray, t0_s: float, p: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(states (N+1, nx), smallest feasible slacks (N+1, n_soft)) simulated from x0 under the
        guess's modes and controls (the rollout Function through its buffer: flat in CasADi's
        column-major order, which is the guess's row-major (N, n) order)."""
        self.build_rollout()
        assert self._rollout is not None
        n = self.problem.n_intervals
        x_nodes, s_nodes = self._rollout(x0, guess[self.idx_w], guess[self.idx_u], p, t0_s)
        return x_nodes.reshape(n + 1, self.problem.nx), s_nodes.reshape(n + 1, -1)

    def solve(
        self,
        x0: np.ndarray,
        t0_s: float,
        p: np.ndarray,
        guess: np.ndarray | None = None,
        lam_x: np.ndarray | None = None,
        lam_g: np.ndarray | None = None,
        w_lb: np.ndarray | None = None,
        w_ub: np.ndarray | None = None,
    ) -> NlpResult:
        """Solve from x0 at t0_s; ``w_lb``/``w_ub`` (N x nw) tighten the mode bounds for this solve.

        x0 and p are checked first (shape, NaN): bad input is a ProblemError naming it, not an
        error from inside CasADi (fatrop given a NaN state iterates without end).
        """
        params = self.parameters(x0, t0_s, p)
        x0 = params[: self.problem.nx]
        lbx, ubx = self.lbx, self.ubx
        allowed = self.mode_upper_bounds(t0_s)
        if w_lb is not None or w_ub is not None or allowed is not None:
            lbx, ubx = lbx.copy(), ubx.copy()
            if w_lb is not None:
                lbx[self.idx_w] = w_lb
            if w_ub is not None:
                ubx[self.idx_w] = w_ub
            if allowed is not None:  # modes forbidden on this horizon (the problem's mode rules)
                ubx[self.idx_w] = np.minimum(ubx[self.idx_w], allowed)
                lbx[self.idx_w] = np.minimum(lbx[self.idx_w], allowed)
        args = {
            "x0": self.initial_guess(x0) if guess is None else guess,
            "p": params,
            "lbx": lbx,
            "ubx": ubx,
            "lbg": self.lbg,
            "ubg": self.ubg,
        }
        if lam_x is not None:
            args["lam_x0"] = lam_x
        if lam_g is not None:
            args["lam_g0"] = lam_g
        call = self._call()
        start = time.perf_counter()
        sol, stats = call(**args)
        solve_s = time.perf_counter() - start
        self.last_stats = stats
        return_status, status = solver_status(stats)
        primal = sol["x"]
        return NlpResult(
            status=status,
            return_status=return_status,
            x=primal[self.idx_x],
            w=primal[self.idx_w],
            u=primal[self.idx_u],
            s=primal[self.idx_s],
            objective=float(sol["f"][0]),
            iterations=int(stats.get("iter_count", 0)),
            solve_s=solve_s,
            primal=primal,
            lam_x=sol["lam_x"],
            lam_g=sol["lam_g"],
            end_time_s=float(primal[self.idx_T]) if self.idx_T is not None else float("nan"),
            solver=call.plugin,
        )

    def _call(self) -> BufferedCall:
        """The buffered call of the current ``self.solver`` (made on its first solve, then kept)."""
        if self.solver is None:
            raise RuntimeError("the NLP has no solver attached (attach_solver)")
        call = self._calls.get(id(self.solver))
        if call is None or call.solver is not self.solver:
            call = self._calls[id(self.solver)] = BufferedCall(self.solver)
        return call
