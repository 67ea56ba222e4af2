"""``bnb``: NLP-based branch-and-bound over the mode variables of the one compiled relaxed NLP.

The search branches on modes and solves an NLP at every node (:class:`_ModeSearch`); it is not
CIA's rounding search (``cia[method=bnb]``, :func:`solvers.cia.solve_bnb`), which branches over
roundings of one relaxed plan without solving an NLP.

A node restricts modes on intervals through the variable bounds of the relaxed NLP (no rebuild
per node) and is warm-started from its parent's solution. The search is best-first with
depth-first dives (the child nearer to the relaxed value first); the first incumbent is SUR's
plan evaluated with the modes fixed. Node and time limits stop the search with ``status = limit``
and the best incumbent; the result reports the lower bound, the incumbent, the gap and the nodes.

Anytime behaviour: ``extra["anytime"]`` is the search's trace as JSON, ``[[t_s, incumbent, bound],
...]`` (seconds since the solve started; the incumbent's objective, null before there is one; the
smallest bound of the open nodes, null if not finite), one entry whenever either changes and one at
the end (the final lower bound).

The lower bound is global only when the relaxation is convex (a QP with linear constraints, as
checked at compile time: ``extra["bound"] == "global"``). For a nonconvex relaxation, such as the
NSB problems, Ipopt's node values are local optima: the bound, and so the proof of optimality,
is local (``extra["bound"] == "local"``).
"""

from __future__ import annotations

import heapq
import itertools
import json
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulations.problem import Problem

from ..base import Capabilities, Compiled, Solution, Solver
from ..options import DiscretisationOptions, IpoptOptions, TimeLimitOptions
from ..transcription.nlp import NlpResult, RelaxedNlp
from .relaxed import RelaxedNlpCompiled, ipopt_options, round_plan

INTEGRALITY_TOL = 1e-6


@dataclass(frozen=True)
class BnbOptions(DiscretisationOptions, IpoptOptions, TimeLimitOptions):
    """Limits (nodes = NLP solves; time_limit_s per branch-and-bound, status limit when reached),
    relative optimality gap, Ipopt's max_iter and tol at every node, and the NLP discretisation."""

    max_nodes: int = 2000  # NLP solves per branch-and-bound
    gap: float = 1e-6  # relative optimality gap at which it stops

    def __post_init__(self) -> None:
        if self.max_nodes < 1 or not self.gap >= 0:
            raise ValueError("max_nodes must be >= 1 and gap >= 0")
        super().__post_init__()


def relaxation_is_convex(nlp: RelaxedNlp) -> bool:
    """True when the NLP is a convex QP: linear constraints, quadratic objective with PSD Hessian."""
    v, f, g = nlp.expressions["x"], nlp.expressions["f"], nlp.expressions["g"]
    if not (ca.is_linear(g, v) and ca.is_quadratic(f, v)):
        return False
    hessian = ca.Function("h", [v, nlp.expressions["p"]], [ca.hessian(f, v)[0]])
    h = np.asarray(hessian(np.zeros(v.numel()), np.zeros(nlp.expressions["p"].numel())))
    return bool(np.linalg.eigvalsh(0.5 * (h + h.T)).min() >= -1e-9)


@dataclass(order=True)
class _ModeNode:
    bound: float
    order: int
    w_lb: np.ndarray
    w_ub: np.ndarray
    result: NlpResult


