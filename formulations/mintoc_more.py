"""More mintOC problems (https://mintoc.de): the binary Van der Pol oscillator, Fuller's multimode
problem, Lotka-Volterra fishing with dwell times, the planar quadrotor.

Scenarios (``formulations.build(name)``), with equations, sources and reference values in the
docstring and in ``Problem.metadata["reference"]``:

- ``van_der_pol_binary``: the Van der Pol oscillator whose damping coefficient is chosen from three
  values (one SOS1 group), minimising the integrated squared state.
- ``fuller_multimode``: Fuller's initial value problem with four acceleration modes (one SOS1 group
  of four) and the end state as a quadratic penalty.
- ``lotka_volterra_dwell``: mintOC's Lotka-Volterra fishing with minimum up and down times on both
  modes (``Problem.mode_rules``), which rule out the chattering of the unconstrained rounding.
- ``quadrotor``: a planar quadrotor whose modes (thrust, two roll torques) multiply a continuous
  rotor command u: modes and a continuous control together.

Outer convexification: the undamped oscillator is drift, each mode adds its damping field.
``max_switches`` is the switch limit of the ``cia`` solver (None: unconstrained CIA, as mintOC's
CIA values).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .mintoc import FULLER_X_START, FULLER_X_TARGET, LOTKA_VOLTERRA_REFERENCE, lotka_volterra
from .mode_rules import ModeRules
from .problem import ModeGroup, Problem
from .registry import builder
from .settings import Discretisation, PlantSimulation, ScenarioSettings

VAN_DER_POL_C = (-1.0, 0.75, -2.0)
"""Damping coefficients c_i of the three modes (mintOC "Van der Pol Oscillator (binary variant)")."""
VAN_DER_POL_REFERENCE = {"relaxed": 1.30167235, "cia": 1.30273681}
"""mintOC "Van der Pol Oscillator (binary variant)": relaxed and CIA values with n_t = 6000, n_u = 60."""


@builder(
    "van_der_pol_binary",
    "mintOC Van der Pol oscillator, damping -1, 0.75 or -2 (SOS1 of 3), RK4 N = 60",
    discretisation=Discretisation("rk4", 4),
    plant=PlantSimulation("rk4", 10),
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
    x = ca.SX.sym("x", 2)
    w = ca.SX.sym("w", 3)
    t = ca.SX.sym("t")
    damping = (1 - x[0] ** 2) * x[1]
    return Problem(
        name="van_der_pol_binary",
        scenario="van_der_pol_binary",
        x=x,
        w=w,
        t=t,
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
        settings=ScenarioSettings(t_final_s=horizon_s),
        stage_cost=x[0] ** 2 + x[1] ** 2,
        max_switches=max_switches,
        description="Van der Pol oscillator with three damping modes (mintOC binary variant)",
        metadata={"reference": VAN_DER_POL_REFERENCE},
    )


FULLER_MULTIMODE_C1 = (-2.0, -0.5, -3.0, 0.0)
"""c_{1,i} of the four modes of mintOC "Fuller's initial value multimode problem" (all c_{0,i} are 0):
x1' = 1 + c_{1,i}, i.e. accelerations -1, +0.5, -2 and +1."""
FULLER_MULTIMODE_REFERENCE = {"relaxed": 1.08947605e-05, "cia": 4.22127329e-04}
"""mintOC "Fuller's initial value multimode problem": relaxed and CIA values with n_t = 6000, n_u = 60."""


