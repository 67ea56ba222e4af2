"""The Egerstedt standard problem of the mintOC library (https://mintoc.de): three linear modes and
a hard path constraint."""

from __future__ import annotations

import casadi as ca

from ...problem import ModeGroup, PathConstraint, Problem
from .common import mintoc_problem, rk4_builder, symbols

EGERSTEDT_X1_MIN = 0.4
EGERSTEDT_REFERENCE = {"relaxed": 0.9959}
"""mintOC "Egerstedt standard problem": relaxed x3(tf) = 0.9959 with n_t = 6000, n_u = 40 (four digits in
the copy we read). It matches the constraint on the first state x1 >= 0.4 (we get 0.9956 at N = 40);
with x2 >= 0.4 instead the relaxed value would be 0.9894."""


@rk4_builder("egerstedt", "mintOC Egerstedt: 3 linear modes, hard x1 >= 0.4, RK4 N = 40", 4, 10)
def egerstedt(
    n_intervals: int = 40,
    max_switches: int | None = None,
    x1_min: float = EGERSTEDT_X1_MIN,
) -> Problem:
    """The Egerstedt standard problem (Egerstedt, Wardi, Axelsson, IEEE TAC 51, 2006; mintOC "Egerstedt
    standard problem"; Jung, Kirches, Sager 2013), already in outer convexification:

        x' = w1 (-x1, x1 + 2 x2) + w2 (x1 + x2, x1 - 2 x2) + w3 (x1 - x2, x1 + x2),
        sum_i w_i = 1,  w_i in {0, 1},   x(0) = (0.5, 0.5),
        minimise  int_0^1 x1^2 + x2^2 dt   subject to  x1(t) >= 0.4  (hard, on the grid nodes).

    The constraint is on the first state, as the published value says. mintOC's page writes x_2 >= 0.4,
    but its published relaxed value 0.9959 (n_u = 40) is the one of x1 >= 0.4: we get 0.99562 there
    and 0.98947 with x2 >= 0.4 (both RK4, N = 40). Rounded plans leave the constraint: SUR and CIA
    plans dip below 0.4, and the ``max_violation`` column says by how much. The dynamics are
    linear, so RK4 with 4 substeps per interval is accurate here (the tests compare costs, states
    and violations with SciPy's solve_ivp to 1e-6).
    """
    x, w, t = symbols(2, 3)
    fields = [
        ca.vertcat(-x[0], x[0] + 2 * x[1]),
        ca.vertcat(x[0] + x[1], x[0] - 2 * x[1]),
        ca.vertcat(x[0] - x[1], x[0] + x[1]),
    ]
    return mintoc_problem(
        "egerstedt",
        (x, w, t),
        mode_dynamics=fields,
        mode_groups=[
            ModeGroup(
                "mode",
                ("mode_1", "mode_2", "mode_3"),
                ("(-x1, x1 + 2 x2)", "(x1 + x2, x1 - 2 x2)", "(x1 - x2, x1 + x2)"),
            )
        ],
        state_names=["x1", "x2"],
        x0=[0.5, 0.5],
        horizon_s=1.0,
        n_intervals=n_intervals,
        stage_cost=x[0] ** 2 + x[1] ** 2,
        path_constraints=[PathConstraint("x1_min", x[0] - x1_min)],
        max_switches=max_switches,
        description="Egerstedt standard problem (mintOC), x1 >= 0.4",
        reference=EGERSTEDT_REFERENCE,
    )
