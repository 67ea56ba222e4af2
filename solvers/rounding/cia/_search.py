"""CIA's rounding search: a dedicated branch-and-bound over roundings, compiled with numba (:func:`solve_bnb`,
``cia[method=bnb]``; not the registered solver ``bnb``, whose branch-and-bound solves NLPs).

Method, bounds and conventions: :mod:`solvers.rounding.cia`; the proofs are in the comments below.
The compiled search keeps its state in five records (named tuples of arrays: :class:`_Instance`,
:class:`_Limits`, :class:`_Stack`, :class:`~solvers.rounding.cia._memo.Memo` (the dominance table),
:class:`_Progress`), allocated by :class:`_Search`; :func:`solve_bnb` runs :func:`_search_run` in chunks
of nodes from a SUR / threshold-rounding incumbent.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from numba import njit

from ._check import np_sum, plan_error
from ._filters import build_tables as _build_tables
from ._filters import filter_children, update_state, usage
from ._filters import upper_index as _upper_index
from ._incumbent import incumbent_of_arrays
from ._memo import FIRST_BITS, Memo, grown_memo, max_bits, memo_check_insert, new_memo
from ._problem import DWELL_RTOL, BinApprox, CiaResult, check_limits, make_result, modes_to_w

_CHUNK_NODES = 200_000  # nodes per chunk; time/node limits are checked between chunks
_ETA_RTOL = 1e-12  # improvements smaller than this times the horizon count as ties


# ---------------------------------------------------------------------------
# state of the compiled search (level k = 0..N: intervals 0..k-1 fixed); kernels update it in place
# ---------------------------------------------------------------------------


class _Instance(NamedTuple):
    """The instance, read-only: relaxed control, grid, look-ahead sums and tolerances."""

    a: np.ndarray  # (M, N) relaxed control w_rel
    d: np.ndarray  # (N,) interval lengths dt
    cum_a: np.ndarray  # (M, N+1) cumulative sums of clip(a, 0, 1) dt (look-ahead, OFF segments)
    cum_b: np.ndarray  # (M, N+1) cumulative sums of (1 - clip(a, 0, 1)) dt (ON segments)
    eta_tol: float  # improvements smaller than this count as ties
    look_margin: float  # safety margin of the look-ahead bound (clipping, ties)


class _Limits(NamedTuple):
    """The combinatorial constraints, read-only ('unlimited' / 'none' encoded as in BinApprox._arrays)."""

    smax: np.ndarray  # (M,) int64 switch budget per mode
    rmax: int  # budget of mode changes
    minup: np.ndarray  # (M,) minimum up times (zeros: none)
    dwell_tol: float  # dwell-time tolerance
    use_look: bool  # switches are limited: use the look-ahead bound
    cmp_sw: bool  # dominance compares the per-mode switch counts
    cmp_tot: bool  # dominance compares the total switch count
    extra: bool  # any run-time / mode constraint below is set: filter children (_filters)
    mindown: np.ndarray  # (M,) minimum down times (zeros: none)
    maxup: np.ndarray  # (M,) maximum up times (inf: none)
    totup: np.ndarray  # (M,) total maximum up times (inf: none)
    trans: np.ndarray  # (M, M) bool allowed transitions (all True: none)
    forbid: np.ndarray  # (M, N) bool forbidden modes (all False: none)
    use_down: bool  # minimum down times are set (dominance compares off times)
    use_maxup: bool  # maximum up times are set (dominance compares the run length)
    use_tot: bool  # total maximum up times are set (dominance compares the up times)


class _Stack(NamedTuple):
    """The per-level stack of the depth-first search (row / entry k: level k)."""

    E: np.ndarray  # (N+1, M) accumulated deficit sum_{j<k} (w_rel - w)[i, j] dt_j
    cur: np.ndarray  # (N+1,) mode on interval k-1 (w_prev or -1 at level 0)
    sw: np.ndarray  # (N+1, M) switches of mode i so far
    tot: np.ndarray  # (N+1,) mode changes so far
    dwell: np.ndarray  # (N+1,) time spent in cur[k] since it was switched on (inf: w_prev continued)
    peak: np.ndarray  # (N+1,) max_{j<=k} max_i |E[j, i]| (prefix error: a lower bound)
    cand: np.ndarray  # (N, M) children of level k in branching order, cand[k, :ncand[k]]
    ncand: np.ndarray  # (N,) number of children
    ptr: np.ndarray  # (N,) next child to try
    run: np.ndarray  # (N+1,) length of the current run within the horizon (only with lim.extra)
    up: np.ndarray  # (N+1, M) time spent in mode i so far (only with lim.extra)
    off: np.ndarray  # (N+1, M) time since mode i was switched off (inf: never / current; lim.extra)
    ok: np.ndarray  # (M,) scratch: children allowed by the run-time / mode constraints
    use: np.ndarray  # (2M+1,) scratch: dominance vector of the new node (_filters.usage)


class _Progress(NamedTuple):
    """Incumbent, counters and look-ahead tables; resumable between compiled calls."""

    best: np.ndarray  # (N,) modes of the incumbent
    eta: np.ndarray  # (1,) its error (inf: none)
    state: np.ndarray  # (4,) int64 [level, nodes, have_incumbent, initialised]
    cnt_off: np.ndarray  # (M, N+1) greedy OFF-first segment counts for the incumbent's eta
    cnt_on: np.ndarray  # (M, N+1) greedy ON-first segment counts


# ---------------------------------------------------------------------------
# compiled branch-and-bound
# ---------------------------------------------------------------------------
# Look-ahead bound (proof).  Fix a target eta (the incumbent value) and a node at level k with
# current mode c.  Follow one mode i in any completion with error <= eta.  On [k, N) the intervals
# split into maximal alternating OFF/ON segments of mode i; there are exactly (boundaries + 1)
# segments and every boundary is a switch of mode i (and a mode change).  During an OFF segment
# the deficit rises by A = sum a_ij dt_j, during an ON segment it falls by B = sum (1 - a_ij) dt_j;
# since it stays in [-eta, eta], every segment has A <= 2 eta (OFF) or B <= 2 eta (ON), and the
# first one (ON iff i == c) starts at E_i, so A <= eta - E_i or B <= eta + E_i.  Among all
# alternating covers of [k, N) obeying these weight limits (a relaxation: it forgets how modes
# interact), the greedy one that extends each segment as far as possible needs the fewest
# segments: by induction its j-th segment ends no earlier than the j-th segment of any other
# cover (a later start only shrinks the next segment's weight, weights being nonnegative), so
# it reaches N no later.  Hence  greedy_i - 1 <= boundaries_i <= min(S_i - sigma_i, R - tot), and,
# because every mode change flips exactly two modes,  sum_i (greedy_i - 1) <= 2 (R - tot).
# A node violating one of these has no completion with error <= eta and is pruned.  The
# greedy counts after the first segment only depend on (i, position, segment type) and are
# tabulated (cnt_off / cnt_on, :func:`solvers.rounding.cia._filters.build_tables`) whenever eta changes;
# the first segment is a binary search.


@njit(cache=True)
def _lookahead_ok(k, c, eta, inst, lim, st, prog):
    """False if the node at level k (current mode c) provably has no completion with error <= eta."""
    e_row, sw_row, tot = st.E[k], st.sw[k], st.tot[k]
    smax, rmax, cum_a, cum_b, cnt_off, cnt_on = lim.smax, lim.rmax, inst.cum_a, inst.cum_b, prog.cnt_off, prog.cnt_on
    m = e_row.shape[0]
    n = cum_a.shape[1] - 1
    r_left = rmax - tot
    total = 0
    for i in range(m):
        if i == c:
            q = _upper_index(cum_b, i, k, eta + e_row[i])
            segs = 1 if q >= n else 1 + cnt_off[i, q]
        else:
            q = _upper_index(cum_a, i, k, eta - e_row[i])
            segs = 1 if q >= n else 1 + cnt_on[i, q]
        need = segs - 1
        allowed = smax[i] - sw_row[i]
        if r_left < allowed:
            allowed = r_left
        if need > allowed:
            return False
        total += need
    return total <= 2 * r_left


@njit(cache=True, inline="always")  # called twice: make sure it is inlined (see _search_run)
def _gen_children(k, inst, lim, st):
    """Children of level k in branching order: allowed modes by decreasing SUR deficit."""
    a, d, smax, rmax, minup, dwell_tol = inst.a, inst.d, lim.smax, lim.rmax, lim.minup, lim.dwell_tol
    E, cur, sw, tot, dwell, cand, ncand, ptr = st.E, st.cur, st.sw, st.tot, st.dwell, st.cand, st.ncand, st.ptr
    m = a.shape[0]
    c = cur[k]
    ptr[k] = 0
    if c >= 0 and dwell[k] < minup[c] - dwell_tol:
        cand[k, 0] = c
        ncand[k] = 1
        return
    can_switch = c < 0 or (sw[k, c] < smax[c] and tot[k] < rmax)
    cnt = 0
    for j in range(m):
        if j == c or c < 0 or (can_switch and sw[k, j] < smax[j]):
            g = E[k, j] + a[j, k] * d[k]
            # insertion sort by decreasing g, ties to the lower index (stable)
            pos = cnt
            while pos > 0:
                o = cand[k, pos - 1]
                if E[k, o] + a[o, k] * d[k] < g:
                    cand[k, pos] = o
                    pos -= 1
                else:
                    break
            cand[k, pos] = j
            cnt += 1
    ncand[k] = cnt


@njit(cache=True)
def _filter_children(k, inst, lim, st):
    """Drop the children of level k that break a run-time / mode constraint (only with lim.extra)."""
    filter_children(
        k, inst.d, lim.maxup, lim.totup, lim.mindown, lim.trans, lim.forbid, lim.dwell_tol, st.run, st.up, st.off,
        st.cur, st.ok, st.cand, st.ncand,
    )  # fmt: skip


@njit(cache=True)
def _child_deficits(k, j, a, d, E, peak):
    """Deficits E[k+1] of the child 'mode j on interval k'; returns its prefix error."""
    m = a.shape[0]
    dk = d[k]
    pk = peak[k]
    k1 = k + 1
    for i in range(m):
        e = E[k, i] + a[i, k] * dk
        if i == j:
            e -= dk
        E[k1, i] = e
        if abs(e) > pk:
            pk = abs(e)
    return pk


@njit(cache=True)
def _search_start(inst, lim, st, prog):
    """First call of a search: children of the root and, for an initial incumbent, the look-ahead tables."""
    prog.state[3] = 1
    _gen_children(0, inst, lim, st)
    if lim.extra:
        _filter_children(0, inst, lim, st)
    if lim.use_look and prog.state[2] == 1:
        _build_tables(inst.cum_a, inst.cum_b, 2.0 * prog.eta[0] + inst.look_margin, prog.cnt_off, prog.cnt_on)


@njit(cache=True)
def _new_incumbent(ub, inst, lim, st, prog):
    """The leaf at level N (error ub) is the new incumbent: store it, rebuild the look-ahead tables."""
    best, cur = prog.best, st.cur
    for r in range(best.shape[0]):
        best[r] = cur[r + 1]
    if lim.use_look:
        _build_tables(inst.cum_a, inst.cum_b, 2.0 * ub + inst.look_margin, prog.cnt_off, prog.cnt_on)


# Speed: numba increfs (an atomic add) every array it reads out of a record, and a call that is not
# inlined copies its records; per node that would cost up to 3x the whole search.  So the loop reads
# its arrays once per call and updates a child's counters itself, and the per-node helpers take arrays
# or are inlined (LLVM inlines those called once; _gen_children is marked inline="always").


@njit(cache=True)
def _search_run(inst, lim, st, memo, prog, budget):
    """Resume the depth-first search for at most ``budget`` nodes, or until the memo is half full;
    return 1 if stopped early, else 0.  The position (``prog.state``) and incumbent error
    (``prog.eta``) are read and written back."""
    a, d, eta_tol, look_margin = inst.a, inst.d, inst.eta_tol, inst.look_margin
    minup, use_look, cmp_sw, cmp_tot, extra = lim.minup, lim.use_look, lim.cmp_sw, lim.cmp_tot, lim.extra
    E, cur, sw, tot, dwell, peak, cand, ncand, ptr, run, up, off, ok, use = st  # _Stack order (unpacked once)
    state, eta, filled = prog.state, prog.eta, memo.filled
    m, n = a.shape
    if state[3] == 0:
        _search_start(inst, lim, st, prog)
    k, nodes, have, ub = state[0], state[1], state[2], eta[0]
    stop = nodes + budget
    while k >= 0 and nodes < stop and filled[0] < filled[1]:  # also stop when the memo is to grow
        if ptr[k] >= ncand[k]:
            k -= 1
            continue
        j = cand[k, ptr[k]]
        ptr[k] += 1
        nodes += 1
        pk = _child_deficits(k, j, a, d, E, peak)
        if pk >= ub - eta_tol:  # bound 1: the prefix error
            continue
        k1 = k + 1
        c = cur[k]
        dk = d[k]
        for i in range(m):
            sw[k1, i] = sw[k, i]
        if c < 0:
            tot[k1] = 0
            dwell[k1] = dk
        elif j != c:
            sw[k1, c] += 1
            sw[k1, j] += 1
            tot[k1] = tot[k] + 1
            dwell[k1] = dk
        else:
            tot[k1] = tot[k]
            dwell[k1] = dwell[k] + dk
        cur[k1] = j
        peak[k1] = pk
        if extra:
            update_state(k, j, c, d, run, up, off)
        if k1 == n:  # a leaf better than the incumbent
            ub = pk
            have = 1
            _new_incumbent(ub, inst, lim, st, prog)
            continue
        if use_look and have == 1 and not _lookahead_ok(k1, j, ub + 0.5 * look_margin, inst, lim, st, prog):
            continue  # bound 2: the switch budget cannot cover the rest of the horizon
        dw = min(dwell[k1], minup[j])  # once the dwell time is met, longer dwelling is worth nothing more
        if extra:
            usage(k1, j, lim.maxup, lim.mindown, lim.use_maxup, lim.use_tot, lim.use_down, run, up, off, use)
        e_tol = 0.01 * eta_tol
        if memo_check_insert(k1, j, E[k1], pk, sw[k1], tot[k1], dw, e_tol, cmp_sw, cmp_tot, extra, use, memo, nodes):
            continue  # bound 3: dominated by an explored node
        _gen_children(k1, inst, lim, st)
        if extra:
            _filter_children(k1, inst, lim, st)
        k = k1
    state[0], state[1], state[2], eta[0] = k, nodes, have, ub
    return 1 if k >= 0 else 0


@njit(cache=True)
def _search_resume(inst, lim, st, memo, prog, budget):
    """:func:`_search_run` on the records passed as plain tuples: numba types those several microseconds
    faster per call than named tuples."""
    return _search_run(_Instance(*inst), _Limits(*lim), _Stack(*st), Memo(*memo), _Progress(*prog), budget)


def _new_stack(n: int, m: int, prev: int, extra: bool) -> _Stack:
    cur = np.full(n + 1, -1, dtype=np.int64)
    rows = n + 1 if extra else 1  # the run-time state is only used with lim.extra
    cur[0] = prev
    dwell = np.zeros(n + 1)
    dwell[0] = np.inf  # a continued w_prev has satisfied its dwell time
    return _Stack(
        E=np.zeros((n + 1, m)),
        cur=cur,
        sw=np.zeros((n + 1, m), dtype=np.int64),
        tot=np.zeros(n + 1, dtype=np.int64),
        dwell=dwell,
        peak=np.zeros(n + 1),
        cand=np.zeros((n, m), dtype=np.int64),
        ncand=np.zeros(n, dtype=np.int64),
        ptr=np.zeros(n, dtype=np.int64),
        run=np.zeros(rows),
        up=np.zeros((rows, m)),
        off=np.full((rows, m), np.inf),
        ok=np.ones(m, dtype=np.bool_),
        use=np.zeros(2 * m + 1),
    )


@njit(cache=True)
def _look_sums(a, d, cum_a, cum_b):
    """Cumulative sums of clip(a, 0, 1) dt and (1 - clip(a, 0, 1)) dt into row-wise ``cum_a`` / ``cum_b``
    (column 0 stays 0); returns ``sum_k max_i |a - clip(a)| dt_k``, by how much clipping moves deficits."""
    m, n = a.shape
    moved = np.zeros(n)
    for i in range(m):
        sa = 0.0
        sb = 0.0
        for k in range(n):
            ac = min(max(a[i, k], 0.0), 1.0)
            sa += ac * d[k]
            sb += (1.0 - ac) * d[k]
            cum_a[i, k + 1] = sa
            cum_b[i, k + 1] = sb
            moved[k] = max(moved[k], abs(a[i, k] - ac))
    for k in range(n):
        moved[k] *= d[k]
    return np_sum(moved, 0, n)


class _Search:
    """The records of one branch-and-bound run (``inst, lim, stack, memo, prog``), resumable between calls."""

    def __init__(self, problem: BinApprox, a: np.ndarray, d: np.ndarray, arrays: tuple, extra_arrays: tuple) -> None:
        m, n = a.shape
        self.m, self.n = m, n
        smax, rmax, minup, prev = arrays
        mindown, maxup, totup, trans, forbid = extra_arrays
        self.extra = extra = problem.has_extra_constraints
        cum_a, cum_b = np.zeros((m, n + 1)), np.zeros((m, n + 1))  # the look-ahead needs monotone sums
        clipped = _look_sums(a, d, cum_a, cum_b)
        horizon = np_sum(d, 0, n)
        eta_tol = _ETA_RTOL * horizon
        dmax = float(d.max())
        # clipping changes deficits by at most `clipped`; the margin keeps the bound valid
        look_margin = 4.0 * clipped + 2.0 * eta_tol + 1e-12 * horizon
        self.inst = _Instance(a=a, d=d, cum_a=cum_a, cum_b=cum_b, eta_tol=eta_tol, look_margin=look_margin)
        self.lim = _Limits(
            smax=smax,
            rmax=rmax,
            minup=minup,
            dwell_tol=DWELL_RTOL * dmax,
            use_look=bool(problem.max_switches is not None or problem.max_total_switches is not None),
            cmp_sw=problem.max_switches is not None,
            cmp_tot=problem.max_total_switches is not None,
            extra=extra,
            mindown=mindown,
            maxup=maxup,
            totup=totup,
            trans=trans,
            forbid=forbid,
            use_down=problem.min_down_time is not None,
            use_maxup=problem.max_up_time is not None,
            use_tot=problem.total_max_up_time is not None,
        )
        self.top_bits = max_bits(n, m)
        self.memo: Memo = new_memo(min(FIRST_BITS, self.top_bits), self.top_bits, m, 1e-9 * dmax, extra)
        self.stack = _new_stack(n, m, prev, extra)
        self.prog = _Progress(
            best=np.full(n, -1, dtype=np.int64),
            eta=np.array([np.inf]),
            state=np.zeros(4, dtype=np.int64),
            cnt_off=np.zeros((m, n + 1), dtype=np.int64),
            cnt_on=np.zeros((m, n + 1), dtype=np.int64),
        )

    def set_incumbent(self, modes: np.ndarray, eta: float) -> None:
        self.prog.best[:] = modes
        self.prog.eta[0] = eta
        self.prog.state[2] = 1

    def run(self, budget: int) -> int:
        """Search at most ``budget`` more nodes, growing the memo when it asks to; 1 if stopped early, else 0."""
        stop = int(self.prog.state[1]) + int(budget)
        inst, lim, stack, prog = tuple(self.inst), tuple(self.lim), tuple(self.stack), tuple(self.prog)
        while True:
            if _search_resume(inst, lim, stack, tuple(self.memo), prog, stop - int(self.prog.state[1])) == 0:
                return 0
            if self.memo.filled[0] < self.memo.filled[1]:
                return 1
            self.memo = grown_memo(self.memo, self.top_bits, self.extra)
            if int(self.prog.state[1]) >= stop:
                return 1

    def open_lower_bound(self) -> float:
        """Smallest lower bound (prefix error) over the children not yet explored."""
        st, a, d = self.stack, self.inst.a, self.inst.d
        lb = float(self.prog.eta[0])
        k = int(self.prog.state[0])
        for lev in range(k + 1):
            for p in range(int(st.ptr[lev]), int(st.ncand[lev])):
                j = st.cand[lev, p]
                e = st.E[lev] + a[:, lev] * d[lev]
                e[j] -= d[lev]
                lb = min(lb, max(float(st.peak[lev]), float(np.abs(e).max())))
        return lb


_COMPILED = False


def _ensure_compiled() -> None:
    """Compile (or load from numba's on-disk cache) the search once, outside any timing."""
    global _COMPILED
    if _COMPILED:
        return
    tiny = BinApprox(np.array([[0.5, 0.5], [0.5, 0.5]]), 1.0).set_max_switches(1)
    s = _start(tiny)
    s.run(100)
    s.memo = grown_memo(s.memo, s.top_bits, s.extra)
    _COMPILED = True


def _start(problem: BinApprox) -> _Search:
    """The records of a new search on ``problem``, with the heuristics' incumbent set."""
    a = np.ascontiguousarray(problem.w_rel, dtype=np.float64)
    d = np.ascontiguousarray(problem.dt, dtype=np.float64)
    arrays, extra = problem._arrays(), problem._extra_arrays()
    s = _Search(problem, a, d, arrays, extra)
    modes, _ = incumbent_of_arrays(problem, a, d, arrays, extra)
    if modes is not None:
        s.set_incumbent(modes, plan_error(a, d, modes))  # = rounding_error of the plan
    return s


def solve_bnb(problem: BinApprox, max_nodes: int | None = None, time_limit_s: float | None = None) -> CiaResult:
    """Solve ``problem`` exactly by the compiled combinatorial branch-and-bound.

    Depth-first, SUR-ordered children; the initial incumbent is the best of SUR (when it
    satisfies the constraints) and threshold rounding.  With ``max_nodes`` / ``time_limit_s``
    (checked every 200 000 nodes) the search may stop early: status ``'limit'``, the best
    incumbent, and the smallest prefix-error bound of the open nodes as ``lower_bound``. ``anytime``
    holds ``(t_s, incumbent eta, lower bound)`` after the heuristics, after each chunk and at the end.
    ``solve_s`` includes the heuristics but not numba's one-off compilation (done, or loaded
    from the on-disk cache, once per process before the clock starts).
    """
    if not isinstance(problem, BinApprox):
        raise ValueError(f"problem must be a BinApprox, got {type(problem).__name__}")
    check_limits(max_nodes, time_limit_s)
    _ensure_compiled()
    t0 = time.perf_counter()
    s = _start(problem)
    trace = [(time.perf_counter() - t0, float(s.prog.eta[0]), 0.0)]  # eta >= 0: the trivial bound
    finished = False
    while True:
        budget = _CHUNK_NODES
        if max_nodes is not None:
            budget = min(budget, max_nodes - int(s.prog.state[1]))
            if budget <= 0:
                break
        if s.run(budget) == 0:
            finished = True
            break
        trace.append((time.perf_counter() - t0, float(s.prog.eta[0]), s.open_lower_bound()))
        if time_limit_s is not None and time.perf_counter() - t0 >= time_limit_s:
            break
    have = s.prog.state[2] == 1
    w = modes_to_w(s.prog.best, s.m) if have else None
    if finished:
        status, lb = ("ok", -math.inf) if have else ("infeasible", math.inf)
    else:
        status, lb = "limit", s.open_lower_bound()
    solve_s = time.perf_counter() - t0
    eta = plan_error(s.inst.a, s.inst.d, s.prog.best) if have else None  # = rounding_error(w_rel, w, dt)
    return make_result(problem, w, status, int(s.prog.state[1]), solve_s, lb, "bnb", trace=trace, eta=eta)
