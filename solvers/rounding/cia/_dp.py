"""An exact CIA by reachability over rounding states on a uniform grid (:func:`solve_dp`).

On a uniform grid the deficit of mode ``i`` after ``k`` intervals is ``sum_{j<k} w_rel[i, j] dt - n_i dt``:
it depends only on how many intervals ``n_i`` the mode got, not on which.  So "is there a plan with
error ``eta <= t``?" is a reachability question over the states

    (k, current mode, its run length, whether that run continues ``w_prev``, the counts n_i,
     the intervals since each mode was switched off, the switches used per mode and in total)

whose deficits stay in ``[-t, t]^M``: the counts of each mode live in a band of width ``2 t / dt``, and
two plans that reach the same state have the same futures.  Run lengths and off times are only kept
up to the point where a constraint stops caring (capped), so the state space stays small.  Among the
states that differ only in the switches used, one with no more switches in any mode and in total reaches
everything the other reaches: only the Pareto-minimal ones are kept (exact).  The total up time of mode
``i`` is ``n_i dt``, so total maximum up times cost nothing extra.

The optimum is one of finitely many values ``|sum_{j<k} w_rel[i, j] dt - n dt|``; :func:`solve_dp`
bisects over those not above an upper bound (an incumbent's error or the error of a plan found by the
reachability run without an error bound, which also proves infeasibility when no plan reaches the end).
The definitions of every constraint are those of :mod:`solvers.rounding.cia`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._check import plan_error
from ._filters import build_tables, upper_index
from ._problem import DWELL_RTOL, BinApprox

_BIG = 1 << 40  # "unlimited" for integer caps
_T_RTOL = 1e-13  # deficits within this times the horizon of the threshold count as inside
_FNV_OFFSET = np.uint64(1469598103934665603)
_FNV_PRIME = np.uint64(1099511628211)


def is_uniform(dt: np.ndarray) -> bool:
    """True if every interval has the same length (the deficits then only depend on counts)."""
    return bool(dt.size > 0 and np.all(dt == dt[0]))


def _intervals(seconds: np.ndarray | None, run_s: np.ndarray, tol: float, at_least: bool) -> np.ndarray:
    """Per mode: the fewest intervals whose length reaches ``seconds`` (``at_least``), else the most that
    stay within it; lengths are ``run_s[r]`` (numpy's sum of r intervals, as the plan checks add them)."""
    m = run_s.size - 1
    if seconds is None:
        return np.zeros(0, dtype=np.int64)
    out = np.empty(seconds.size, dtype=np.int64)
    for i, s in enumerate(seconds):
        if at_least:
            out[i] = int(np.searchsorted(run_s >= s - tol, True)) if s - tol > 0 else 0
        else:
            out[i] = _BIG if math.isinf(s) else int(np.sum(run_s <= s + tol)) - 1
    return np.minimum(out, m) if at_least else out


class _Tables:
    """The integer form of the constraints on a uniform grid (intervals instead of seconds)."""

    def __init__(self, p: BinApprox) -> None:
        m, n = p.n_modes, p.n_intervals
        d = p.dt
        tol = DWELL_RTOL * float(d.max())
        run_s = np.array([d[:r].sum() for r in range(n + 1)])
        up_s = np.cumsum(np.r_[0.0, d])  # total up time of n intervals, added in order as bincount does
        zeros, big = np.zeros(m, dtype=np.int64), np.full(m, _BIG, dtype=np.int64)
        self.minup = _intervals(p.min_up_time, run_s, tol, True) if p.min_up_time is not None else zeros
        self.mindown = _intervals(p.min_down_time, run_s, tol, True) if p.min_down_time is not None else zeros
        self.maxup = _intervals(p.max_up_time, run_s, tol, False) if p.max_up_time is not None else big
        self.totup = _intervals(p.total_max_up_time, up_s, tol, False) if p.total_max_up_time is not None else big
        self.smax = p.max_switches if p.max_switches is not None else big
        self.rmax = p.max_total_switches if p.max_total_switches is not None else _BIG
        self.runcap = np.maximum(self.minup, np.where(self.maxup < _BIG, self.maxup, 0))
        _, _, _, trans, forbid = p._extra_arrays()
        self.trans, self.forbid = trans, forbid
        self.prev = -1 if p.previous_mode is None else p.previous_mode
        a = np.ascontiguousarray(p.w_rel, dtype=np.float64)
        self.cum_a = np.zeros((m, n + 1))
        self.cum_a[:, 1:] = np.cumsum(a * d[0], axis=1)
        self.dt = float(d[0])
        self.horizon = float(d.sum())
        ac = np.clip(a, 0.0, 1.0)  # the look-ahead needs monotone sums
        self.look_a = np.zeros((m, n + 1))
        self.look_b = np.zeros((m, n + 1))
        self.look_a[:, 1:] = np.cumsum(ac * d[0], axis=1)
        self.look_b[:, 1:] = np.cumsum((1.0 - ac) * d[0], axis=1)
        clipped = float((np.abs(a - ac).max(axis=0) * d).sum())
        self.look_margin = 4.0 * clipped + 1e-12 * self.horizon
        self.use_look = p.max_switches is not None or p.max_total_switches is not None


@njit(cache=True)
def _budget_ok(new, c, k, t, tab):
    """The switch-budget look-ahead of the branch-and-bound (proof: :mod:`solvers.rounding.cia._search`) at
    level k with current mode c and the counts, switches and total of ``new``."""
    smax, rmax, cum_a, dt = tab[4], tab[5], tab[9], tab[10]
    look_a, look_b, cnt_off, cnt_on = tab[13], tab[14], tab[15], tab[16]
    m, n1 = cum_a.shape
    r_left = rmax - new[3 + 3 * m]
    total = 0
    for i in range(m):
        e = cum_a[i, k] - new[3 + i] * dt
        if i == c:
            q = upper_index(look_b, i, k, t + e)
            segs = 1 if q >= n1 - 1 else 1 + cnt_off[i, q]
        else:
            q = upper_index(look_a, i, k, t - e)
            segs = 1 if q >= n1 - 1 else 1 + cnt_on[i, q]
        allowed = min(smax[i] - new[3 + 2 * m + i], r_left)
        if segs - 1 > allowed:
            return False
        total += segs - 1
    return total <= 2 * r_left


@njit(cache=True)
def _child(row, j, k, t, tol, tab, new):
    """The state after mode j on interval k from state ``row`` into ``new``; False if j is not allowed."""
    minup, mindown, maxup, totup, smax, rmax, runcap, trans, forbid, cum_a, dt, track = tab[:12]
    look = tab[12]
    m = cum_a.shape[0]
    if forbid[j, k]:
        return False
    c, r, cont = row[0] - 1, row[1], row[2]
    for f in range(row.shape[0]):
        new[f] = row[f]
    if c >= 0 and j == c:
        r += 1
        if r > maxup[j]:
            return False
    else:
        if maxup[j] < 1:
            return False
        if c >= 0:
            if (cont == 0 and r < minup[c]) or not trans[c, j] or row[3 + m + j] < mindown[j]:
                return False
            sc, sj, tot = row[3 + 2 * m + c] + 1, row[3 + 2 * m + j] + 1, row[3 + 3 * m] + 1
            if sc > smax[c] or sj > smax[j] or tot > rmax:
                return False
            new[3 + 2 * m + c], new[3 + 2 * m + j], new[3 + 3 * m] = sc, sj, tot
            new[3 + m + c] = 0
        r, cont = 1, 0
    if track[j]:
        new[3 + j] += 1
        if new[3 + j] > totup[j]:
            return False
    if t < np.inf:
        for i in range(m):
            if abs(cum_a[i, k + 1] - new[3 + i] * dt) > t + tol:
                return False
    if look[0] > 0 and not _budget_ok(new, j, k + 1, t + look[1], tab):
        return False
    for i in range(m):
        if i != j:
            new[3 + m + i] = min(new[3 + m + i] + 1, mindown[i])
    new[3 + m + j] = mindown[j]
    new[0], new[1] = j + 1, min(r, runcap[j])
    new[2] = cont if new[1] < minup[j] else 0
    return True


@njit(cache=True)
def _hash(row, nkey):
    h = _FNV_OFFSET
    for f in range(nkey):
        h = (h ^ np.uint64(row[f] & 0xFFFFFFFF)) * _FNV_PRIME
    return h


@njit(cache=True)
def _dominated(a, b, nkey, nf):
    """True if state b has the same key fields as a and no fewer switches anywhere (a dominates b)."""
    for f in range(nkey):
        if a[f] != b[f]:
            return False
    for f in range(nkey, nf):
        if a[f] > b[f]:
            return False
    return True


@njit(cache=True)
def _pareto(child, cpar, cmode, nchild, nkey, nxt, npar, nmode):
    """Keep one state per key and, among those differing only in switches used, the Pareto-minimal ones."""
    nf = child.shape[1]
    h = np.empty(nchild, dtype=np.uint64)
    for s in range(nchild):
        h[s] = _hash(child[s], nkey)
    order = np.argsort(h)
    cost = np.zeros(nchild, dtype=np.int64)
    for s in range(nchild):
        for f in range(nkey, nf):
            cost[s] += child[s, f]
    nout = 0
    g0 = 0
    while g0 < nchild:
        g1 = g0 + 1
        while g1 < nchild and h[order[g1]] == h[order[g0]]:
            g1 += 1
        for p in range(g0 + 1, g1):  # fewest switches first, so a kept state is never dominated later
            q = p
            while q > g0 and cost[order[q - 1]] > cost[order[q]]:
                order[q - 1], order[q] = order[q], order[q - 1]
                q -= 1
        first = nout
        for p in range(g0, g1):
            s = order[p]
            dom = False
            for o in range(first, nout):
                if _dominated(nxt[o], child[s], nkey, nf):
                    dom = True
                    break
            if not dom:
                nxt[nout] = child[s]
                npar[nout], nmode[nout] = cpar[s], cmode[s]
                nout += 1
        g0 = g1
    return nout


@njit(cache=True)
def _grow(x, size):
    if size <= x.shape[0]:
        return x
    y = np.empty(max(size, 2 * x.shape[0]), dtype=x.dtype)
    y[: x.shape[0]] = x
    return y


@njit(cache=True)
def _reach(t, tol, tab, start, max_states):
    """Reachability over all N intervals with deficits in [-t, t]; returns (modes or empty, states, status)
    with status 1 = a plan reaches the end, 0 = none does (a proof), -1 = more than max_states states."""
    forbid = tab[8]
    m, n = forbid.shape
    nkey = 3 + 2 * m
    cur = start.reshape(1, start.size).copy()
    par_all = np.empty(1024, dtype=np.int64)
    mode_all = np.empty(1024, dtype=np.int64)
    level = np.zeros(n + 2, dtype=np.int64)
    total = 0
    for k in range(n):
        ncur = cur.shape[0]
        child = np.empty((ncur * m, start.size), dtype=np.int64)
        cpar = np.empty(ncur * m, dtype=np.int64)
        cmode = np.empty(ncur * m, dtype=np.int64)
        nchild = 0
        for s in range(ncur):
            for j in range(m):
                if _child(cur[s], j, k, t, tol, tab, child[nchild]):
                    cpar[nchild], cmode[nchild] = s, j
                    nchild += 1
        total += nchild
        if total > max_states:
            return np.zeros(0, dtype=np.int64), total, -1
        nxt = np.empty((nchild, start.size), dtype=np.int64)
        npar = np.empty(nchild, dtype=np.int64)
        nmode = np.empty(nchild, dtype=np.int64)
        nout = _pareto(child, cpar, cmode, nchild, nkey, nxt, npar, nmode)
        if nout == 0:
            return np.zeros(0, dtype=np.int64), total, 0
        par_all = _grow(par_all, level[k + 1] + nout)
        mode_all = _grow(mode_all, level[k + 1] + nout)
        par_all[level[k + 1] : level[k + 1] + nout] = npar[:nout]
        mode_all[level[k + 1] : level[k + 1] + nout] = nmode[:nout]
        level[k + 2] = level[k + 1] + nout
        cur = nxt[:nout]
    modes = np.empty(n, dtype=np.int64)
    s = 0
    for k in range(n - 1, -1, -1):
        g = level[k + 1] + s
        modes[k] = mode_all[g]
        s = par_all[g]
    return modes, total, 1


def _start_state(tab: _Tables, m: int) -> np.ndarray:
    row = np.zeros(4 + 3 * m, dtype=np.int64)
    row[0] = tab.prev + 1
    row[2] = 1 if tab.prev >= 0 else 0  # a continued w_prev has met its minimum up time
    row[3 + m : 3 + 2 * m] = tab.mindown  # no mode has been switched off yet
    return row


def _candidates(tab: _Tables, ub: float, tol: float) -> np.ndarray:
    """The sorted distinct deficits ``|cum_a[i, k] - n dt|`` (k >= 1) that do not exceed ``ub``."""
    w = int(math.ceil(ub / tab.dt)) + 1
    c = tab.cum_a[:, 1:]
    base = np.floor(c / tab.dt)
    vals = np.abs(c[..., None] - (base[..., None] + np.arange(-w, w + 2)) * tab.dt).ravel()
    return np.unique(vals[vals <= ub + tol])


def _run(tab: _Tables, m: int, t: float, track: np.ndarray, budget: int) -> tuple[np.ndarray | None, int, int]:
    args = (tab.minup, tab.mindown, tab.maxup, tab.totup, tab.smax, tab.rmax, tab.runcap, tab.trans, tab.forbid)
    tol = _T_RTOL * tab.horizon
    m1 = tab.cum_a.shape[1]
    cnt_off, cnt_on = np.zeros((m, m1), dtype=np.int64), np.zeros((m, m1), dtype=np.int64)
    use_look = tab.use_look and math.isfinite(t)
    margin = tab.look_margin + 2.0 * tol
    if use_look:
        build_tables(tab.look_a, tab.look_b, 2.0 * (t + margin), cnt_off, cnt_on)
    look = np.array([1.0 if use_look else 0.0, margin])
    packed = (*args, tab.cum_a, tab.dt, track, look, tab.look_a, tab.look_b, cnt_off, cnt_on)
    modes, states, status = _reach(t, tol, packed, _start_state(tab, m), budget)
    return (modes if status == 1 else None), int(states), int(status)


def solve_dp(
    problem: BinApprox, ub_modes: np.ndarray | None = None, max_states: int | None = None
) -> tuple[str, np.ndarray | None, int]:
    """Solve ``problem`` (uniform grid) exactly: ``(status, modes, states)`` with status ``'ok'`` (modes
    optimal), ``'infeasible'`` (no plan: a proof) or ``'limit'`` (more than ``max_states`` states in
    total; modes is then the best plan known, possibly ``ub_modes``).  ``ub_modes``: a feasible plan."""
    if not is_uniform(problem.dt):
        raise ValueError("solve_dp needs a uniform grid")
    m = problem.n_modes
    tab = _Tables(problem)
    budget = _BIG if max_states is None else int(max_states)
    a, d = np.ascontiguousarray(problem.w_rel), np.ascontiguousarray(problem.dt)
    best, states = ub_modes, 0
    if best is None:
        track = tab.totup < _BIG
        best, states, status = _run(tab, m, np.inf, track, budget)
        if status <= 0:
            return ("infeasible" if status == 0 else "limit"), None, states
    tol = _T_RTOL * tab.horizon
    cand = _candidates(tab, plan_error(a, d, best), tol)
    lo, hi = 0, cand.size  # the optimum is cand[lo..hi-1] or best's own error
    track = np.ones(m, dtype=np.bool_)
    while lo < hi:
        mid = (lo + hi) // 2
        modes, used, status = _run(tab, m, float(cand[mid]), track, budget - states)
        states += used
        if status < 0:
            return "limit", best, states
        if modes is not None:
            best, hi = modes, mid
        else:
            lo = mid + 1
    return "ok", best, states
