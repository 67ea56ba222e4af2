"""Incumbents of CIA's branch-and-bound: Sum-Up Rounding where it is feasible, dwell-time SUR, and
threshold rounding.

Dwell-time SUR (Zeile, Robuschi, Sager 2021) rounds with a look-ahead of one minimum up time: where
the current mode may be left, it picks the mode with the largest integral deficit up to the end of
that mode's minimum up time from now, and holds it that long; modes still inside their minimum down
time are not candidates.

Threshold rounding is SUR with hysteresis (switch only when a deficit gap exceeds a threshold)
that never makes a switch which would break a switch budget, a minimum up time or a run-time /
mode constraint (it gives up at a dead end); :func:`heuristic_incumbent` keeps the best feasible
plan over a grid of thresholds.
A good first incumbent lets :func:`solvers.rounding.cia._search.solve_bnb` prune from its first node.

All of it runs in one compiled call (:func:`_best_incumbent`), and it returns exactly the plan of the
plain loop "every heuristic, every threshold, keep a plan if ``is_feasible`` and strictly better":
plans are checked by :func:`solvers.rounding.cia._check.plan_feasible` (``is_feasible`` compiled), a
threshold rounding stops as soon as its error reaches the incumbent's (it could not replace it), and a
threshold is skipped when it lies below the smallest gap that made a switch at the last threshold
tried (it would make the same decisions, hence the same plan).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from ..sum_up import _TIE_RTOL, _sur_modes
from ._check import plan_error, plan_feasible
from ._problem import DWELL_RTOL, BinApprox

__all__ = ["dwell_time_sur", "heuristic_incumbent", "threshold_rounding"]


@njit(cache=True)
def threshold_rounding(a, d, smax, rmax, minup, prev, dwell_tol, theta, variant, out, extra):
    """Feasible SUR variant with hysteresis: switch only when a deficit gap exceeds ``theta``.

    variant 0: switch to the largest deficit g_j if g_j - g_cur > theta; variant 1: if g_j > theta
    or g_cur < -theta.  Switches that would break a budget, a dwell time or one of the run-time /
    mode constraints ``extra = (min down, max up, total max up, allowed, forbidden)`` are never
    made; a forced switch (run or total up time exhausted, mode forbidden) goes to the allowed
    mode of largest deficit.  Writes the modes to ``out``, returns eta (inf: dead end, no plan).
    """
    work = _threshold_work(a, d)
    return _threshold(d, smax, rmax, minup, prev, dwell_tol, theta, variant, out, extra, True, np.inf, work)


@njit(cache=True)
def _threshold_work(a, d):
    """Inputs and scratch of :func:`_threshold`: the increments ``a[i, k] d[k]`` as (N, M), then per
    mode the deficit, switch count, up time, off time, 'allowed' flag, and the span (1,)."""
    m, n = a.shape
    inc = np.empty((n, m))
    for k in range(n):
        for i in range(m):
            inc[k, i] = a[i, k] * d[k]
    return (
        inc,
        np.zeros(m),
        np.zeros(m, dtype=np.int64),
        np.zeros(m),
        np.zeros(m),
        np.ones(m, dtype=np.bool_),
        np.zeros(1),
    )


@njit(cache=True)
def _threshold(d, smax, rmax, minup, prev, dwell_tol, theta, variant, out, extra, use_extra, bound, work):
    """:func:`threshold_rounding` on the increments in ``work`` (:func:`_threshold_work`), giving up
    (inf) as soon as the error reaches ``bound``; without ``use_extra`` the run-time / mode
    constraints are known to be unset (every mode allowed, their state not kept).  Leaves in
    ``span[0]`` the smallest gap that made a switch (inf: none): every threshold in
    ``[theta, span[0])`` makes the same decisions, so it gives the same plan.  (The per-interval
    steps are written out: a call that takes arrays costs numba reference counting per interval.)"""
    mindown, maxup, totup, trans, forbid = extra
    inc, e, sw, e_up, off, ok, span = work  # e_up: time spent in each mode, off: since each was switched off
    n, m = inc.shape
    e[:], sw[:], e_up[:], off[:], ok[:], span[0] = 0.0, 0, 0.0, np.inf, True, np.inf
    tot, c, dwell, run, eta, tol = 0, prev, np.inf, 0.0, 0.0, dwell_tol
    for k in range(n):
        dk = d[k]
        for i in range(m):
            e[i] += inc[k, i]
            if use_extra:  # may mode i be active on interval k after c?  (run-time / mode constraints)
                good = not forbid[i, k] and e_up[i] + dk <= totup[i] + tol
                if i == c:
                    ok[i] = good and run + dk <= maxup[i] + tol
                else:
                    ok[i] = good and dk <= maxup[i] + tol and (c < 0 or (trans[c, i] and off[i] >= mindown[i] - tol))
        j = -1  # the mode on interval k: -1 if none is possible
        if c < 0 or dwell < minup[c] - tol:  # a free first choice, or held by its minimum up time
            if c >= 0:
                j = c if ok[c] else -1
            else:
                for i in range(m):
                    if ok[i] and (j < 0 or e[i] > e[j]):
                        j = i
        else:
            if tot < rmax and sw[c] < smax[c]:  # the allowed mode of largest deficit that may be switched to
                for i in range(m):
                    if i != c and ok[i] and sw[i] < smax[i] and (j < 0 or e[i] > e[j]):
                        j = i
            if ok[c] and j >= 0:
                # variant 1 switches if e[j] > theta or e[c] < -theta, i.e. if max(e[j], -e[c]) > theta
                gap = e[j] - e[c] if variant == 0 else max(e[j], -e[c])
                if gap > theta:
                    span[0] = min(span[0], gap)
                else:
                    j = c
            elif ok[c]:
                j = c
        if j < 0:
            return np.inf
        if c >= 0 and j != c:
            sw[c] += 1
            sw[j] += 1
            tot += 1
        if j != c:
            dwell = 0.0
            run = 0.0
        dwell += dk
        if use_extra:
            for i in range(m):
                off[i] += dk
            if c >= 0 and j != c:
                off[c] = dk
            run += dk
            off[j] = np.inf
            e_up[j] += dk
        c = j
        e[j] -= dk
        out[k] = j
        for i in range(m):
            eta = max(eta, abs(e[i]))
        if eta >= bound:
            return np.inf  # this plan cannot beat the bound
    return eta


@njit(cache=True)
def _window_end(d, k, seconds, tol):
    """The first interval index K > k with d[k:K] lasting at least ``seconds`` (N if the plan ends first)."""
    n, elapsed, j = d.size, 0.0, k
    while j < n and (j == k or elapsed < seconds - tol):
        elapsed += d[j]
        j += 1
    return j


@njit(cache=True)
def dwell_time_sur(a, d, minup, mindown, prev, tol, out):
    """Dwell-time SUR of relaxed controls ``a`` (M x N) on intervals ``d`` with minimum up / down times
    (M,) and the previous mode ``prev`` (-1: none); writes the modes to ``out``, returns eta. Only the
    dwell times are respected (the caller checks the other constraints)."""
    m, n = a.shape
    deficit_at = np.zeros((m, n + 1))  # integral of a up to each node
    for k in range(n):
        for i in range(m):
            deficit_at[i, k + 1] = deficit_at[i, k] + a[i, k] * d[k]
    used = np.zeros(m)  # integral of the plan so far
    off = np.full(m, np.inf)  # time since each mode was switched off
    c, k, eta = prev, 0, 0.0
    while k < n:
        j, best = c, -np.inf
        for i in range(m):
            if i != c and off[i] < mindown[i] - tol:
                continue
            end = _window_end(d, k, minup[i], tol) if i != c else k + 1
            score = deficit_at[i, end] - used[i]
            if score > best:
                j, best = i, score
        end = _window_end(d, k, minup[j], tol) if j != c else k + 1
        for q in range(k, end):
            out[q] = j
            used[j] += d[q]
            for i in range(m):
                if i != j:
                    off[i] += d[q]
                eta = max(eta, abs(deficit_at[i, q + 1] - used[i]))
        if c >= 0 and j != c:
            off[c] = 0.0
            for q in range(k, end):
                off[c] += d[q]
        off[j] = np.inf
        c, k = j, end
    return eta


@functools.lru_cache(maxsize=64)
def _unit_thetas(n: int) -> np.ndarray:
    """The threshold grid of N intervals in units of max(dt): 60 geometric steps from 1e-2 to N (0 is tried too)."""
    return np.geomspace(1e-2, n, 60)


@njit(cache=True)
def _best_incumbent(a, d, smax, rmax, minup, prev, tol, extra, kinds, unit_thetas, best):
    """Best of SUR (if feasible), dwell-time SUR and the threshold roundings (``kinds`` = (try the
    thresholds at all, try dwell-time SUR, run-time / mode constraints set)), each only if it passes
    :func:`~solvers.rounding.cia._check.plan_feasible`.  Writes the modes to ``best``; returns the plan's
    eta as its heuristic computed it (inf: no feasible plan)."""
    thresholds, dwell, use_extra = kinds
    work = _threshold_work(a, d)
    out = _sur_modes(work[0], np.cumsum(d), d, _TIE_RTOL)  # work[0]: the increments SUR takes
    best_eta = np.inf
    if plan_feasible(out, d, smax, rmax, minup, prev, extra, tol):
        best[:] = out
        best_eta = plan_error(a, d, out)
    if not thresholds:
        return best_eta
    if dwell:
        eta = dwell_time_sur(a, d, minup, extra[0], prev, tol, out)
        if eta < best_eta and plan_feasible(out, d, smax, rmax, minup, prev, extra, tol):
            best[:] = out
            best_eta = eta
    dmax = d.max()
    for variant in range(2):
        same_below = -np.inf  # thresholds below this repeat the last plan
        for t in range(unit_thetas.shape[0] + 1):
            theta = 0.0 if t == 0 else dmax * unit_thetas[t - 1]
            if theta < same_below:
                continue  # same decisions, same plan: it cannot improve on the incumbent
            eta = _threshold(d, smax, rmax, minup, prev, tol, theta, variant, out, extra, use_extra, best_eta, work)
            same_below = work[6][0]
            if eta < best_eta and plan_feasible(out, d, smax, rmax, minup, prev, extra, tol):
                best[:] = out
                best_eta = eta
    return best_eta


def heuristic_incumbent(problem: BinApprox) -> tuple[np.ndarray | None, float]:
    """Best of SUR (if feasible), dwell-time SUR (with dwell times) and threshold rounding over a
    grid of thresholds (with any constraint); every plan returned passes :meth:`BinApprox.is_feasible`
    (``(None, inf)`` if none does).  Runs in one compiled call."""
    a = np.ascontiguousarray(problem.w_rel, dtype=np.float64)
    d = np.ascontiguousarray(problem.dt, dtype=np.float64)
    return incumbent_of_arrays(problem, a, d, problem._arrays(), problem._extra_arrays())


def incumbent_of_arrays(
    problem: BinApprox,
    a: np.ndarray,
    d: np.ndarray,
    arrays: tuple[np.ndarray, int, np.ndarray, int],
    extra: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray | None, float]:
    """:func:`heuristic_incumbent` on the arrays the search already holds (contiguous float64 ``a``,
    ``d``, ``problem._arrays()``, ``problem._extra_arrays()``)."""
    smax, rmax, minup, prev = arrays
    limited = problem.max_switches is not None or problem.max_total_switches is not None
    use_extra = problem.has_extra_constraints
    kinds = (
        limited or problem.min_up_time is not None or use_extra,
        problem.min_up_time is not None or problem.min_down_time is not None,
        use_extra,
    )
    best = np.empty(d.shape[0], dtype=np.int64)
    tol = DWELL_RTOL * float(d.max())
    eta = _best_incumbent(a, d, smax, rmax, minup, prev, tol, extra, kinds, _unit_thetas(d.shape[0]), best)
    return (best, float(eta)) if eta < math.inf else (None, math.inf)
