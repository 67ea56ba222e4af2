"""Fuller's problems of the mintOC library (https://mintoc.de): a double integrator whose optimal
control chatters.

- ``fuller`` / ``fuller_soft``: accelerate or decelerate, the end state hard or as a penalty;
- ``fuller_multimode``: four acceleration modes (one SOS1 group of four), the end state as a
  quadratic penalty.
"""

from __future__ import annotations

import casadi as ca

from ...problem import ModeGroup, PathConstraint, Problem
from ...registry import builder
from ..common import options_of
from .common import mintoc_problem, rk4_builder, symbols

FULLER_X_START = (0.01, 0.0)
FULLER_X_TARGET = (0.01, 0.0)
FULLER_REFERENCE = {"relaxed": 1.5296058259296967e-05}
"""mintOC "Fuller's problem": relaxed value with jModelica/Optimica and Ipopt (its grid is not stated)."""
FULLER_SOFT_REFERENCE = {"relaxed": 1.45412214e-05, "cia": 2.40273813e-05}
"""mintOC "Fuller's initial value problem" (terminal deviation as a Mayer term of weight 1): relaxed and
CIA values with n_t = 6000, n_u = 150 (Radau collocation in ampl_mintoc)."""


@rk4_builder("fuller", "mintOC Fuller's problem, hard x(1) = (0.01, 0): chattering, RK4 N = 100", 1, 4)
def fuller(
    n_intervals: int = 100,
    max_switches: int | None = None,
    soft: bool = False,
    terminal_weight: float = 1.0,
) -> Problem:
    """Fuller's problem (Fuller 1963; mintOC "Fuller's problem" and "Fuller's initial value problem"):

        x0' = x1,   x1' = 1 - 2 w,   w in {0, 1},   x(0) = (0.01, 0),
        minimise  int_0^1 x0^2 dt
        hard (``soft=False``):  x(1) = (0.01, 0)   as four inequalities on the last node;
        soft (``soft=True``):   + terminal_weight * ||x(1) - (0.01, 0)||^2   instead.

    The optimal control chatters (infinitely many switches in continuous time), so the number of
    switches of a rounded plan grows with N. Modes: ``accelerate`` (x1' = +1, w = 0) and
    ``decelerate`` (x1' = -1, w = 1). Reference values: hard, relaxed 1.5296e-05 (mintOC, Optimica +
    Ipopt); soft, relaxed 1.45412214e-05 and CIA 2.40273813e-05 (mintOC, n_u = 150). Ours: hard
    1.52889e-05 on N = 100 (0.05 % below), soft 1.44833e-05 on N = 150 (0.4 % below; mintOC used
    Radau collocation). The dynamics are linear and the cost a quartic polynomial on each interval,
    so RK4 is nearly exact.

    The objective is ~1.5e-5, below what Ipopt's default tol = 1e-8 resolves: it stops ~1 % above
    the optimum (1.5491e-05 instead of 1.5289e-05 on N = 100). Solve the relaxed NLP to tol = 1e-12
    (``sur[tol=1e-12]``, ``cia[tol=1e-12]``); ``bnb`` and ``bonmin`` have no such option and inherit
    the error in their node values and bounds.
    """
    x, w, t = symbols(2, 2)
    target = ca.DM(FULLER_X_TARGET)
    deviation = x - target
    terminal_cost = terminal_weight * ca.sumsqr(deviation) if soft else 0.0
    terminal = [] if soft else [PathConstraint("x_final_equals_target", ca.vertcat(deviation, -deviation))]
    scenario = "fuller_soft" if soft else "fuller"
    return mintoc_problem(
        scenario,
        (x, w, t),
        name="fuller",
        drift=ca.vertcat(x[1], 0),
        mode_dynamics=[ca.vertcat(0, 1), ca.vertcat(0, -1)],
        mode_groups=[ModeGroup("acceleration", ("accelerate", "decelerate"), ("x1' = +1", "x1' = -1"))],
        state_names=["x0", "x1"],
        x0=list(FULLER_X_START),
        horizon_s=1.0,
        n_intervals=n_intervals,
        stage_cost=x[0] ** 2,
        terminal_cost=terminal_cost,
        terminal_constraints=terminal,
        max_switches=max_switches,
        description=f"Fuller's problem (mintOC), x(1) = (0.01, 0) {'as a quadratic penalty' if soft else 'hard'}",
        reference=FULLER_SOFT_REFERENCE if soft else FULLER_REFERENCE,
    )


