"""The planar quadrotor of the mintOC library (https://mintoc.de): modes (thrust, two roll torques)
that multiply a continuous rotor command u, modes and a continuous control together."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...problem import ModeGroup, Problem
from .common import mintoc_problem, rk4_builder, symbols

QUADROTOR_G_MPS2, QUADROTOR_MASS_KG, QUADROTOR_ARM_M, QUADROTOR_INERTIA_KGM2 = 9.8, 1.3, 0.305, 0.0605
"""(g, M, L, I) of mintOC's "Quadrotor helicopter control problem"."""
QUADROTOR_U_MAX = 1e-3
"""Upper bound of the continuous rotor control u (mintOC: u in [0, 0.001])."""
QUADROTOR_TARGET = (6.0, 1.0)
"""Horizontal and vertical position the terminal cost pulls towards (m)."""


@rk4_builder(
    "quadrotor", "mintOC quadrotor in 2-D: thrust or roll torque (SOS1 of 3) times a continuous u, RK4 N = 60", 2, 10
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
    x, w, t = symbols(6, 3)
    u = ca.SX.sym("u")
    g, mass, arm, inertia = QUADROTOR_G_MPS2, QUADROTOR_MASS_KG, QUADROTOR_ARM_M, QUADROTOR_INERTIA_KGM2
    zero = ca.SX(0)
    drift = ca.vertcat(x[1], g * ca.sin(x[4]), x[3], g * ca.cos(x[4]) - g, x[5], 0)
    thrust = ca.vertcat(zero, u * ca.sin(x[4]) / mass, zero, u * ca.cos(x[4]) / mass, zero, zero)
    torque = ca.vertcat(zero, zero, zero, zero, zero, arm * u / inertia)
    target_x1, target_x3 = QUADROTOR_TARGET
    return mintoc_problem(
        "quadrotor",
        (x, w, t),
        u=u,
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
        stage_cost=5 * u**2,
        terminal_cost=5 * (x[0] - target_x1) ** 2 + 5 * (x[2] - target_x3) ** 2 + ca.sin(x[4] / 2) ** 2,
        max_switches=max_switches,
        description="planar quadrotor: thrust or roll torque times a continuous rotor command (mintOC)",
        reference={"published": "none (Vasudevan et al.'s embedding solution, no value on the page)"},
    )
