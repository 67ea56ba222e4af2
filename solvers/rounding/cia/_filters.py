"""Feasibility filters of the branch-and-bound's children for the run-time and mode constraints
(minimum down time, maximum up time, total maximum up time, allowed transitions, forbidden modes).

Only called when one of them is set (``_Limits.extra``), so unconstrained searches do no extra
work.  The per-node state they use lives in the search stack (:class:`solvers.rounding.cia._search._Stack`):

* ``run[k]``: length of the current run of ``cur[k]`` within the horizon (a run continuing
  ``w_prev`` counts from ``t = 0``);
* ``up[k, i]``: time spent in mode ``i`` on intervals ``0..k-1``;
* ``off[k, i]``: time since mode ``i`` was last switched off (``inf``: never switched off, or
  ``i`` is the current mode); with ``w_prev`` a change at ``k = 0`` switches ``w_prev`` off at ``t = 0``.

It also holds the tables of the switch-budget look-ahead (:func:`build_tables`, :func:`upper_index`;
the bound's proof is in :mod:`solvers.rounding.cia._search`).  Conventions: :mod:`solvers.rounding.cia`.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def mark_allowed(k, c, d, maxup, totup, mindown, trans, forbid, tol, run, up, off, ok):
    """ok[j] = True iff mode j on interval k (after current mode c, -1: none) keeps every
    run-time / mode constraint satisfiable so far: not forbidden, run and total up times within
    their limits, and for a change c -> j an allowed transition into a mode off for long enough."""
    m = ok.shape[0]
    dk = d[k]
    for j in range(m):
        good = not forbid[j, k] and up[k, j] + dk <= totup[j] + tol
        if j == c:
            good = good and run[k] + dk <= maxup[j] + tol
        else:
            good = good and dk <= maxup[j] + tol
            if c >= 0:
                good = good and trans[c, j] and off[k, j] >= mindown[j] - tol
        ok[j] = good


@njit(cache=True)
def filter_children(k, d, maxup, totup, mindown, trans, forbid, tol, run, up, off, cur, ok, cand, ncand):
    """Keep (in order) only the children ``cand[k, :ncand[k]]`` allowed by :func:`mark_allowed`."""
    mark_allowed(k, cur[k], d, maxup, totup, mindown, trans, forbid, tol, run, up, off, ok)
    cnt = 0
    for p in range(ncand[k]):
        j = cand[k, p]
        if ok[j]:
            cand[k, cnt] = j
            cnt += 1
    ncand[k] = cnt


@njit(cache=True)
def update_state(k, j, c, d, run, up, off):
    """Run length, per-mode up times and off times of the child 'mode j on interval k' (level k+1)."""
    m = up.shape[1]
    k1 = k + 1
    dk = d[k]
    run[k1] = run[k] + dk if j == c else dk
    for i in range(m):
        up[k1, i] = up[k, i]
        off[k1, i] = off[k, i] + dk  # inf stays inf
    up[k1, j] += dk
    if c >= 0 and j != c:
        off[k1, c] = dk  # c switched off at the start of interval k
    off[k1, j] = np.inf


@njit(cache=True)
def usage(k1, j, maxup, mindown, use_maxup, use_tot, use_down, run, up, off, out):
    """Dominance vector of the node at level k1 (current mode j): smaller entries = freer future.

    ``[run of j (max up times), up[i] (total up times), -min(off[i], D_i) (min down times)]``;
    the entries of unset constraints are 0 so that they never block a dominance.
    """
    m = up.shape[1]
    out[0] = run[k1] if use_maxup and maxup[j] < np.inf else 0.0
    for i in range(m):
        out[1 + i] = up[k1, i] if use_tot else 0.0
        out[1 + m + i] = -min(off[k1, i], mindown[i]) if use_down else 0.0


@njit(cache=True)
def upper_index(cum, row, start, limit):
    """Largest q in [start, N] with cum[row, q] - cum[row, start] <= limit (cum nondecreasing)."""
    n = cum.shape[1] - 1
    target = cum[row, start] + limit
    lo = start
    hi = n
    if cum[row, hi] <= target:
        return hi
    while hi - lo > 1:  # invariant: cum[lo] <= target < cum[hi]
        mid = (lo + hi) // 2
        if cum[row, mid] <= target:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def build_tables(cum_a, cum_b, eta2, cnt_off, cnt_on):
    """Greedy segment counts for covering [p, N) with OFF/ON segments of weight <= eta2."""
    m, n1 = cum_a.shape
    n = n1 - 1
    big = 1 << 30
    for i in range(m):
        cnt_off[i, n] = 0
        cnt_on[i, n] = 0
        qa = n
        qb = n
        for p in range(n - 1, -1, -1):
            # furthest reach of an OFF (ON) segment starting at p; nonincreasing as p decreases
            while cum_a[i, qa] - cum_a[i, p] > eta2:
                qa -= 1
            while cum_b[i, qb] - cum_b[i, p] > eta2:
                qb -= 1
            if qa > p:
                cnt_off[i, p] = min(big, 1 + cnt_on[i, qa])
                if qb > p:
                    cnt_on[i, p] = min(big, 1 + cnt_off[i, qb])
                else:
                    cnt_on[i, p] = min(big, 1 + cnt_off[i, p])
            elif qb > p:
                cnt_on[i, p] = min(big, 1 + cnt_off[i, qb])
                cnt_off[i, p] = min(big, 1 + cnt_on[i, p])
            else:
                cnt_off[i, p] = big
                cnt_on[i, p] = big
