"""Sum-Up Rounding (SUR) for SOS1-constrained relaxed controls.

Sum-Up Rounding (Sager, "Reformulations and algorithms for the optimization
of switching decisions in nonlinear optimal control", J. Process Control
2009; used as eq. (13) in Chen, Zhang, Huang, IEEE Access 2020) turns a
relaxed control ``w_rel`` of shape ``(M, N)`` -- ``M`` modes, ``N`` grid
intervals, each column in the probability simplex (SOS1 relaxed) -- into a
binary control ``w`` with exactly one active mode per interval.  On interval
``k`` it activates the mode whose accumulated *deficit*

    g_j = sum_{r<=k} w_rel[j, r] dt_r  -  sum_{r<k} w[j, r] dt_r

is largest (ties broken to the lowest mode index).  The quality measure is
the integral approximation error

    eta = max_k max_i | sum_{r<=k} (w_rel - w)[i, r] dt_r |,

which, since both controls are piecewise constant on the grid, equals the
supremum of the error over continuous time.

Bound fact (Kirches, Lenders, Manns, "Approximation properties and tight
bounds for constrained mixed-integer optimal control", Math. Program. 2020):
for SOS1 controls the tight bound of SUR is

    eta <= (sum_{i=2}^{M} 1/i) * dt_max,

attained by :func:`sur_adversarial_instance`.  The factor is 0, 1/2, 5/6 for
``M = 1, 2, 3`` and 13/12 > 1 for ``M = 4`` (growing like ``ln M``), so the
claim "eta <= dt" (Proposition 1 of Chen, Zhang, Huang 2020) holds for
``M <= 3`` but fails for ``M >= 4``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "sur",
    "sur_groups",
    "rounding_error",
    "sur_error_bound",
    "sur_adversarial_instance",
    "is_sos1",
]

_NEG_TOL = 1e-9
_SUM_TOL = 1e-6
# Relative tolerance (w.r.t. elapsed time t_k) under which two deficits count
# as tied.  Mathematically equal deficits reached through different float
# histories (e.g. 1/3 + 1/2 vs 1/2 + 1/3) differ by a few ulps; without this,
# plain np.argmax breaks such ties arbitrarily instead of to the lowest index.
_TIE_RTOL = 1e-12


def _check_w_rel(w_rel: np.ndarray, name: str = "w_rel") -> np.ndarray:
    """Validate a relaxed SOS1 control of shape (M, N); return it as float array."""
    a = np.asarray(w_rel, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"{name} must be 2-D with shape (M, N), got ndim={a.ndim}")
    m, n = a.shape
    if m < 1:
        raise ValueError(f"{name} must have at least one mode (M >= 1), got M={m}")
    if n < 1:
        raise ValueError(f"{name} must have at least one interval (N >= 1), got N={n}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must contain only finite values (no NaN/inf)")
    if np.any(a < -_NEG_TOL):
        raise ValueError(f"{name} must be nonnegative, min entry is {a.min():.3g}")
    col_err = np.abs(a.sum(axis=0) - 1.0)
    if np.any(col_err > _SUM_TOL):
        k = int(np.argmax(col_err))
        raise ValueError(f"{name} columns must sum to 1 (tol {_SUM_TOL:g}); column {k} sums to {a[:, k].sum():.9g}")
    return a


def _check_dt(dt: float | np.ndarray, n: int, name: str = "dt") -> np.ndarray:
    """Validate a scalar or (N,) positive grid-length argument; return shape (N,)."""
    d = np.asarray(dt, dtype=float)
    if d.ndim == 0:
        d = np.full(n, float(d))
    elif d.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got shape {d.shape}")
    if np.any(np.isnan(d)) or not np.all(np.isfinite(d)):
        raise ValueError(f"{name} must be finite (no NaN/inf)")
    if np.any(d <= 0.0):
        raise ValueError(f"{name} must be strictly positive, min entry is {d.min():.3g}")
    return d


def sur(w_rel: np.ndarray, dt: float | np.ndarray) -> np.ndarray:
    """Round a relaxed SOS1 control ``w_rel`` (M, N) to a binary one by Sum-Up Rounding.

    ``dt`` is a positive scalar or an (N,) array of interval lengths.  On each
    interval the mode with the largest accumulated deficit is chosen (lowest
    index on ties; deficits within ``1e-12 * t_k`` of the maximum, ``t_k`` the
    elapsed time, count as tied so float round-off cannot reorder exact
    ties).  Returns a float array of 0/1 with the shape of ``w_rel``.
    Runs in O(M N).
    """
    a = _check_w_rel(w_rel)
    m, n = a.shape
    d = _check_dt(dt, n)
    chosen = _sur_modes(np.ascontiguousarray((a * d).T), np.cumsum(d), d, _TIE_RTOL)
    w = np.zeros((m, n), dtype=float)
    w[chosen, np.arange(n)] = 1.0
    return w


@njit(cache=True)
def _sur_modes(increments: np.ndarray, elapsed: np.ndarray, dts: np.ndarray, tie_rtol: float) -> np.ndarray:
    """The mode SUR picks on each interval: ``increments[k, j] = w_rel[j, k] * dt_k``,
    ``elapsed[k] = t_k``. acc[j] = sum_{r<k} (w_rel - w)[j, r] dt_r; rows with identical history
    undergo identical float operations, so exact ties stay exact (compiled by numba: the same
    IEEE operations in the same order as the loop reads, ~100x faster than Python for MPC)."""
    n, m = increments.shape
    chosen = np.zeros(n, dtype=np.int64)
    acc = np.zeros(m)
    for k in range(n):
        best = -np.inf
        for i in range(m):
            acc[i] += increments[k, i]
            best = max(best, acc[i])
        threshold = best - tie_rtol * elapsed[k]  # first index within it: lowest index on ties
        j = 0
        while acc[j] < threshold:
            j += 1
        chosen[k] = j
        acc[j] -= dts[k]
    return chosen


def sur_groups(w_rel: np.ndarray, starts: np.ndarray, dt: float) -> tuple[np.ndarray, float]:
    """SUR of every SOS1 group of a relaxed plan at once: ``w_rel`` is (N, n_w), group g the
    columns ``starts[g]:starts[g+1]`` (the last to n_w). Each group is clipped to [0, 1] and
    normalised per interval, then rounded exactly as :func:`sur` rounds it, with ``dt`` one
    interval length; returns the binary plan (N, n_w) and the largest :func:`rounding_error`.

    The same numbers as one :func:`sur` and :func:`rounding_error` call per group, in one pass:
    an MPC step rounds every agent's group at every sample, where a NumPy call per step of the
    recipe costs more than SUR itself (groups of up to 7 modes: one compiled loop; wider groups
    are normalised by NumPy, whose sums of 8 or more terms are pairwise, not left to right).
    """
    a = np.asarray(w_rel, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"w_rel must be a finite (N, n_w) array, got shape {a.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and positive, got {dt!r}")
    bounds = np.append(np.asarray(starts, dtype=np.int64), a.shape[1])
    if bounds.size > 1 and np.diff(bounds).max() < _SEQUENTIAL_SUM_MAX:
        w = np.zeros(a.shape)
        code, eta = _sur_groups_fused(np.ascontiguousarray(a), bounds, float(dt), _TIE_RTOL, w)
    else:
        code, w, eta = _sur_groups_numpy(a, bounds, float(dt))
    if code == 1:
        raise ValueError(f"w_rel must be a finite (N, n_w) array, got shape {a.shape}")
    if code == 2:  # sur() refuses such a group (its columns must sum to 1)
        raise ValueError("w_rel: a group has no positive weight on some interval (SUR needs a simplex point)")
    return w, eta


_SEQUENTIAL_SUM_MAX = 8
"""NumPy sums fewer than this many terms left to right (more: pairwise); the compiled loop of
:func:`sur_groups` sums left to right, so it serves groups narrower than this, to the bit."""


def _sur_groups_numpy(a: np.ndarray, bounds: np.ndarray, dt: float) -> tuple[int, np.ndarray, float]:
    """:func:`sur_groups` with NumPy's normalisation (any group width); (error code, plan, eta)."""
    n, nw = a.shape
    if not np.all(np.isfinite(a)):
        return 1, a, 0.0
    rel = np.clip(a, 0.0, 1.0)
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        sums = rel[:, lo:hi].sum(axis=1, keepdims=True)
        rel[:, lo:hi] = rel[:, lo:hi] / np.where(sums > 0, sums, np.nan)
    if not np.all(np.isfinite(rel)):
        return 2, a, 0.0
    d = np.full(n, dt)
    chosen = _sur_group_modes(np.ascontiguousarray(rel * d[:, None]), bounds, np.cumsum(d), d, _TIE_RTOL)
    w = np.zeros((n, nw))
    w[np.arange(n)[:, None], chosen] = 1.0
    eta = float(np.max(np.abs(np.cumsum((rel - w) * d[:, None], axis=0)))) if w.size else 0.0
    return 0, w, eta