@builder("fuller", "mintOC Fuller's initial value problem: x(1) as a quadratic penalty, RK4 N = 100")
@options_of(fuller, without=("soft",))
def fuller_soft(**overrides) -> Problem:
    """Fuller's problem with the end state as a quadratic penalty (mintOC "Fuller's initial value problem")."""
    return fuller(**{"soft": True, **overrides})


FULLER_MULTIMODE_C1 = (-2.0, -0.5, -3.0, 0.0)
"""c_{1,i} of the four modes of mintOC "Fuller's initial value multimode problem" (all c_{0,i} are 0):
x1' = 1 + c_{1,i}, i.e. accelerations -1, +0.5, -2 and +1."""
FULLER_MULTIMODE_REFERENCE = {"relaxed": 1.08947605e-05, "cia": 4.22127329e-04}
"""mintOC "Fuller's initial value multimode problem": relaxed and CIA values with n_t = 6000, n_u = 60."""


@rk4_builder(
    "fuller_multimode", "mintOC Fuller's initial value multimode problem: 4 acceleration modes, RK4 N = 60", 1, 4
)
def fuller_multimode(
    n_intervals: int = 60,
    max_switches: int | None = None,
) -> Problem:
    """Fuller's initial value multimode problem (mintOC, C. Zeile 2018):

        x0' = x1,   x1' = 1 + sum_i c_{1,i} w_i,   w1 + ... + w4 = 1,  w_i in {0, 1},
        c_1 = (-2, -0.5, -3, 0),   x(0) = (0.01, 0),
        minimise  int_0^1 x0^2 dt + ||x(1) - (0.01, 0)||^2.

    Modes ``a_minus_1``, ``a_plus_half``, ``a_minus_2`` and ``a_plus_1`` by the acceleration x1' they
    give. Reference values (mintOC, n_t = 6000, n_u = 60): relaxed 1.08947605e-05, CIA 4.22127329e-04.
    The dynamics are linear and the cost polynomial on each interval, so RK4 with one step is
    nearly exact. As in :func:`fuller`, the objective is below what Ipopt's
    default tol = 1e-8 resolves: solve the relaxed NLP to tol = 1e-12. CIA has ties here: at least 17
    plans of the same integral error cost 3.02e-4 to 3.23e-4 (ours 3.09e-4, picked by CIA's tie rule,
    ``tools.mintoc_checks.TIE_RULE``; ``python -m tools.mintoc_checks fuller_multimode_ties``); the
    published 4.22e-4 lies outside, so it rounds another relaxed solution.
    """
    x, w, t = symbols(2, 4)
    accelerations = [1.0 + c for c in FULLER_MULTIMODE_C1]
    names = ("a_minus_1", "a_plus_half", "a_minus_2", "a_plus_1")
    return mintoc_problem(
        "fuller_multimode",
        (x, w, t),
        drift=ca.vertcat(x[1], 0),
        mode_dynamics=[ca.vertcat(0, a) for a in accelerations],
        mode_groups=[ModeGroup("acceleration", names, tuple(f"x1' = {a:+g}" for a in accelerations))],
        state_names=["x0", "x1"],
        x0=list(FULLER_X_START),
        horizon_s=1.0,
        n_intervals=n_intervals,
        stage_cost=x[0] ** 2,
        terminal_cost=ca.sumsqr(x - ca.DM(FULLER_X_TARGET)),
        max_switches=max_switches,
        description="Fuller's initial value problem with four acceleration modes (mintOC)",
        reference=FULLER_MULTIMODE_REFERENCE,
    )
