"""Tank problems of the mintOC library (https://mintoc.de): tanks in series, inflows chosen from pumps.

Scenarios (``formulations.build(name)``), one builder each, with equations, sources and reference
values in its docstring and in ``Problem.metadata["reference"]``:

- ``double_tank``: inflow 1 or 2 into two tanks in series, tracking level 3;
- ``three_tank_multimode``: three tanks in series, two inflows into the first or a bypass to the third;
- ``double_tank_multimode``: the double tank with three inflow rates (1, 0.5 or 2) in one SOS1 group.

All are in outer convexification: the outflows through the tanks' orifices are drift, each mode adds
its inflow field, the modes form one SOS1 group. ``max_switches`` is the switch limit of the ``cia``
solver (None: unconstrained CIA, as mintOC's CIA values). Levels are bounded below by TANK_MIN_LEVEL
to keep sqrt away from 0 in the NLP; it does not bind on these problems (see each builder).
"""

from __future__ import annotations

import casadi as ca

from ...problem import ModeGroup, Problem
from .common import mintoc_problem, rk4_builder, symbols

TANK_MIN_LEVEL = 1e-2
"""Lower bound of every tank level (keeps sqrt differentiable in the NLP); it never binds, see the builders."""

# ----------------------------------------------------------------------------- double tank
DOUBLE_TANK_MIN_LEVEL = 1e-2
"""Lower bound of both tank levels: keeps sqrt away from 0 in the NLP. It never binds: with inflow >= 1,
x1' = inflow - sqrt(x1) > 0 whenever x1 < 1, so x1 >= 1 from x1(0) = 2; then x2' >= 1 - sqrt(x2) > 0
whenever x2 < 1."""
DOUBLE_TANK_REFERENCE = {"minlp_gekko_apopt": 4.767757}
"""mintOC "Double Tank (GEKKO)": an MINLP solution by APOPT, orthogonal collocation on 202 nodes (a local
solution on another discretisation, so only an upper bound of sorts for ours); no relaxed value published."""


@rk4_builder("double_tank", "mintOC double tank: inflow 1 or 2, track level 3, RK4 N = 100", 2, 10)
def double_tank(
    n_intervals: int = 100,
    max_switches: int | None = None,
    horizon_s: float = 10.0,
    k1: float = 2.0,
    k2: float = 3.0,
) -> Problem:
    """The double tank (mintOC "Double Tank"): an upper tank fed at rate 1 or 2 drains into a lower
    tank whose level should track k2 = 3:

        x1' = 1 + w - sqrt(x1),    x2' = sqrt(x1) - sqrt(x2),    w in {0, 1},   x(0) = (2, 2),
        minimise  int_0^10 k1 (x2 - k2)^2 dt,  k1 = 2, k2 = 3.

    Outer convexification: modes ``low`` (inflow 1, field 0) and ``high`` (field (1, 0)); the rest is
    drift. Both levels are bounded below by DOUBLE_TANK_MIN_LEVEL, which never binds (see there).
    Reference values: mintOC publishes none for this variant; its GEKKO page reports an MINLP
    solution by APOPT of 4.767757 on another discretisation. Ours (relaxed 4.731315 on N = 100 with
    RK4, 4.731306 on N = 400) are checked in the tests by SciPy ``solve_ivp`` on the rounded plan
    and by the Euler/RK4 convergence of the relaxed value.
    """
    x, w, t = symbols(2, 2)
    drift = ca.vertcat(1 - ca.sqrt(x[0]), ca.sqrt(x[0]) - ca.sqrt(x[1]))
    return mintoc_problem(
        "double_tank",
        (x, w, t),
        drift=drift,
        mode_dynamics=[ca.SX.zeros(2), ca.vertcat(1, 0)],
        mode_groups=[ModeGroup("inflow", ("low", "high"), ("inflow 1", "inflow 2"))],
        state_names=["upper_level", "lower_level"],
        x0=[2.0, 2.0],
        x_lb=DOUBLE_TANK_MIN_LEVEL,
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        stage_cost=k1 * (x[1] - k2) ** 2,
        max_switches=max_switches,
        description="double tank (mintOC), inflow 1 or 2",
        reference=DOUBLE_TANK_REFERENCE,
    )