class BnbCompiled(RelaxedNlpCompiled):
    """Branch-and-bound over the mode variables, the relaxed NLP (Ipopt, no time limit per node:
    the limit is the whole search's) at every node, warm-started from the previous sample's plan."""

    options: BnbOptions

    def __init__(self, problem: Problem, options: BnbOptions):
        super().__init__(
            problem, options, solver_options=ipopt_options(options), with_mode_rules=True
        )  # the limit is the search's
        self.bound_kind = "global" if relaxation_is_convex(self.nlp) else "local"

    def _branch_variable(self, w: np.ndarray, w_lb: np.ndarray, w_ub: np.ndarray) -> tuple[int, int] | None:
        """The most fractional free mode variable, earliest interval first on ties; None if integral."""
        frac = np.minimum(w, 1.0 - w)
        frac[w_lb == w_ub] = 0.0
        k, j = np.unravel_index(int(np.argmax(frac)), frac.shape)
        return None if frac[k, j] <= INTEGRALITY_TOL else (int(k), int(j))

    def _children(self, node: _ModeNode, k: int, j: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Mode j on interval k switched on (others of its group off) and off; preferred first."""
        group = next(sl for sl in self.problem.group_slices if sl.start <= j < sl.stop)
        up_lb, up_ub = node.w_lb.copy(), node.w_ub.copy()
        up_ub[k, group] = 0.0
        up_lb[k, j] = up_ub[k, j] = 1.0
        down_lb, down_ub = node.w_lb.copy(), node.w_ub.copy()
        down_ub[k, j] = 0.0
        children = [(up_lb, up_ub), (down_lb, down_ub)]
        return children if node.result.w[k, j] >= 0.5 else children[::-1]

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> Solution:
        pr, nlp = self.problem, self.nlp
        start = time.perf_counter()
        x0, p = pr.check_state(x0, "x0"), pr.check_params(p, "p")  # before the guess uses them
        guess = self._guess(x0, t0_s, p)
        n, nw = pr.n_intervals, pr.nw
        root = nlp.solve(x0, t0_s, p, guess=guess, w_lb=np.zeros((n, nw)), w_ub=np.ones((n, nw)))
        if root.status != "ok":  # infeasible; limit or timeout before any incumbent; else error
            status = root.status if root.status in ("infeasible", "limit", "timeout") else "error"
            return Solution(status, np.full((n, nw), np.nan), root.u, message=f"root relaxation: {root.return_status}")
        w_sur, _ = round_plan(pr, root.w)
        incumbent = nlp.solve(x0, t0_s, p, guess=root.primal, w_lb=w_sur, w_ub=w_sur)
        search = _ModeSearch(self, x0, t0_s, p, start)
        search.record(root.objective)
        if incumbent.status == "ok":
            search.best_value, search.best = incumbent.objective, incumbent
            search.record(root.objective)
        search.run(root)
        return self._solution(root, search)

    def _solution(self, root: NlpResult, search: _ModeSearch) -> Solution:
        """The best plan found (status ok, or limit with the gap left), or none (limit / infeasible)."""
        opts, n, nw = self.options, self.problem.n_intervals, self.problem.nw
        best, best_value, nodes, limited = search.best, search.best_value, search.nodes, search.limited
        open_bounds = [nd.bound for nd in search.heap if not search.prune(nd.bound)]
        lower = min([best_value, *open_bounds]) if best is not None else (min(open_bounds) if open_bounds else np.inf)
        gap = (best_value - lower) / max(abs(best_value), 1e-12) if best is not None else np.inf
        search.record(lower, final=True)
        extra = {
            "nodes": nodes,
            "gap": gap,
            "bound": self.bound_kind,
            "root_relaxed": root.objective,
            "anytime": json.dumps(search.trace),
        }
        if best is None:
            status = "limit" if limited else "infeasible"
            return Solution(
                status,
                np.full((n, nw), np.nan),
                root.u,
                relaxed_objective=lower,
                extra=extra,
                message="no integer-feasible plan found",
            )
        self._primal = best.primal
        w = np.round(np.clip(best.w, 0.0, 1.0))
        status = "limit" if limited and gap > opts.gap else "ok"
        message = f"{nodes} nodes, gap {gap:.2e}, {self.bound_kind} bound"
        return Solution(
            status,
            w,
            best.u,
            w_rel=root.w,
            x=best.x,
            objective=best_value,
            relaxed_objective=lower,
            iterations=nodes,
            message=message if status != "ok" else "",
            extra=extra,
            end_time_s=best.end_time_s,
        )


class _ModeSearch:
    """One branch-and-bound from a solved root: best-first over open nodes, a depth-first dive
    from each, children pruned against the incumbent by the relative gap."""

    def __init__(self, compiled: BnbCompiled, x0: np.ndarray, t0_s: float, p: np.ndarray, start: float):
        self.compiled, self.x0, self.t0_s, self.p, self.start = compiled, x0, t0_s, p, start
        self.best_value: float = np.inf
        self.best: NlpResult | None = None
        self.heap: list[_ModeNode] = []
        self.nodes, self.limited = 2, False  # the root and the rounded incumbent
        self._counter = itertools.count()
        self.trace: list[list[float | None]] = []
        """[t_s, incumbent, bound] whenever the incumbent or the bound changed (see the module)."""
        self._bound = -np.inf

    def record(self, bound: float, final: bool = False) -> None:
        """Note the time, the incumbent and the open nodes' smallest ``bound`` if one changed (always
        when ``final``); a value that is not finite is None (JSON null)."""
        self._bound = bound
        incumbent = float(self.best_value) if np.isfinite(self.best_value) else None
        bound_value = float(bound) if np.isfinite(bound) else None
        if not final and self.trace and self.trace[-1][1:] == [incumbent, bound_value]:
            return
        self.trace.append([round(time.perf_counter() - self.start, 6), incumbent, bound_value])

    def prune(self, value: float) -> bool:
        gap = self.compiled.options.gap
        return value >= self.best_value - gap * max(abs(self.best_value), 1e-12)

    def run(self, root: NlpResult) -> None:
        n, nw = self.compiled.problem.n_intervals, self.compiled.problem.nw
        self.heap = [_ModeNode(root.objective, next(self._counter), np.zeros((n, nw)), np.ones((n, nw)), root)]
        while self.heap and not self.limited:
            node = heapq.heappop(self.heap)
            self.record(node.bound)  # best-first: the smallest bound of the open nodes
            if self.prune(node.bound):
                self.heap.clear()  # best-first: every open node is at least as bad
                break
            self._dive(node)

    def _dive(self, node: _ModeNode | None) -> None:
        compiled, opts = self.compiled, self.compiled.options
        while node is not None:  # depth-first dive
            branch = compiled._branch_variable(node.result.w, node.w_lb, node.w_ub)
            if branch is None:
                if node.result.objective < self.best_value:
                    self.best_value, self.best = node.result.objective, node.result
                    self.record(self._bound)
                return
            kept = []
            for w_lb, w_ub in compiled._children(node, *branch):
                res = compiled.nlp.solve(self.x0, self.t0_s, self.p, guess=node.result.primal, w_lb=w_lb, w_ub=w_ub)
                self.nodes += 1
                if res.status == "ok" and not self.prune(res.objective):
                    kept.append(_ModeNode(res.objective, next(self._counter), w_lb, w_ub, res))
            self.limited = self.nodes >= opts.max_nodes or time.perf_counter() - self.start >= opts.time_limit_s
            node = kept[0] if kept else None
            for other in kept[1:]:
                heapq.heappush(self.heap, other)
            if self.limited:
                if node is not None:
                    heapq.heappush(self.heap, node)
                return


class BnbSolver(Solver):
    """Exact branch-and-bound over modes (exact for convex relaxations; local bound otherwise)."""

    name = "bnb"
    Options = BnbOptions
    summary = "NLP-based branch-and-bound over the modes of the relaxed NLP (Ipopt nodes)"
    capabilities = Capabilities(free_end_time=True, continuous_controls=True, warm_start=True)

    def compile(self, problem: Problem) -> Compiled:
        return BnbCompiled(problem, self.options)
