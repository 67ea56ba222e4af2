"""CIA as the textbook MILP, written with highspy's modelling API and solved with HiGHS (:func:`solve_milp`).

The model is assembled as in pycombina's ``CombinaMILP``: one short ``_setup_*`` step per part
(previous mode, variables, SOS1 rows, integral-error bounds, switch indicators, per-mode switch
limits, total switch limit, minimum up times, minimum down times, maximum up times, total maximum
up times, allowed transitions, forbidden modes), called in this order by :func:`_build_model`;
:func:`solve_milp` sets the options, solves and maps HiGHS' status to a :class:`CiaResult`.
Definitions and conventions: :mod:`solvers.rounding.cia`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._problem import DWELL_RTOL, BinApprox, CiaResult, check_limits, make_result, modes_to_w

# ---------------------------------------------------------------------------
# model building (highspy modelling API)
# ---------------------------------------------------------------------------


@dataclass
class _Model:
    """The HiGHS model and its variables.

    ``w`` (M, N) binaries, ``eta`` the objective, ``s`` (M, N - k_first) switch indicators for
    intervals ``k_first..N-1`` (``None`` without switch limits), ``w_prev`` (M,) the constant
    column ``w[:, -1]`` (all zero without a previous mode).
    """

    h: Any  # highspy.Highs
    w: Any  # highspy.HighspyArray (M, N)
    eta: Any  # highspy.highs_var
    s: Any | None  # highspy.HighspyArray (M, N - k_first) or None
    k_first: int
    w_prev: np.ndarray

    def before(self, i: int, k: int) -> Any:
        """``w[i, k-1]``: a variable, or at ``k = 0`` the constant ``[i == w_prev]``."""
        return self.w[i, k - 1] if k > 0 else float(self.w_prev[i])


def _dwell_windows(dt: np.ndarray, L: float, tol: float) -> list[np.ndarray]:
    """For each start s: the intervals s+1..e that a block switched on at s must also cover."""
    n = dt.size
    cum = np.concatenate([[0.0], np.cumsum(dt)])
    out = []
    for s in range(n):
        # smallest e >= s with sum dt[s..e] >= L - tol (or N-1 if the horizon ends first)
        e = int(np.searchsorted(cum, cum[s] + L - tol, side="left")) - 1
        e = min(max(e, s), n - 1)
        out.append(np.arange(s + 1, e + 1))
    return out


def _setup_previous_mode(problem: BinApprox) -> tuple[np.ndarray, int]:
    """The constant column ``w[:, -1]`` (unit vector of ``w_prev``, zeros without it) and the
    first interval whose switch counts (0 against ``w_prev``, else 1: the choice at t = 0 is free)."""
    col = np.zeros(problem.n_modes)
    if problem.previous_mode is None:
        return col, 1
    col[problem.previous_mode] = 1.0
    return col, 0


def _setup_variables(h: Any, problem: BinApprox, w_prev: np.ndarray, k_first: int) -> _Model:
    """Columns in the order ``w`` (mode-major), ``eta >= 0``, then ``s`` in [0, 1] if switches are limited."""
    m, n = problem.n_modes, problem.n_intervals
    w = h.addBinaries(m, n)
    eta = h.addVariable(lb=0.0, ub=h.inf)
    need_s = problem.max_switches is not None or problem.max_total_switches is not None
    s = h.addVariables(m, n - k_first, lb=0.0, ub=1.0) if need_s else None
    return _Model(h=h, w=w, eta=eta, s=s, k_first=k_first, w_prev=w_prev)


def _setup_sos1(model: _Model) -> None:
    """Exactly one mode per interval: ``sum_i w[i, k] = 1``."""
    for k in range(model.w.shape[1]):
        model.h.addConstr(model.h.qsum(model.w[:, k]) == 1.0)


def _setup_error_bounds(model: _Model, problem: BinApprox) -> None:
    """``|C[i, k] - sum_{j<=k} w[i, j] dt_j| <= eta`` with ``C = cumsum(w_rel dt)``: two rows per (i, k)."""
    h, w, eta, dt = model.h, model.w, model.eta, problem.dt
    cum = np.cumsum(problem.w_rel * dt, axis=1)
    for i in range(problem.n_modes):
        acc = h.expr()  # sum_{j<=k} w[i, j] dt_j, extended in place
        for k in range(problem.n_intervals):
            acc += float(dt[k]) * w[i, k]
            h.addConstr(acc + eta >= float(cum[i, k]))  # C - sum w dt <= eta
            h.addConstr(acc - eta <= float(cum[i, k]))  # sum w dt - C <= eta


def _setup_switch_indicators(model: _Model, s: Any) -> None:
    """``s[i, k] >= |w[i, k] - w[i, k-1]|`` (two rows) for ``k = k_first..N-1``, ``w[:, -1] = w_prev``
    (``s``: the model's switch indicators)."""
    h, w = model.h, model.w
    for i in range(w.shape[0]):
        for c, k in enumerate(range(model.k_first, w.shape[1])):
            before = model.before(i, k)
            h.addConstr(s[i, c] - w[i, k] + before >= 0.0)
            h.addConstr(s[i, c] + w[i, k] - before >= 0.0)


def _setup_max_switches(model: _Model, s: Any, max_switches: np.ndarray) -> None:
    """Switches of mode i (ON or OFF): ``sum_k s[i, k] <= S_i``."""
    for i in range(s.shape[0]):
        model.h.addConstr(model.h.qsum(s[i]) <= float(max_switches[i]))


def _setup_max_total_switches(model: _Model, s: Any, max_total: int) -> None:
    """Mode changes: ``sum_{i,k} s[i, k] <= 2 R`` (one change switches one mode off and one on)."""
    if s.size:
        model.h.addConstr(s.sum() <= 2.0 * max_total)


def _dwell_starts(problem: BinApprox, times_s: np.ndarray) -> Iterator[tuple[int, int, np.ndarray]]:
    """``(i, s, window)`` for every mode i with a positive time in ``times_s`` (minimum up or down
    times) and every start s: the intervals j > s with ``sum dt[s..j-1] < times_s[i] - tol``."""
    tol = DWELL_RTOL * float(problem.dt.max())
    for i in range(problem.n_modes):
        if times_s[i] > 0:
            for s, window in enumerate(_dwell_windows(problem.dt, float(times_s[i]), tol)):
                yield i, s, window


def _setup_min_up_times(model: _Model, problem: BinApprox, min_up_time: np.ndarray) -> None:
    """A block switched on at s covers its dwell window: ``w[i, s] - w[i, s-1] <= w[i, j]``.

    At ``s = 0``, ``w[i, -1]`` is ``[i == w_prev]``, 0 without ``w_prev`` (the first block counts
    as switched on); modes with a zero minimum up time get no rows.
    """
    w, rows = model.w, []
    for i, s, window in _dwell_starts(problem, min_up_time):
        switched_on = w[i, s] - model.before(i, s)
        rows += [switched_on - w[i, int(j)] <= 0.0 for j in window]
    _add_distinct_rows(model.h, rows)


def _setup_min_down_times(model: _Model, problem: BinApprox, min_down_time: np.ndarray) -> None:
    """A mode switched off at s stays off on its down window: ``w[i, s-1] - w[i, s] <= 1 - w[i, j]``.

    The window of ``s`` is that of the dwell rows (intervals j > s with ``sum dt[s..j-1] < D_i - tol``).
    At ``s = 0`` only ``w_prev`` can be switched off (``w[w_prev, -1] = 1``).
    """
    w, rows = model.w, []
    for i, s, window in _dwell_starts(problem, min_down_time):
        if s == 0 and model.w_prev[i] == 0:
            continue  # nothing was on before t = 0
        switched_off = model.before(i, s) - w[i, s]
        rows += [switched_off + w[i, int(j)] <= 1.0 for j in window]
    _add_distinct_rows(model.h, rows)


def _setup_max_up_times(model: _Model, problem: BinApprox, max_up_time: np.ndarray) -> None:
    """Every window s..e of total length > U_i + tol (the shortest from each s) has an interval off
    mode i: ``sum_{j=s}^{e} w[i, j] <= e - s``.  A run continuing ``w_prev`` counts from t = 0."""
    w, dt = model.w, problem.dt
    tol = DWELL_RTOL * float(dt.max())
    cum = np.concatenate([[0.0], np.cumsum(dt)])
    rows = []
    for i in range(problem.n_modes):
        limit = float(max_up_time[i])
        if not math.isfinite(limit):
            continue
        for s in range(problem.n_intervals):
            q = int(np.searchsorted(cum, cum[s] + limit + tol, side="right"))  # first q: sum dt[s..q-1] > U + tol
            if q <= problem.n_intervals:
                rows.append(model.h.qsum(w[i, s:q]) <= float(q - 1 - s))
    _add_distinct_rows(model.h, rows)


def _setup_total_max_up_times(model: _Model, problem: BinApprox, total_max_up_time: np.ndarray) -> None:
    """Time in mode i: ``sum_k dt_k w[i, k] <= T_i + tol``."""
    tol = DWELL_RTOL * float(problem.dt.max())
    rows = []
    for i in range(problem.n_modes):
        limit = float(total_max_up_time[i])
        if math.isfinite(limit):
            rows.append(model.h.qsum(float(dt) * model.w[i, k] for k, dt in enumerate(problem.dt)) <= limit + tol)
    _add_distinct_rows(model.h, rows)


def _setup_allowed_transitions(model: _Model, allowed: np.ndarray) -> None:
    """No change i -> j for a disallowed pair: ``w[i, k-1] + w[j, k] <= 1`` (k = 0: ``w[i, -1] = [i == w_prev]``)."""
    w = model.w
    m, n = w.shape
    rows = []
    for i in range(m):
        for j in range(m):
            if i == j or allowed[i, j]:
                continue
            if model.w_prev[i] == 1:
                rows.append(1.0 + w[j, 0] <= 1.0)
            rows += [w[i, k - 1] + w[j, k] <= 1.0 for k in range(1, n)]
    _add_distinct_rows(model.h, rows)


def _setup_forbidden_modes(model: _Model, forbidden: np.ndarray) -> None:
    """Mode i may not be active on interval k: the upper bound of ``w[i, k]`` is 0."""
    idx = np.array([model.w[i, k].index for i, k in zip(*np.nonzero(forbidden))], dtype=np.int32)
    if idx.size:
        model.h.changeColsBounds(idx.size, idx, np.zeros(idx.size), np.zeros(idx.size))


def _add_distinct_rows(h: Any, rows: list) -> None:
    """Add constraint expressions in one ``addRows`` call. ``addConstr`` merges repeated
    variables row by row (about 11 us a row, most of a long-dwell model's build time); these rows
    name each variable once (w[i, s], w[i, s - 1], w[i, j] with j > s), so nothing is merged."""
    if not rows:
        return
    starts = np.cumsum([0] + [len(row.idxs) for row in rows[:-1]]).astype(np.int32)
    index = np.array([k for row in rows for k in row.idxs], dtype=np.int32)
    value = np.array([v for row in rows for v in row.vals], dtype=float)
    lower = np.array([row.bounds[0] for row in rows], dtype=float)
    upper = np.array([row.bounds[1] for row in rows], dtype=float)
    h.addRows(len(rows), lower, upper, index.size, starts, index, value)


def _build_model(h: Any, problem: BinApprox) -> _Model:
    """Add the CIA MILP of ``problem`` to the empty model ``h`` (objective: ``eta``, set by the caller)."""
    w_prev, k_first = _setup_previous_mode(problem)
    model = _setup_variables(h, problem, w_prev, k_first)
    _setup_sos1(model)
    _setup_error_bounds(model, problem)
    if model.s is not None:
        _setup_switch_indicators(model, model.s)
        if problem.max_switches is not None:
            _setup_max_switches(model, model.s, problem.max_switches)
        if problem.max_total_switches is not None:
            _setup_max_total_switches(model, model.s, problem.max_total_switches)
    if problem.min_up_time is not None:
        _setup_min_up_times(model, problem, problem.min_up_time)
    if problem.min_down_time is not None:
        _setup_min_down_times(model, problem, problem.min_down_time)
    if problem.max_up_time is not None:
        _setup_max_up_times(model, problem, problem.max_up_time)
    if problem.total_max_up_time is not None:
        _setup_total_max_up_times(model, problem, problem.total_max_up_time)
    if problem.allowed_transitions is not None:
        _setup_allowed_transitions(model, problem.allowed_transitions)
    if problem.forbidden_modes is not None:
        _setup_forbidden_modes(model, problem.forbidden_modes)
    return model


# ---------------------------------------------------------------------------
# solve
# ---------------------------------------------------------------------------


def _set_options(h: Any, time_limit_s: float | None) -> None:
    h.setOptionValue("output_flag", False)
    h.setOptionValue("mip_rel_gap", 0.0)
    h.setOptionValue("mip_abs_gap", 0.0)
    h.setOptionValue("mip_feasibility_tolerance", 1e-9)
    h.setOptionValue("primal_feasibility_tolerance", 1e-9)
    h.setOptionValue("random_seed", 0)
    if time_limit_s is not None:
        h.setOptionValue("time_limit", float(time_limit_s))


def _read_result(model: _Model) -> tuple[np.ndarray | None, str, int, float]:
    """(w rounded to the nearest SOS1 vertex or None, status, nodes, lower bound) after the solve."""
    import highspy

    h = model.h
    m, n = model.w.shape
    ms = h.getModelStatus()
    info = h.getInfo()
    nodes = int(getattr(info, "mip_node_count", 0))
    dual = float(getattr(info, "mip_dual_bound", -math.inf))
    w = None
    if info.primal_solution_status == highspy.SolutionStatus.kSolutionStatusFeasible:
        x = np.asarray(h.getSolution().col_value)[: m * n].reshape(m, n)  # w comes first
        w = modes_to_w(np.argmax(x, axis=0), m)
    if ms == highspy.HighsModelStatus.kOptimal and w is not None:
        status = "ok"
    elif ms == highspy.HighsModelStatus.kInfeasible:
        status, w = "infeasible", None
    else:
        status = "limit"
    lb = dual if math.isfinite(dual) else 0.0
    if status == "infeasible":
        lb = math.inf
    return w, status, nodes, max(lb, 0.0)


def solve_milp(problem: BinApprox, time_limit_s: float | None = None) -> CiaResult:
    """Solve ``problem`` as the standard CIA MILP with HiGHS (``highspy``).

    Variables ``w[i,k]`` binary, ``eta >= 0``; ``sum_i w[i,k] = 1``; ``|C[i,k] - sum_{j<=k} w[i,j]
    dt_j| <= eta``; switches through ``s[i,k] >= |w[i,k] - w[i,k-1]|`` with ``sum_k s[i,k] <= S_i``
    and ``sum_{i,k} s[i,k] <= 2 R`` (one mode change flips two modes); dwell times by
    ``w[i,s] - w[i,s-1] <= w[i,j]`` on the dwell window of ``s``; down times, run and total up
    times, transitions and forbidden modes as in the ``_setup_*`` steps.  Optimality gaps are set to 0
    and feasibility tolerances to 1e-9; ``eta`` is re-evaluated from the rounded ``w``.
    """
    import highspy

    if not isinstance(problem, BinApprox):
        raise ValueError(f"problem must be a BinApprox, got {type(problem).__name__}")
    check_limits(None, time_limit_s)
    t0 = time.perf_counter()
    h = highspy.Highs()
    _set_options(h, time_limit_s)
    model = _build_model(h, problem)
    h.minimize(model.eta)
    w, status, nodes, lb = _read_result(model)
    solve_s = time.perf_counter() - t0
    return make_result(problem, w, status, nodes, solve_s, lb, "milp")