@builder(
    "fuller_multimode",
    "mintOC Fuller's initial value multimode problem: 4 acceleration modes, RK4 N = 60",
    discretisation=Discretisation("rk4", 1),
    plant=PlantSimulation("rk4", 4),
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
    nearly exact. As in :func:`formulations.mintoc.fuller`, the objective is below what Ipopt's
    default tol = 1e-8 resolves: solve the relaxed NLP to tol = 1e-12.
    """
    x = ca.SX.sym("x", 2)
    w = ca.SX.sym("w", 4)
    t = ca.SX.sym("t")
    accelerations = [1.0 + c for c in FULLER_MULTIMODE_C1]
    names = ("a_minus_1", "a_plus_half", "a_minus_2", "a_plus_1")
    return Problem(
        name="fuller_multimode",
        scenario="fuller_multimode",
        x=x,
        w=w,
        t=t,
        drift=ca.vertcat(x[1], 0),
        mode_dynamics=[ca.vertcat(0, a) for a in accelerations],
        mode_groups=[ModeGroup("acceleration", names, tuple(f"x1' = {a:+g}" for a in accelerations))],
        state_names=["x0", "x1"],
        x0=list(FULLER_X_START),
        horizon_s=1.0,
        n_intervals=n_intervals,
        settings=ScenarioSettings(t_final_s=1.0),
        stage_cost=x[0] ** 2,
        terminal_cost=ca.sumsqr(x - ca.DM(FULLER_X_TARGET)),
        max_switches=max_switches,
        description="Fuller's initial value problem with four acceleration modes (mintOC)",
        metadata={"reference": FULLER_MULTIMODE_REFERENCE},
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
def lotka_volterra_dwell(min_dwell_s: float = LOTKA_VOLTERRA_DWELL_S, **options) -> Problem:
    """Lotka-Volterra fishing (:func:`formulations.mintoc.lotka_volterra`, mintOC) with dwell-time
    constraints: each mode, once switched on, stays on at least ``min_dwell_s`` and, once off, stays
    off at least as long (:class:`formulations.mode_rules.ModeRules`: the last run is exempt), no
    switch limit. Dwell times are how the chattering of the singular arc (14 switches of
    unconstrained CIA on N = 100) is kept implementable; the price is the cost: 1.3568 unconstrained,
    1.4176 with 0.6 s (5 switches), 1.4434 with 1.2 s (3 switches). Other options: those of
    ``lotka_volterra``.
    """
    problem = lotka_volterra(**{"max_switches": None, **options})
    return problem.with_changes(
        name="lotka_volterra_dwell",
        scenario="lotka_volterra_dwell",
        mode_rules=ModeRules(min_up_s=min_dwell_s, min_down_s=min_dwell_s),
        description=f"Lotka-Volterra fishing (mintOC) with {min_dwell_s:g} s minimum up and down times",
        metadata={"reference": LOTKA_VOLTERRA_DWELL_REFERENCE},
    )


QUADROTOR_G_MPS2, QUADROTOR_MASS_KG, QUADROTOR_ARM_M, QUADROTOR_INERTIA_KGM2 = 9.8, 1.3, 0.305, 0.0605
"""(g, M, L, I) of mintOC's "Quadrotor helicopter control problem"."""
QUADROTOR_U_MAX = 1e-3
"""Upper bound of the continuous rotor control u (mintOC: u in [0, 0.001])."""
QUADROTOR_TARGET = (6.0, 1.0)
"""Horizontal and vertical position the terminal cost pulls towards (m)."""


@builder(
    "quadrotor",
    "mintOC quadrotor in 2-D: thrust or roll torque (SOS1 of 3) times a continuous u, RK4 N = 60",
    discretisation=Discretisation("rk4", 2),
    plant=PlantSimulation("rk4", 10),
)
def quadrotor(
    n_intervals: int = 60,
    max_switches: int | None = None,
    horizon_s: float = 7.5,
) -> Problem:
    """The planar quadrotor helicopter (mintOC "Quadrotor helicopter control problem", after Gillula
    et al. and Vasudevan et al.), a problem with a continuous control besides the modes:

        x1' = x2,   x2' = g sin x5 + w1 u sin(x5) / M,   x3' = x4,   x4' = g cos x5 - g + w1 u cos(x5) / M,
        x5' = x6,   x6' = -w2 L u / I + w3 L u / I,
        w1 + w2 + w3 = 1,  w_i in {0, 1},  u in [0, 0.001],  x3 >= 0,  x(0) = (0, 0, 1, 0, 0, 0),
        minimise  5 (x1(T) - 6)^2 + 5 (x3(T) - 1)^2 + sin(x5(T) / 2)^2 + int_0^7.5 5 u^2 dt,

    (g, M, L, I) = (9.8, 1.3, 0.305, 0.0605). x1, x3 are the horizontal and vertical position, x5
    the roll angle; the modes say what the rotor command u does: ``thrust`` (w1, along the body axis),
    ``roll_negative`` / ``roll_positive`` (w2, w3, a torque). We read the page's ``sin(x5(tf) 0.5)`` as
    sin(x5 / 2), which penalises the roll angle modulo 2 pi. The page publishes no value (it points
    to Vasudevan et al.'s embedding solution) and no discretisation: ours are N = 60 intervals, RK4 with
    two steps per interval in the NLP, ten in the plant; the tests re-simulate the plans with SciPy.
    """
    x = ca.SX.sym("x", 6)
    w = ca.SX.sym("w", 3)
    u = ca.SX.sym("u")
    t = ca.SX.sym("t")
    g, mass, arm, inertia = QUADROTOR_G_MPS2, QUADROTOR_MASS_KG, QUADROTOR_ARM_M, QUADROTOR_INERTIA_KGM2
    zero = ca.SX(0)
    drift = ca.vertcat(x[1], g * ca.sin(x[4]), x[3], g * ca.cos(x[4]) - g, x[5], 0)
    thrust = ca.vertcat(zero, u * ca.sin(x[4]) / mass, zero, u * ca.cos(x[4]) / mass, zero, zero)
    torque = ca.vertcat(zero, zero, zero, zero, zero, arm * u / inertia)
    target_x1, target_x3 = QUADROTOR_TARGET
    return Problem(
        name="quadrotor",
        scenario="quadrotor",
        x=x,
        w=w,
        u=u,
        t=t,
        drift=drift,
        mode_dynamics=[thrust, -torque, torque],
        mode_groups=[ModeGroup("rotor", ("thrust", "roll_negative", "roll_positive"))],
        state_names=["x1_m", "x2_mps", "x3_m", "x4_mps", "roll_rad", "roll_rate_radps"],
        control_names=["u"],
        x0=[0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        x_lb=[-np.inf, -np.inf, 0.0, -np.inf, -np.inf, -np.inf],
        u_lb=0.0,
        u_ub=QUADROTOR_U_MAX,
        u_init=0.0,
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        settings=ScenarioSettings(t_final_s=horizon_s),
        stage_cost=5 * u**2,
        terminal_cost=5 * (x[0] - target_x1) ** 2 + 5 * (x[2] - target_x3) ** 2 + ca.sin(x[4] / 2) ** 2,
        max_switches=max_switches,
        description="planar quadrotor: thrust or roll torque times a continuous rotor command (mintOC)",
        metadata={"reference": {"published": "none (Vasudevan et al.'s embedding solution, no value on the page)"}},
    )
