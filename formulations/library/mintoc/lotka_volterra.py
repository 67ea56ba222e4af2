"""Lotka-Volterra fishing problems of the mintOC library (https://mintoc.de): two species, fishing
switched on and off or chosen from several options.

- ``lotka_volterra``: fishing, w in {0, 1} (Sager 2006), explicit Euler as the published values;
- ``lotka_volterra_multimode``: three fishing options in one SOS1 group;
- ``lotka_volterra_dwell``: ``lotka_volterra`` with minimum up and down times on both modes
  (``Problem.mode_rules``), which rule out the chattering of the unconstrained rounding.

Lotka-Volterra fishing (Sager 2006; mintOC "lotkavolterra"):

    x0' = x0 - x0 x1 - c0 x0 w,    x1' = -x1 + x0 x1 - c1 x1 w,    w in {0, 1},
    minimise  int_0^12 (x0 - 1)^2 + (x1 - 1)^2 dt,    x(0) = (0.5, 0.7),  c0 = 0.4, c1 = 0.2.

Outer convexification: one SOS1 group with modes ``no_fishing`` (field 0) and ``fishing``
(field (-c0 x0, -c1 x1)), the rest is drift. Reference values (Sager, Tetschke, Zeile 2022,
explicit Euler, N = 100): relaxed 1.34488, SUR 1.35480 with 14 switches, CIA with at most 2
switches 1.54744; continuous-time relaxed optimum 1.34408 (mintOC). The published values are
for the plan re-simulated with explicit Euler, so NLP and plant both use explicit Euler with
EULER_SUBSTEPS steps per control interval unless told otherwise. Measured
(``python -m tools.mintoc_checks lotka_volterra_plant``): the Euler plant's costs of our plans are
0.09-0.18 % above the exact ODE's (RK4, 120 steps per interval), and the exact ODE's costs of SUR's and
CIA's plans are within 0.02 % of the published ones: the differences are in the evaluation.
"""

from __future__ import annotations

import casadi as ca

from ...mode_rules import ModeRules
from ...problem import ModeGroup, Problem
from ...registry import builder
from ...settings import Discretisation, PlantSimulation
from ..common import options_of
from .common import mintoc_problem, rk4_builder, symbols

EULER_SUBSTEPS = 120
"""Explicit Euler steps per control interval: 12000 steps on [0, 12] for N = 100 (our reading of
the published setting; one step per interval gives a relaxed value of 1.599, far from 1.34488)."""
LOTKA_VOLTERRA_REFERENCE = {
    "relaxed": 1.34488,
    "sur": 1.35480,
    "sur_switches": 14,
    "cia_2_switches": 1.54744,
    "relaxed_continuous": 1.34408,
}


@builder(
    "lotka_volterra",
    "mintOC Lotka-Volterra fishing, w in {0, 1}, Euler N = 100",
    discretisation=Discretisation("euler", EULER_SUBSTEPS),
    plant=PlantSimulation("euler", EULER_SUBSTEPS),
)
def lotka_volterra(
    n_intervals: int = 100,
    c0: float = 0.4,
    c1: float = 0.2,
    horizon_s: float = 12.0,
    max_switches: int | None = 2,
) -> Problem:
    """Lotka-Volterra fishing; ``max_switches`` is the switch limit the ``cia`` solver uses."""
    x, w, t = symbols(2, 2)
    drift = ca.vertcat(x[0] - x[0] * x[1], -x[1] + x[0] * x[1])
    fishing = ca.vertcat(-c0 * x[0], -c1 * x[1])
    return mintoc_problem(
        "lotka_volterra",
        (x, w, t),
        drift=drift,
        mode_dynamics=[ca.SX.zeros(2), fishing],
        mode_groups=[ModeGroup("fishing", ("no_fishing", "fishing"))],
        state_names=["prey", "predator"],
        x0=[0.5, 0.7],
        x_lb=0.0,
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        stage_cost=(x[0] - 1) ** 2 + (x[1] - 1) ** 2,
        max_switches=max_switches,
        description="Lotka-Volterra fishing (mintOC)",
        reference=LOTKA_VOLTERRA_REFERENCE,
    )


# ----------------------------------------------------------------------------- Lotka-Volterra multimode
LOTKA_VOLTERRA_MULTIMODE_OPTIONS = ((0.2, 0.1), (0.4, 0.2), (0.01, 0.1))
"""(c0, c1) of the three fishing options (mintOC "Lotka Volterra Multimode fishing problem")."""
LOTKA_VOLTERRA_MULTIMODE_REFERENCE = {"relaxed": 1.82875272, "cia": 1.82878681}
"""mintOC, n_t = 12000 time steps on n_u = 400 control intervals (our N = 400, RK4)."""


