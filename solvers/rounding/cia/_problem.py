"""The CIA problem (:class:`BinApprox`: relaxed control, grid and combinatorial constraints), its
result (:class:`CiaResult`) and switch counting, shared by the branch-and-bound (:mod:`solvers.rounding.cia._search`)
and the MILP (:mod:`solvers.rounding.cia._milp`). Definitions: :mod:`solvers.cia`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from formulations.problem import mode_changes

from ..sum_up import _NEG_TOL, _SUM_TOL, _check_dt, _check_w_rel, is_sos1, rounding_error

_UNLIMITED = 1 << 40  # "no switch limit" inside the compiled search (no overflow: counts <= N)
DWELL_RTOL = 1e-9  # dwell-time tolerance, relative to max(dt)

# ---------------------------------------------------------------------------
# problem description
# ---------------------------------------------------------------------------


def _is_int(x: object) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


@njit(cache=True)
def _simplex_columns(a, neg_tol, sum_tol):
    """True if every entry is finite and >= -neg_tol and every column sums to 1 within sum_tol
    (one pass; the checks of ``sum_up._check_w_rel``, which names the first failure)."""
    m, n = a.shape
    for k in range(n):
        total = 0.0
        for i in range(m):
            x = a[i, k]
            if not np.isfinite(x) or x < -neg_tol:
                return False
            total += x
        if abs(total - 1.0) > sum_tol:
            return False
    return True


def _relaxed_control(w_rel: np.ndarray) -> np.ndarray:
    """A validated float64 C-contiguous copy of ``w_rel`` (``ValueError`` as from ``_check_w_rel``)."""
    a = np.array(w_rel, dtype=np.float64)
    if a.ndim == 2 and a.size > 0 and _simplex_columns(a, _NEG_TOL, _SUM_TOL):
        return a
    return np.ascontiguousarray(_check_w_rel(a))  # raises the precise error (or accepts a rounding tie)


def _grid(dt: float | np.ndarray, n: int) -> np.ndarray:
    """Interval lengths of shape (N,) (``ValueError`` as from ``_check_dt``); a positive scalar is fast."""
    if isinstance(dt, (float, int)) and not isinstance(dt, bool) and math.isfinite(dt) and dt > 0:
        return np.full(n, float(dt))
    return np.ascontiguousarray(_check_dt(dt, n))


class BinApprox:
    """A CIA instance: relaxed control ``w_rel`` (M, N), interval lengths ``dt`` and constraints.

    Setters validate their argument (``ValueError`` naming it) and return ``self`` so that calls
    can be chained.  See the module docstring for the exact switch and dwell-time conventions.
    """

    def __init__(self, w_rel: np.ndarray, dt: float | np.ndarray) -> None:
        self.w_rel = _relaxed_control(w_rel)
        self.n_modes, self.n_intervals = self.w_rel.shape
        self.dt = _grid(dt, self.n_intervals)
        self.max_switches: np.ndarray | None = None  # (M,) int64 or None
        self.max_total_switches: int | None = None
        self.min_up_time: np.ndarray | None = None  # (M,) float or None
        self.previous_mode: int | None = None
        self.min_down_time: np.ndarray | None = None  # (M,) float or None
        self.max_up_time: np.ndarray | None = None  # (M,) float (inf: no limit) or None
        self.total_max_up_time: np.ndarray | None = None  # (M,) float (inf: no limit) or None
        self.allowed_transitions: np.ndarray | None = None  # (M, M) bool, diagonal True, or None
        self.forbidden_modes: np.ndarray | None = None  # (M, N) bool or None

    def set_max_switches(self, n: int | Sequence[int] | None) -> BinApprox:
        """Bound ``sigma_i`` (switches ON or OFF of mode ``i``) by ``n`` (scalar: same for all modes)."""
        if n is None:
            self.max_switches = None
            return self
        vals: list[Any] | None
        if _is_int(n):
            vals = [n] * self.n_modes
        else:
            try:
                vals = list(n)  # type: ignore[arg-type]
            except TypeError:
                vals = None
        if vals is None or len(vals) != self.n_modes or not all(_is_int(v) for v in vals):
            raise ValueError(f"max_switches must be an integer or a sequence of {self.n_modes} integers, got {n!r}")
        if any(v < 0 for v in vals):
            raise ValueError(f"max_switches must be nonnegative, got {n!r}")
        self.max_switches = np.array([int(v) for v in vals], dtype=np.int64)
        return self

    def set_max_total_switches(self, n: int | None) -> BinApprox:
        """Bound the number of mode changes (the project's ``switches``) by ``n``."""
        if n is None:
            self.max_total_switches = None
            return self
        if not _is_int(n) or n < 0:
            raise ValueError(f"max_total_switches must be an integer >= 0, got {n!r}")
        self.max_total_switches = int(n)
        return self

    def _times(self, name: str, seconds: object, allow_inf: bool) -> np.ndarray:
        """Validate a duration (scalar or one per mode, >= 0; ``inf`` only if ``allow_inf``)."""
        try:
            arr = None if isinstance(seconds, (bool, np.bool_)) else np.asarray(seconds, dtype=float)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.ndim > 1 or (arr.ndim == 1 and arr.shape != (self.n_modes,)):
            raise ValueError(f"{name} must be a number or a sequence of {self.n_modes} numbers, got {seconds!r}")
        bad = np.isnan(arr) | (arr < 0) | (np.isinf(arr) if not allow_inf else False)
        if np.any(bad):
            what = "nonnegative (inf: no limit)" if allow_inf else "finite and nonnegative"
            raise ValueError(f"{name} must be {what}, got {seconds!r}")
        return np.broadcast_to(arr, (self.n_modes,)).astype(float).copy()

    def _mask(self, name: str, value: object, shape: tuple[int, int]) -> np.ndarray:
        """Validate a boolean (or 0/1) array of the given shape."""
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != shape or not (arr.dtype == bool or np.issubdtype(arr.dtype, np.number)):
            raise ValueError(f"{name} must be a boolean array of shape {shape}, got {value!r}")
        if arr.dtype != bool and not np.all((arr == 0) | (arr == 1)):
            raise ValueError(f"{name} must hold booleans (or 0/1), got {value!r}")
        return arr.astype(bool).copy()

    def set_min_up_time(self, seconds: float | Sequence[float] | None) -> BinApprox:
        """Minimum up time (dwell time, in the unit of ``dt``) of every mode, scalar or one per mode."""
        self.min_up_time = None if seconds is None else self._times("min_up_time", seconds, allow_inf=False)
        return self

    def set_min_down_time(self, seconds: float | Sequence[float] | None) -> BinApprox:
        """Minimum down time (unit of ``dt``): a mode switched off stays off this long (scalar or per mode)."""
        self.min_down_time = None if seconds is None else self._times("min_down_time", seconds, allow_inf=False)
        return self

    def set_max_up_time(self, seconds: float | Sequence[float] | None) -> BinApprox:
        """Maximum length of every run of a mode (scalar or per mode; ``inf``: no limit)."""
        self.max_up_time = None if seconds is None else self._times("max_up_time", seconds, allow_inf=True)
        return self

    def set_total_max_up_time(self, seconds: float | Sequence[float] | None) -> BinApprox:
        """Maximum total time in a mode over the horizon (scalar or per mode; ``inf``: no limit)."""
        if seconds is None:
            self.total_max_up_time = None
        else:
            self.total_max_up_time = self._times("total_max_up_time", seconds, allow_inf=True)
        return self

    def set_allowed_transitions(self, allowed: np.ndarray | None) -> BinApprox:
        """(M, M) booleans: a change from mode i to j != i is allowed iff ``allowed[i, j]`` (diagonal ignored)."""
        if allowed is None:
            self.allowed_transitions = None
            return self
        arr = self._mask("allowed_transitions", allowed, (self.n_modes, self.n_modes))
        np.fill_diagonal(arr, True)
        self.allowed_transitions = arr
        return self

    def set_forbidden_modes(self, forbidden: np.ndarray | None) -> BinApprox:
        """(M, N) booleans: ``True`` = mode i may not be active on interval k (pycombina's
        ``b_valid`` mask inverted)."""
        if forbidden is None:
            self.forbidden_modes = None
            return self
        self.forbidden_modes = self._mask("forbidden_modes", forbidden, (self.n_modes, self.n_intervals))
        return self

    def set_previous_mode(self, index: int | None) -> BinApprox:
        """Mode active before the horizon (``None``: unknown, the choice at ``t = 0`` is free)."""
        if index is not None and (not _is_int(index) or not 0 <= index < self.n_modes):
            raise ValueError(
                f"previous mode (w_prev) must be None or an integer in 0..{self.n_modes - 1}, got {index!r}"
            )
        self.previous_mode = None if index is None else int(index)
        return self

    # -- helpers shared by both solvers and usable by callers
    def _arrays(self) -> tuple[np.ndarray, int, np.ndarray, int]:
        """(smax (M,), rmax, dwell L (M,), prev) with 'unlimited'/'none' encoded for the compiled code."""
        m = self.n_modes
        smax = self.max_switches if self.max_switches is not None else np.full(m, _UNLIMITED, dtype=np.int64)
        rmax = self.max_total_switches if self.max_total_switches is not None else _UNLIMITED
        dwell = self.min_up_time if self.min_up_time is not None else np.zeros(m)
        prev = -1 if self.previous_mode is None else self.previous_mode
        return np.ascontiguousarray(smax, dtype=np.int64), int(rmax), np.ascontiguousarray(dwell, dtype=float), prev

    @property
    def has_extra_constraints(self) -> bool:
        """True if any of min down / max up / total max up times, transitions or forbidden modes is set."""
        return any(
            x is not None
            for x in (
                self.min_down_time,
                self.max_up_time,
                self.total_max_up_time,
                self.allowed_transitions,
                self.forbidden_modes,
            )
        )

    def _extra_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(min down D (M,), max up U (M,), total max up T (M,), allowed (M, M), forbidden (M, N)),
        unset ones as 0 / inf / inf / all True / all False, contiguous for the compiled code."""
        m, n = self.n_modes, self.n_intervals
        down = self.min_down_time if self.min_down_time is not None else np.zeros(m)
        up = self.max_up_time if self.max_up_time is not None else np.full(m, np.inf)
        tot = self.total_max_up_time if self.total_max_up_time is not None else np.full(m, np.inf)
        allowed = self.allowed_transitions if self.allowed_transitions is not None else np.ones((m, m), dtype=bool)
        forbid = self.forbidden_modes if self.forbidden_modes is not None else np.zeros((m, n), dtype=bool)
        c = np.ascontiguousarray
        return c(down, dtype=float), c(up, dtype=float), c(tot, dtype=float), c(allowed), c(forbid)

    def is_feasible(self, w: np.ndarray) -> bool:
        """True iff ``w`` is binary SOS1 of shape (M, N) and satisfies every constraint set."""
        b = np.asarray(w, dtype=float)
        if b.shape != self.w_rel.shape or not is_sos1(b):
            return False
        modes = np.argmax(b, axis=0)
        per_mode, total = count_switches(b, self.previous_mode)
        if self.max_switches is not None and np.any(per_mode > self.max_switches):
            return False
        if self.max_total_switches is not None and total > self.max_total_switches:
            return False
        return self._runs_feasible(modes) and self._extra_feasible(modes)

    def _runs(self, modes: np.ndarray) -> list[tuple[int, int, int]]:
        """Maximal blocks ``(s, e, mode)`` of consecutive intervals in one mode."""
        out, s, n = [], 0, self.n_intervals
        while s < n:
            e = s
            while e + 1 < n and modes[e + 1] == modes[s]:
                e += 1
            out.append((s, e, int(modes[s])))
            s = e + 1
        return out

    def _runs_feasible(self, modes: np.ndarray) -> bool:
        """Minimum up, minimum down and maximum up times (block by block)."""
        tol = DWELL_RTOL * float(self.dt.max())
        n, prev = self.n_intervals, self.previous_mode
        runs = self._runs(modes)
        off_since: dict[int, int] = {}  # mode -> interval at which it was last switched off
        if prev is not None and modes[0] != prev:
            off_since[prev] = 0
        for s, e, i in runs:
            length = float(self.dt[s : e + 1].sum())
            switched_on = s > 0 or prev is None or prev != i
            if self.min_up_time is not None and switched_on and e < n - 1 and length < self.min_up_time[i] - tol:
                return False
            if self.max_up_time is not None and length > self.max_up_time[i] + tol:
                return False
            if self.min_down_time is not None and i in off_since:
                if float(self.dt[off_since[i] : s].sum()) < self.min_down_time[i] - tol:
                    return False
            off_since[i] = e + 1
        return True

    def _extra_feasible(self, modes: np.ndarray) -> bool:
        """Total maximum up times, allowed transitions and forbidden modes."""
        tol = DWELL_RTOL * float(self.dt.max())
        k = np.arange(self.n_intervals)
        if self.total_max_up_time is not None:
            used = np.bincount(modes, weights=self.dt, minlength=self.n_modes)
            if np.any(used > self.total_max_up_time + tol):
                return False
        if self.forbidden_modes is not None and np.any(self.forbidden_modes[modes, k]):
            return False
        if self.allowed_transitions is not None:
            seq = modes if self.previous_mode is None else np.concatenate([[self.previous_mode], modes])
            if not np.all(self.allowed_transitions[seq[:-1], seq[1:]]):  # diagonal is True
                return False
        return True


def count_switches(w: np.ndarray, w_prev: int | None = None) -> tuple[np.ndarray, int]:
    """Switch counts of a binary SOS1 ``w`` (M, N): ``(sigma (M,) per mode, total mode changes)``.

    ``sigma_i = sum_k |w[i,k] - w[i,k-1]|`` and total = number of ``k`` with a mode change, for
    ``k = 1..N-1`` and also ``k = 0`` against ``w_prev`` when it is given.
    """
    b = np.asarray(w, dtype=float)
    total = int(mode_changes(np.argmax(b, axis=0), w_prev)) if b.shape[1] else 0
    if w_prev is not None:
        first = np.zeros((b.shape[0], 1))
        first[w_prev, 0] = 1.0
        b = np.hstack([first, b])
    per_mode = np.rint(np.abs(np.diff(b, axis=1)).sum(axis=1)).astype(np.int64)
    return per_mode, total


@dataclass
class CiaResult:
    """Outcome of a CIA solve.

    ``w``: (M, N) float 0/1 (all NaN if no feasible ``w`` is known); ``eta``: its error,
    re-evaluated with :func:`solvers.rounding.rounding_error` (``inf`` without ``w``);
    ``status``: ``'ok'`` (optimal), ``'limit'`` (node/time limit hit before optimality was
    proven), ``'infeasible'``; ``nodes``: search nodes; ``solve_s``: wall time of the search;
    ``lower_bound``: proven lower bound on the optimal eta; ``method``: ``'bnb'`` or ``'milp'``;
    ``anytime``: ``(t_s, incumbent eta, lower bound)`` over the search where the method records it
    (the branch-and-bound; inf: no incumbent yet).
    """

    w: np.ndarray
    eta: float
    status: str
    nodes: int
    solve_s: float
    lower_bound: float
    method: str
    anytime: tuple[tuple[float, float, float], ...] = ()


def modes_to_w(modes: np.ndarray, m: int) -> np.ndarray:
    w = np.zeros((m, modes.size))
    w[modes, np.arange(modes.size)] = 1.0
    return w


def make_result(
    problem: BinApprox,
    w: np.ndarray | None,
    status: str,
    nodes: int,
    solve_s: float,
    lower_bound: float,
    method: str,
    trace: list[tuple[float, float, float]] | None = None,
    eta: float | None = None,
) -> CiaResult:
    """The result of a solve.  ``eta``: ``rounding_error`` of ``w`` if the caller has it (else computed);
    with ``trace`` the result's ``anytime`` is the trace plus ``(solve_s, eta, lower bound)``."""
    if w is None:
        w_out = np.full(problem.w_rel.shape, np.nan)
        eta = math.inf
    else:
        w_out = w
        eta = float(rounding_error(problem.w_rel, w, problem.dt) if eta is None else eta)
    if status == "ok":
        lower_bound = eta
    lower_bound = float(min(lower_bound, eta))
    anytime = () if trace is None else (*trace, (float(solve_s), eta, lower_bound))
    return CiaResult(
        w=w_out,
        eta=eta,
        status=status,
        nodes=int(nodes),
        solve_s=float(solve_s),
        lower_bound=lower_bound,
        method=method,
        anytime=anytime,
    )


def check_limits(max_nodes: int | None, time_limit_s: float | None) -> None:
    if max_nodes is not None and (not _is_int(max_nodes) or max_nodes < 1):
        raise ValueError(f"max_nodes must be None or an integer >= 1, got {max_nodes!r}")
    if time_limit_s is not None and (
        isinstance(time_limit_s, bool)
        or not isinstance(time_limit_s, (int, float))
        or not math.isfinite(time_limit_s)
        or time_limit_s <= 0
    ):
        raise ValueError(f"time_limit_s must be None or a finite number > 0, got {time_limit_s!r}")
