"""The binary Van der Pol oscillator of the mintOC library (https://mintoc.de): the damping
coefficient chosen from three values (one SOS1 group), minimising the integrated squared state.

Outer convexification: the undamped oscillator is drift, each mode adds its damping field.
"""

from __future__ import annotations

import casadi as ca

from ...problem import ModeGroup, Problem
from .common import mintoc_problem, rk4_builder, symbols

VAN_DER_POL_C = (-1.0, 0.75, -2.0)
"""Damping coefficients c_i of the three modes (mintOC "Van der Pol Oscillator (binary variant)")."""
VAN_DER_POL_REFERENCE = {"relaxed": 1.30167235, "cia": 1.30273681}
"""mintOC "Van der Pol Oscillator (binary variant)": relaxed and CIA values with n_t = 6000, n_u = 60."""


@rk4_builder(
    "van_der_pol_binary", "mintOC Van der Pol oscillator, damping -1, 0.75 or -2 (SOS1 of 3), RK4 N = 60", 4, 10
)
def van_der_pol_binary(
    n_intervals: int = 60,
    max_switches: int | None = None,
    horizon_s: float = 20.0,
) -> Problem:
    """The Van der Pol oscillator, binary variant (mintOC "Van der Pol Oscillator (binary variant)",
    C. Zeile 2018; the continuous original is mintOC "Van der Pol Oscillator"):

        x' = y,    y' = sum_i c_i w_i (1 - x^2) y - x,
        w1 + w2 + w3 = 1,  w_i in {0, 1},   c = (-1, 0.75, -2),   x(0) = 1,  y(0) = 0,
        minimise  int_0^20 x^2 + y^2 dt.

    Modes ``damping_1`` (c = -1), ``damping_2`` (c = 0.75, negative damping: it pumps energy in)
    and ``damping_3`` (c = -2). Reference values (mintOC, n_t = 6000, n_u = 60): relaxed 1.30167235,
    CIA 1.30273681.

    What we get, and the interpretation: the first revision of the page (January 2018) had a
    + u(t)^2 term in the objective and the Lotka-Volterra multimode values; the revision we follow
    has neither (there is no continuous control). The relaxed NLP with RK4 on N = 60 gives 1.297096
    with 4 substeps (1.297096 with 20: converged in the integrator), 0.35 % below the published
    value; explicit Euler with 100 steps per interval (n_t = 6000 in all) gives 1.300791. The published
    value is therefore not the optimum of this N = 60 grid integrated accurately; its discretisation
    (which integrator over the n_t = 6000 points) is not stated, and the tests accept 0.5 %. NLP and
    plant use RK4, as the dynamics are smooth and an accurate model is what the plan is judged on.
    """
    x, w, t = symbols(2, 3)
    damping = (1 - x[0] ** 2) * x[1]
    return mintoc_problem(
        "van_der_pol_binary",
        (x, w, t),
        drift=ca.vertcat(x[1], -x[0]),
        mode_dynamics=[ca.vertcat(0, c * damping) for c in VAN_DER_POL_C],
        mode_groups=[
            ModeGroup(
                "damping",
                ("damping_1", "damping_2", "damping_3"),
                tuple(f"c = {c}" for c in VAN_DER_POL_C),
            )
        ],
        state_names=["x", "y"],
        x0=[1.0, 0.0],
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        stage_cost=x[0] ** 2 + x[1] ** 2,
        max_switches=max_switches,
        description="Van der Pol oscillator with three damping modes (mintOC binary variant)",
        reference=VAN_DER_POL_REFERENCE,
    )