@njit(cache=True)
def _sur_groups_fused(a: np.ndarray, bounds: np.ndarray, dt: float, tie_rtol: float, w: np.ndarray):
    """:func:`_sur_groups_numpy` for groups of fewer than 8 modes in one loop, writing the plan
    into ``w`` (zeros): clip, normalise (left-to-right sums, as NumPy's), SUR with the ties of
    :func:`_sur_modes`, and the running rounding error, in NumPy's order of operations.
    Returns (0 ok, 1 not finite, 2 a group without weight on an interval; eta)."""
    n, nw = a.shape
    for k in range(n):
        for i in range(nw):
            if not np.isfinite(a[k, i]):
                return 1, 0.0
    acc, err, rel = np.zeros(nw), np.zeros(nw), np.zeros(nw)
    elapsed, eta = 0.0, 0.0
    for k in range(n):
        elapsed += dt
        for g in range(len(bounds) - 1):
            lo, hi = bounds[g], bounds[g + 1]
            total = 0.0
            for i in range(lo, hi):
                rel[i] = min(max(a[k, i], 0.0), 1.0)
                total = rel[i] if i == lo else total + rel[i]
            if not total > 0:
                return 2, 0.0
            best = -np.inf
            for i in range(lo, hi):
                rel[i] = rel[i] / total
                acc[i] += rel[i] * dt
                best = max(best, acc[i])
            threshold = best - tie_rtol * elapsed
            j = lo
            while acc[j] < threshold:
                j += 1
            w[k, j] = 1.0
            acc[j] -= dt
        for i in range(nw):
            err[i] += (rel[i] - w[k, i]) * dt
            eta = max(eta, abs(err[i]))
    return 0, eta