# ----------------------------------------------------------------------------- three tank multimode
THREE_TANK_C = (1.0, 2.0, 0.8)
"""(c1, c2, c3): inflow rates of pumps 1 and 2, and the bypass coefficient of mode 3."""
THREE_TANK_K = (2.0, 3.0, 1.0, 3.0)
"""(k1, k2, k3, k4): weight and target level of tank 2, weight and target level of tank 3."""
THREE_TANK_REFERENCE = {"relaxed": 8.775979, "cia": 8.789487}
"""mintOC "Three Tank multimode problem" (revisions of 14 March 2020 onwards): n_t = n_u = 100, i.e. one
RK4 step per control interval (its CasADi code), CIA by pycombina."""


@rk4_builder("three_tank_multimode", "mintOC three tanks in series, 2 pumps or a bypass (SOS1 of 3), RK4 N = 100", 1, 4)
def three_tank_multimode(
    n_intervals: int = 100,
    max_switches: int | None = None,
    horizon_s: float = 12.0,
) -> Problem:
    """The Three Tank multimode problem (mintOC "Three Tank multimode problem", C. Zeile 2020, a
    variant of mintOC "Double Tank" with three compartments):

        x1' = c1 w1 + c2 w2 - sqrt(x1) - w3 sqrt(c3 x1),
        x2' = sqrt(x1) - sqrt(x2),
        x3' = sqrt(x2) - sqrt(x3) + w3 sqrt(c3 x1),
        w1 + w2 + w3 = 1,  w_i in {0, 1},   x(0) = (2, 2, 2),   T = 12,
        minimise  int_0^12 k1 (x2 - k2)^2 + k3 (x3 - k4)^2 dt,
        c = (1, 2, 0.8),  k = (2, 3, 1, 3).

    Modes: ``pump_1`` (inflow 1), ``pump_2`` (inflow 2), ``bypass`` (no inflow; tank 1 drains an extra
    sqrt(c3 x1) straight into tank 3). Reference values (mintOC, n_t = n_u = 100): relaxed 8.775979,
    CIA 8.789487.

    Which equations: the page has two versions of the bypass term. Revisions of March 2020 write
    the bypass with x3 in both x1' and x3' (our copy reads "w3 c3 x3", its root sign lost: sqrt(c3 x3) or
    c3 sqrt(x3)); the revision of
    October 2025 writes sqrt(c3 x1), as the page's CasADi code does (``u[2] * (c_3*x[0])**0.5``). We follow
    sqrt(c3 x1): the published values (the same in every revision since the second of
    March 2020; the first showed the double tank multimode's numbers) are the ones of that model. With one
    RK4 step per interval on N = 100 (the code's discretisation) our relaxed optimum is 8.7759793; the
    alternatives give 8.79968 (c3 sqrt(x1)), 8.80090 (sqrt(c3 x3)) and 8.82393 (c3 sqrt(x3)). Our
    unconstrained CIA plan (19 switches) costs 8.789482, 5e-6 below the published CIA value; that is the
    evaluation, not the plan: on one RK4 step per interval (the published code's; our plant takes four)
    the same plan costs 8.789487 (``python -m tools.mintoc_checks three_tank_plant``). At Ipopt's default
    tol our relaxed value stops 4e-7 above its optimum, so 8-digit comparisons end at the tolerance.

    TANK_MIN_LEVEL: in the bypass mode tank 1 only drains (x1' = -(1 + sqrt(c3)) sqrt(x1)), so the bound
    could bind on a long bypass arc; on the relaxed optimum and the rounded plans every level stays
    above 1 (checked in tests/test_mintoc_more.py), so it does not change the optimum.
    """
    c1, c2, c3 = THREE_TANK_C
    k1, k2, k3, k4 = THREE_TANK_K
    x, w, t = symbols(3, 3)
    drift = ca.vertcat(-ca.sqrt(x[0]), ca.sqrt(x[0]) - ca.sqrt(x[1]), ca.sqrt(x[1]) - ca.sqrt(x[2]))
    bypass = ca.sqrt(c3 * x[0])
    fields = [ca.SX([c1, 0, 0]), ca.SX([c2, 0, 0]), ca.vertcat(-bypass, 0, bypass)]
    return mintoc_problem(
        "three_tank_multimode",
        (x, w, t),
        drift=drift,
        mode_dynamics=fields,
        mode_groups=[
            ModeGroup(
                "inflow",
                ("pump_1", "pump_2", "bypass"),
                (f"inflow {c1}", f"inflow {c2}", f"tank 1 -> tank 3, sqrt({c3} x1)"),
            )
        ],
        state_names=["level_1", "level_2", "level_3"],
        x0=[2.0, 2.0, 2.0],
        x_lb=TANK_MIN_LEVEL,
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        stage_cost=k1 * (x[1] - k2) ** 2 + k3 * (x[2] - k4) ** 2,
        max_switches=max_switches,
        description="three tanks in series (mintOC), two pumps or a bypass",
        reference=THREE_TANK_REFERENCE,
    )


