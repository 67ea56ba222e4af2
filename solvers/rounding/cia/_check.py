"""Compiled checks of a CIA plan (a mode per interval): its feasibility and its rounding error.

:func:`plan_feasible` is :meth:`solvers.rounding.cia._problem.BinApprox.is_feasible` for a plan of
mode indices, written for numba so that the incumbent heuristics can test their plans without a
round trip through Python.  It follows ``is_feasible`` step by step, including how it sums
durations (:func:`np_sum` is NumPy's pairwise summation, so block lengths agree to the bit), and
takes the constraints in the encoding of ``BinApprox._arrays`` / ``_extra_arrays``, where an unset
constraint never binds (no switch limit, zero dwell and down times, infinite up times, every
transition allowed, no mode forbidden).  :func:`plan_error` is
:func:`solvers.rounding.rounding_error` of the plan, with the same floating-point operations.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_PAIRWISE_BLOCK = 128  # NumPy's PW_BLOCKSIZE


@njit(cache=True)
def _block_sum(x, lo, n):
    """Sum of x[lo:lo+n], n <= 128, in the order of NumPy's pairwise summation (8 running sums)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += x[i]
        return res
    r0, r1, r2, r3 = x[lo], x[lo + 1], x[lo + 2], x[lo + 3]
    r4, r5, r6, r7 = x[lo + 4], x[lo + 5], x[lo + 6], x[lo + 7]
    i = 8
    while i < n - n % 8:
        r0 += x[lo + i]
        r1 += x[lo + i + 1]
        r2 += x[lo + i + 2]
        r3 += x[lo + i + 3]
        r4 += x[lo + i + 4]
        r5 += x[lo + i + 5]
        r6 += x[lo + i + 6]
        r7 += x[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += x[lo + i]
        i += 1
    return res


@njit(cache=True)
def _split(n):
    """Length of the first half in NumPy's pairwise split of n > 128 items (a multiple of 8)."""
    n2 = n // 2
    return n2 - n2 % 8


@njit(cache=True)
def _pairwise(x, lo, n):
    """NumPy's recursive pairwise sum of x[lo:lo+n] as a loop over an explicit stack (numba's cache
    does not keep recursive functions): halves until blocks of at most 128 items, then adds up."""
    if n <= _PAIRWISE_BLOCK:
        return _block_sum(x, lo, n)
    start = np.empty(64, dtype=np.int64)  # the frames: x[start:start+size], split once the left half is known
    size = np.empty(64, dtype=np.int64)
    left = np.empty(64)  # the left half's sum, once known
    has_left = np.zeros(64, dtype=np.bool_)
    top, start[0], size[0] = 0, lo, n
    val, done = 0.0, False  # done: val is the sum of the frame just popped
    while True:
        if done:
            if top < 0:
                return val
            if not has_left[top]:  # the left half is finished: now the right half
                left[top], has_left[top] = val, True
                h = _split(size[top])
                start[top + 1], size[top + 1], has_left[top + 1] = start[top] + h, size[top] - h, False
                top, done = top + 1, False
            else:
                val = left[top] + val
                top -= 1
            continue
        if size[top] <= _PAIRWISE_BLOCK:
            val, done = _block_sum(x, start[top], size[top]), True
            top -= 1
            continue
        start[top + 1], size[top + 1], has_left[top + 1] = start[top], _split(size[top]), False
        top += 1


@njit(cache=True)
def np_sum(x, lo, hi):
    """``float(x[lo:hi].sum())`` for a contiguous float64 array, bit for bit."""
    return _pairwise(x, lo, hi - lo) if hi > lo else 0.0


@njit(cache=True)
def _switches_ok(modes, smax, rmax, prev):
    """Per-mode switch counts within ``smax`` and mode changes within ``rmax`` (``count_switches``)."""
    m = smax.shape[0]
    sw = np.zeros(m, dtype=np.int64)
    tot = 0
    c = prev
    for k in range(modes.shape[0]):
        j = modes[k]
        if j < 0 or j >= m:
            return False
        if c >= 0 and j != c:
            sw[c] += 1
            sw[j] += 1
            tot += 1
        c = j
    for i in range(m):
        if sw[i] > smax[i]:
            return False
    return tot <= rmax


@njit(cache=True)
def _runs_ok(modes, d, minup, mindown, maxup, prev, tol):
    """Minimum up, minimum down and maximum up times, block by block (``BinApprox._runs_feasible``)."""
    n = modes.shape[0]
    off_since = np.full(minup.shape[0], -1, dtype=np.int64)  # interval at which a mode was last switched off
    if prev >= 0 and n > 0 and modes[0] != prev:
        off_since[prev] = 0
    s = 0
    while s < n:
        i = modes[s]
        e = s
        while e + 1 < n and modes[e + 1] == i:
            e += 1
        length = np_sum(d, s, e + 1)
        switched_on = s > 0 or prev < 0 or prev != i
        if switched_on and e < n - 1 and length < minup[i] - tol:
            return False
        if length > maxup[i] + tol:
            return False
        if off_since[i] >= 0 and np_sum(d, off_since[i], s) < mindown[i] - tol:
            return False
        off_since[i] = e + 1
        s = e + 1
    return True


@njit(cache=True)
def _extra_ok(modes, d, totup, trans, forbid, prev, tol):
    """Total maximum up times, allowed transitions and forbidden modes (``BinApprox._extra_feasible``)."""
    used = np.zeros(totup.shape[0])
    c = prev
    for k in range(modes.shape[0]):
        j = modes[k]
        used[j] += d[k]
        if forbid[j, k] or (c >= 0 and not trans[c, j]):
            return False
        c = j
    for i in range(totup.shape[0]):
        if used[i] > totup[i] + tol:
            return False
    return True


@njit(cache=True)
def plan_feasible(modes, d, smax, rmax, minup, prev, extra, tol):
    """True iff the plan ``modes`` (N,) satisfies every constraint; ``extra`` = (min down, max up,
    total max up, allowed, forbidden) as in ``BinApprox._extra_arrays``, ``tol`` the dwell tolerance."""
    mindown, maxup, totup, trans, forbid = extra
    if not _switches_ok(modes, smax, rmax, prev):
        return False
    return _runs_ok(modes, d, minup, mindown, maxup, prev, tol) and _extra_ok(modes, d, totup, trans, forbid, prev, tol)


@njit(cache=True)
def plan_error(a, d, modes):
    """``rounding_error(a, modes_to_w(modes), d)``: max over modes and nodes of the accumulated deficit."""
    m, n = a.shape
    eta = 0.0
    for i in range(m):
        acc = 0.0
        for k in range(n):
            acc += (a[i, k] - (1.0 if modes[k] == i else 0.0)) * d[k]
            if abs(acc) > eta:
                eta = abs(acc)
    return eta
