"""Combinatorial Integral Approximation (CIA) for SOS1-constrained relaxed controls.

CIA (Sager, Jung, Kirches, "Combinatorial integral approximation", Math. Meth. Oper. Res.
73, 2011; M. Jung, PhD thesis, Heidelberg 2013; the ``BinApprox``/``CombinaBnB`` design of
pycombina, Buerger, Zeile, Altmann-Dieses, Sager, Diehl, IFAC 2020) is the exact,
optimisation-based counterpart of Sum-Up Rounding (:mod:`solvers.rounding`).  Given a relaxed
control ``w_rel`` of shape ``(M, N)`` (every column in the probability simplex) and interval
lengths ``dt`` it finds a binary SOS1 control ``w`` (exactly one 1 per column) minimising the
integral approximation error

    eta(w) = max_{i, k} | sum_{j<=k} (w_rel[i, j] - w[i, j]) dt_j |

(the same quantity as :func:`solvers.rounding.rounding_error`), subject to optional
combinatorial constraints.  Without constraints SUR is feasible, so the CIA optimum is never
worse than SUR; with switch limits SUR is usually infeasible and CIA is the method of choice.

Conventions (exact definitions used by both solvers and by the tests)
---------------------------------------------------------------------
Write ``w[:, -1]`` for the unit vector of the previous mode ``w_prev`` when one is set
(:meth:`BinApprox.set_previous_mode`); without ``w_prev`` there is no column ``-1``.

* **Switches of mode i** (bounded by :meth:`BinApprox.set_max_switches`, pycombina's
  ``n_max_switches``): ``sigma_i = sum_k |w[i, k] - w[i, k-1]|`` over ``k = 1..N-1``, and also
  ``k = 0`` if ``w_prev`` is set, i.e. every time mode ``i`` is switched ON *or* OFF counts
  once.  One mode change therefore counts for two modes (the one switched off and the one
  switched on).  Without ``w_prev`` the initial choice at ``t = 0`` is free.
* **Total switches** (bounded by :meth:`BinApprox.set_max_total_switches`; this is what the
  rest of the project calls ``switches``): the number of ``k`` (same range as above) with
  ``w[:, k] != w[:, k-1]``.  For SOS1 controls it equals ``sum_i sigma_i / 2``.
* **Minimum up time (dwell time)** ``L_i`` (:meth:`BinApprox.set_min_up_time`): every maximal
  block ``s..e`` of consecutive intervals in mode ``i`` that *starts with a switch-on* must
  last ``sum_{j=s}^{e} dt_j >= L_i - 1e-9 * max(dt)``, unless it is cut by the end of the
  horizon (``e = N-1``).  A block starts with a switch-on at ``s >= 1`` if ``w[i, s-1] = 0``;
  the block at ``s = 0`` starts with a switch-on if no ``w_prev`` is set (the first block is
  treated as switched on at ``t = 0``) or if ``w_prev != i``.  A block at ``s = 0`` that
  continues ``w_prev`` has an unknown past, so its dwell time is considered satisfied.
* **Minimum down time** ``D_i`` (:meth:`BinApprox.set_min_down_time`): mode ``i`` is *switched
  off at s* if ``w[i, s-1] = 1`` and ``w[i, s] = 0`` (at ``s = 0`` only ``i = w_prev``: its run
  ended at ``t = 0``); then its next block, if it starts at ``s' > s``, needs
  ``sum_{j=s}^{s'-1} dt_j >= D_i - 1e-9 * max(dt)``.  If the horizon ends first, nothing is required.
* **Maximum up time** ``U_i`` (:meth:`BinApprox.set_max_up_time`, ``inf``: no limit): every
  maximal block ``s..e`` in mode ``i``, the first and the last included, has
  ``sum_{j=s}^{e} dt_j <= U_i + 1e-9 * max(dt)``; a block continuing ``w_prev`` counts from
  ``t = 0`` (its unknown past is not counted).
* **Total maximum up time** ``T_i`` (:meth:`BinApprox.set_total_max_up_time`, ``inf``: no
  limit): ``sum_k dt_k w[i, k] <= T_i + 1e-9 * max(dt)``.
* **Allowed transitions** ``A`` (:meth:`BinApprox.set_allowed_transitions`, ``(M, M)`` booleans,
  diagonal ignored): a mode change ``w[:, k-1] = e_i -> w[:, k] = e_j`` (``i != j``) needs
  ``A[i, j]``, for ``k = 1..N-1`` and also ``k = 0`` against ``w_prev`` when it is set.
* **Forbidden modes** ``F`` (:meth:`BinApprox.set_forbidden_modes`, ``(M, N)`` booleans):
  ``w[i, k] = 0`` wherever ``F[i, k]``.  This is pycombina's ``b_valid`` mask inverted
  (``F = ~b_valid``): ``True`` here means *not* allowed.

Without the last five constraints the problem is never infeasible: the constant sequence
``w_prev`` (or, without it, mode 0) has no switch and its only block is cut by the horizon.
With them it can be (e.g. every mode forbidden on one interval, or maximum up times that cannot
cover the horizon); then both solvers return ``status == 'infeasible'``, an all-NaN ``w`` and
``eta = inf``.

Solvers
-------
The problem type and its result are in :mod:`solvers.rounding.cia._problem`, the rounding search
(a branch-and-bound over roundings, ``method=bnb``) in :mod:`solvers.rounding.cia._search` (its
incumbents in :mod:`solvers.rounding.cia._incumbent`, its dominance table in
:mod:`solvers.rounding.cia._memo`, the compiled plan checks in :mod:`solvers.rounding.cia._check`),
the MILP in :mod:`solvers.rounding.cia._milp`, an exact reachability DP over rounding states for uniform
grids in :mod:`solvers.rounding.cia._dp` (not yet used by the solvers), seeded instance families that are
hard for the search in :mod:`solvers.rounding.cia._families`; this module is their front door.
:func:`solve_bnb` (not the registered solver ``bnb``, which branches over the modes of the relaxed
NLP: :mod:`solvers.backends.bnb`) is a dedicated depth-first branch-and-bound over the intervals
(node at depth ``k`` = modes fixed on ``0..k-1``; children = mode on interval ``k``, largest SUR
deficit first), compiled with numba and driven through an explicit per-level stack.  It prunes with

1. the accumulated error of the prefix (a lower bound of every completion);
2. a switch-budget look-ahead (only with switch limits): per mode, the fewest ON/OFF segments
   that can cover the rest of the horizon without leaving ``[-eta, eta]`` must fit into the
   remaining switch budget (proof in the comment above :func:`solvers.rounding.cia._search._lookahead_ok`);
3. dominance: two nodes at the same depth with the same current mode and the same deficit
   vector have the same futures, so the one with the smaller prefix error, fewer switches used
   and more dwell time served makes the other redundant (proof above
   :func:`solvers.rounding.cia._memo.memo_check_insert`; the table of explored nodes starts small
   and grows with the search).  With the run-time constraints the
   dominating node must also have a run of the current mode no longer, no more up time in any
   mode and no less down time served (capped at ``D_i``) in any mode.
   On a uniform grid the deficits only depend on how many intervals each mode got, so for
   fixed ``M`` only polynomially many distinct states remain of the ``M^N`` paths.

Children that break a minimum down, maximum up or total maximum up time, a transition or a
forbidden mode are never generated (:mod:`solvers.rounding.cia._filters`), so every leaf is feasible;
the bounds stay valid because these constraints only shrink the feasible set.  Without them
the search only tests one flag per node (``_Limits.extra``).

The initial incumbent is the best of SUR (when it satisfies the constraints), dwell-time SUR (with
dwell times) and a family of constraint-respecting threshold roundings
(:func:`~solvers.rounding.cia._incumbent.threshold_rounding`), only plans passing
:meth:`BinApprox.is_feasible` (without any, the search starts without an incumbent; it is exact
either way); all of them run in one compiled call.  Ties within ``1e-12 * sum(dt)`` are not explored, so the
result is optimal up to ~1e-11 of the horizon.
:func:`solve_milp` solves the textbook MILP with HiGHS; both return the same optimum.

Complexity: CIA with switch limits is NP-hard in general (Jung's thesis); the tree has up to
``M^N`` leaves, and the bounds only make typical instances tractable (M = 3, N = 80, five
switches per mode: tens of milliseconds, about 1e4..1e5 nodes).  A node costs ``O(M log N)``
plus one hash probe; the look-ahead tables are rebuilt in ``O(M N)`` per new incumbent.  On
non-uniform grids the dominance test rarely fires, and unconstrained instances with ``M >= 4``,
``N >= 100`` can need 1e8 nodes (seconds).  The MILP has ``M N`` binaries and ``O(M N^2)``
nonzeros; its LP relaxation is ``eta = 0`` (take ``w = w_rel``), so HiGHS has to branch a lot:
with switch limits it is typically orders of magnitude slower than :func:`solve_bnb`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._milp import solve_milp
from ._problem import BinApprox, CiaResult, count_switches
from ._search import solve_bnb

__all__ = ["BinApprox", "CiaResult", "solve_bnb", "solve_milp", "cia", "count_switches"]

# ---------------------------------------------------------------------------
# convenience
# ---------------------------------------------------------------------------


def cia(
    w_rel: np.ndarray,
    dt: float | np.ndarray,
    max_switches: int | Sequence[int] | None = None,
    max_total_switches: int | None = None,
    min_up_time_s: float | Sequence[float] | None = None,
    w_prev: int | None = None,
    method: str = "bnb",
    *,
    min_down_time_s: float | Sequence[float] | None = None,
    max_up_time_s: float | Sequence[float] | None = None,
    total_max_up_time_s: float | Sequence[float] | None = None,
    allowed_transitions: np.ndarray | None = None,
    forbidden_modes: np.ndarray | None = None,
) -> CiaResult:
    """Build a :class:`BinApprox` and solve it with ``method`` (``'bnb'`` or ``'milp'``)."""
    if method not in ("bnb", "milp"):
        raise ValueError(f"method must be 'bnb' or 'milp', got {method!r}")
    p = (
        BinApprox(w_rel, dt)
        .set_max_switches(max_switches)
        .set_max_total_switches(max_total_switches)
        .set_min_up_time(min_up_time_s)
        .set_previous_mode(w_prev)
        .set_min_down_time(min_down_time_s)
        .set_max_up_time(max_up_time_s)
        .set_total_max_up_time(total_max_up_time_s)
        .set_allowed_transitions(allowed_transitions)
        .set_forbidden_modes(forbidden_modes)
    )
    return solve_bnb(p) if method == "bnb" else solve_milp(p)