# ----------------------------------------------------------------------------- double tank multimode
DOUBLE_TANK_MULTIMODE_C = (1.0, 0.5, 2.0)
"""Inflow rates of the three modes (mintOC "Double Tank multimode problem")."""
DOUBLE_TANK_MULTIMODE_REFERENCE = {"published_relaxed": 2.59106823, "published_cia": 2.59121008}
"""mintOC "Double Tank multimode problem": relaxed 2.59106823 and CIA 2.59121008 with n_t = 12000, n_u = 100.
They are NOT values of the page's equations (see :func:`double_tank_multimode`): kept to document the page,
not to compare against."""


@rk4_builder("double_tank_multimode", "mintOC double tank with inflow 1, 0.5 or 2 (SOS1 of 3), RK4 N = 100", 1, 4)
def double_tank_multimode(
    n_intervals: int = 100,
    max_switches: int | None = None,
    horizon_s: float = 10.0,
    k1: float = 2.0,
    k2: float = 3.0,
) -> Problem:
    """The Double Tank multimode problem (mintOC "Double Tank multimode problem", C. Zeile 2020):

        x1' = sum_i c_i w_i - sqrt(x1),    x2' = sqrt(x1) - sqrt(x2),
        w1 + w2 + w3 = 1,  w_i in {0, 1},   c = (1, 0.5, 2),   x(0) = (2, 2),   T = 10,
        minimise  int_0^10 k1 (x2 - k2)^2 dt,  k1 = 2, k2 = 3.

    Modes ``inflow_1``, ``inflow_0_5``, ``inflow_2``; the outflows are drift. The tanks, the start and
    the cost are :func:`double_tank`'s.

    The published values do not belong to these equations. The page gives relaxed 2.59106823 and CIA
    2.59121008 (n_t = 12000, n_u = 100). The relaxed problem allows any inflow in [0.5, 2], a superset
    of the single-mode double tank's [1, 2] (``double_tank``), so its optimum can only be lower than
    that one's, and it is barely lower: 4.731239 against 4.731315 (RK4, N = 100, one step per
    interval; 4.732260 with explicit Euler at 120 steps per interval, n_t = 12000). The level of tank 2
    starts below its target, so inflows below 1 help only briefly. Nearby readings of the page do
    not give 2.59 either (c3 = 3: 2.543; k1 = 1: 2.366; T = 5: 4.715). The same two numbers appeared on
    the first revision of "Three Tank multimode problem" and were replaced there. So
    ``metadata["reference"]`` keeps them under ``published_*``, for the record only; the tests check
    our value against the double tank's instead. CIA (unconstrained) gives 4.731643 on N = 100.

    TANK_MIN_LEVEL never binds: every inflow is >= 0.5, so x1' > 0 whenever x1 < 0.25, and x2' > 0
    whenever x2 < x1.
    """
    base = double_tank(n_intervals=n_intervals, max_switches=max_switches, horizon_s=horizon_s, k1=k1, k2=k2)
    x = base.x
    return base.with_changes(
        name="double_tank_multimode",
        scenario="double_tank_multimode",
        w=ca.SX.sym("w", len(DOUBLE_TANK_MULTIMODE_C)),
        drift=ca.vertcat(-ca.sqrt(x[0]), ca.sqrt(x[0]) - ca.sqrt(x[1])),
        mode_dynamics=[ca.vertcat(c, 0) for c in DOUBLE_TANK_MULTIMODE_C],
        mode_costs=None,  # one per mode, zero
        mode_groups=[
            ModeGroup(
                "inflow",
                ("inflow_1", "inflow_0_5", "inflow_2"),
                tuple(f"inflow {c}" for c in DOUBLE_TANK_MULTIMODE_C),
            )
        ],
        x_lb=TANK_MIN_LEVEL,
        description="double tank (mintOC) with three inflow rates",
        metadata={"reference": DOUBLE_TANK_MULTIMODE_REFERENCE},
    )