@rk4_builder("lotka_volterra_multimode", "mintOC Lotka-Volterra with three fishing options (SOS1), RK4 N = 400", 1, 4)
def lotka_volterra_multimode(
    n_intervals: int = 400,
    horizon_s: float = 12.0,
    max_switches: int | None = None,
) -> Problem:
    """Lotka-Volterra fishing with three fishing options, exactly one active (mintOC "Lotka Volterra
    Multimode fishing problem", C. Zeile 2017):

        x0' = x0 - x0 x1 - sum_i c0_i x0 w_i,    x1' = -x1 + x0 x1 - sum_i c1_i x1 w_i,
        sum_i w_i = 1,  w_i in {0, 1},   (c0_i, c1_i) = (0.2, 0.1), (0.4, 0.2), (0.01, 0.1),
        minimise  int_0^12 (x0 - 1)^2 + (x1 - 1)^2 dt,    x(0) = (0.5, 0.7).

    The three options form one SOS1 group of three modes; there is no "no fishing" mode (option 3
    nearly spares the prey). Reference values (mintOC, n_t = 12000, n_u = 400): relaxed 1.82875272,
    CIA 1.82878681. Unlike :func:`lotka_volterra`, these are values of an accurately integrated
    model: RK4 on N = 400 gives a relaxed 1.828730 (2e-5 below), explicit Euler with 30 steps per
    interval (12000 in all) 1.831345 (at Ipopt's default tol ours stops 2.5e-6 above its optimum). So NLP
    and plant use RK4; ``max_switches`` is the ``cia``
    limit (None: unconstrained CIA, as for the published value). The drift, start, bounds and cost are
    :func:`lotka_volterra`'s.
    """
    base = lotka_volterra(n_intervals=n_intervals, horizon_s=horizon_s, max_switches=max_switches)
    x = base.x
    return base.with_changes(
        name="lotka_volterra_multimode",
        scenario="lotka_volterra_multimode",
        w=ca.SX.sym("w", len(LOTKA_VOLTERRA_MULTIMODE_OPTIONS)),
        mode_dynamics=[ca.vertcat(-c0 * x[0], -c1 * x[1]) for c0, c1 in LOTKA_VOLTERRA_MULTIMODE_OPTIONS],
        mode_costs=None,  # one per mode, zero
        mode_groups=[
            ModeGroup(
                "fishing",
                ("option_1", "option_2", "option_3"),
                tuple(f"c0 = {c0}, c1 = {c1}" for c0, c1 in LOTKA_VOLTERRA_MULTIMODE_OPTIONS),
            )
        ],
        description="Lotka-Volterra fishing with three fishing options (mintOC)",
        metadata={"reference": LOTKA_VOLTERRA_MULTIMODE_REFERENCE},
    )


LOTKA_VOLTERRA_DWELL_S = 0.6
"""Default minimum up and down time of both modes (s): five of the 100 intervals of 0.12 s."""
LOTKA_VOLTERRA_DWELL_REFERENCE = {
    "relaxed": LOTKA_VOLTERRA_REFERENCE["relaxed"],
    "cia_unconstrained": 1.356832,
    "cia_unconstrained_switches": 14,
    "cia_dwell_0.6": 1.417566,
    "cia_dwell_0.6_switches": 5,
}
"""The relaxed value is mintOC's (dwell times do not bind a relaxation). The rest are ours (no published
values with dwell times): CIA's plan of least integral error, unconstrained and with 0.6 s dwell
times, costs from the Euler plant; the tests re-simulate the plans with SciPy and check them against
an exact CIA."""


@builder("lotka_volterra_dwell", "mintOC Lotka-Volterra fishing with 0.6 s minimum up and down times, Euler N = 100")
@options_of(lotka_volterra, defaults={"max_switches": None})
def lotka_volterra_dwell(min_dwell_s: float = LOTKA_VOLTERRA_DWELL_S, **options) -> Problem:
    """Lotka-Volterra fishing (:func:`lotka_volterra`, mintOC) with dwell-time
    constraints: each mode, once switched on, stays on at least ``min_dwell_s`` and, once off, stays
    off at least as long (:class:`formulations.mode_rules.ModeRules`: the last run is exempt), no
    switch limit. Dwell times are how the chattering of the singular arc (14 switches of
    unconstrained CIA on N = 100) is kept implementable; the price is the cost: 1.3568 unconstrained,
    1.4176 with 0.6 s (5 switches), 1.4434 with 1.2 s (3 switches). With 0.6 s, three CIA plans have
    the same integral error and cost 1.41757 to 1.41810; which one is returned follows CIA's tie rule
    (``tools.mintoc_checks.TIE_RULE``; ``python -m tools.mintoc_checks lotka_volterra_dwell_ties``).
    Costs come from the Euler plant, 0.18 % above the exact ODE. Other options: those of ``lotka_volterra``.
    """
    problem = lotka_volterra(**{"max_switches": None, **options})  # the default the signature shows
    return problem.with_changes(
        name="lotka_volterra_dwell",
        scenario="lotka_volterra_dwell",
        mode_rules=ModeRules(min_up_s=min_dwell_s, min_down_s=min_dwell_s),
        description=f"Lotka-Volterra fishing (mintOC) with {min_dwell_s:g} s minimum up and down times",
        metadata={"reference": LOTKA_VOLTERRA_DWELL_REFERENCE},
    )