@njit(cache=True)
def _sur_group_modes(
    increments: np.ndarray, bounds: np.ndarray, elapsed: np.ndarray, dts: np.ndarray, tie_rtol: float
) -> np.ndarray:
    """:func:`_sur_modes` of each group (columns ``bounds[g]:bounds[g+1]`` of ``increments``, N x n_w):
    the chosen column per interval and group, (N, G), the same operations in the same order."""
    n, n_groups = increments.shape[0], len(bounds) - 1
    chosen = np.zeros((n, n_groups), dtype=np.int64)
    for g in range(n_groups):
        lo, hi = bounds[g], bounds[g + 1]
        acc = np.zeros(hi - lo)
        for k in range(n):
            best = -np.inf
            for i in range(hi - lo):
                acc[i] += increments[k, lo + i]
                best = max(best, acc[i])
            threshold = best - tie_rtol * elapsed[k]
            j = 0
            while acc[j] < threshold:
                j += 1
            chosen[k, g] = lo + j
            acc[j] -= dts[k]
    return chosen


def rounding_error(w_rel: np.ndarray, w: np.ndarray, dt: float | np.ndarray) -> float:
    """Integral approximation error ``max_{k,i} |sum_{r<=k} (w_rel - w)[i, r] dt_r|``."""
    a = np.asarray(w_rel, dtype=float)
    b = np.asarray(w, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"w_rel must be 2-D with shape (M, N), got ndim={a.ndim}")
    if b.shape != a.shape:
        raise ValueError(f"w must have the shape of w_rel {a.shape}, got {b.shape}")
    if a.size == 0:
        return 0.0
    d = _check_dt(dt, a.shape[1])
    return float(np.max(np.abs(np.cumsum((a - b) * d, axis=1))))


def sur_error_bound(M: int, dt_max: float) -> float:
    """Tight SUR bound for SOS1: ``(sum_{i=2}^{M} 1/i) * dt_max`` (0 for M = 1).

    Kirches, Lenders, Manns (Math. Program. 2020).  The factor is 1/2 (M=2),
    5/6 (M=3), 13/12 (M=4), ...: below ``dt`` for M <= 3 and above it for
    M >= 4, so Proposition 1 of Chen, Zhang, Huang (IEEE Access 2020),
    "error <= dt", holds for M <= 3 and fails for M >= 4.
    """
    if int(M) != M or M < 1:
        raise ValueError(f"M must be an integer >= 1, got {M!r}")
    if not np.isfinite(dt_max) or dt_max < 0:
        raise ValueError(f"dt_max must be finite and nonnegative, got {dt_max!r}")
    return float(sum(1.0 / i for i in range(2, int(M) + 1)) * dt_max)


def sur_adversarial_instance(M: int, dt: float = 1.0) -> np.ndarray:
    """Relaxed control (M, M) on which SUR's error equals :func:`sur_error_bound`.

    Column ``c`` puts weight ``1/(M-c)`` on modes ``c..M-1`` and 0 on modes
    ``< c``.  All not-yet-chosen modes carry bitwise identical deficits, so
    SUR picks mode ``c`` on interval ``c`` by the lowest-index tie break;
    after ``M-1`` intervals mode ``M-1`` has accumulated
    ``(1/M + 1/(M-1) + ... + 1/2) * dt`` without being chosen.
    ``dt`` only documents the intended (uniform) grid; the instance itself
    does not depend on it.
    """
    if int(M) != M or M < 1:
        raise ValueError(f"M must be an integer >= 1, got {M!r}")
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be finite and strictly positive, got {dt!r}")
    M = int(M)
    inst = np.zeros((M, M), dtype=float)
    for c in range(M):
        inst[c:, c] = 1.0 / (M - c)
    return inst


def is_sos1(w: np.ndarray, atol: float = 1e-9) -> bool:
    """True iff ``w`` is 2-D, every entry is 0 or 1 (within ``atol``) and every column sums to 1."""
    b = np.asarray(w, dtype=float)
    if b.ndim != 2 or b.shape[0] < 1 or not np.all(np.isfinite(b)):
        return False
    binary = np.all((np.abs(b) <= atol) | (np.abs(b - 1.0) <= atol))
    return bool(binary and np.all(np.abs(b.sum(axis=0) - 1.0) <= atol))
