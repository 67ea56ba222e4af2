"""Time-optimal problems: the horizon length T is the objective (``Problem.free_end_time``).

The transcription scales time: N intervals of T / N, T a decision variable in its bounds, the
terminal cost and constraints evaluated at t = T, so ``terminal_cost = t`` minimises T. They run
open loop (a closed loop has no free horizon) with the backends that optimise T (``sur``,
``cia``, ``bnb``, ``bonmin``, ``scip``); on a uniform grid a fixed mode sequence leaves only T to
meet the terminal state, so rounding methods may miss it: switching-time optimisation is the
method that reaches the published times.
"""

from __future__ import annotations

import casadi as ca

from ...parts import ModeGroup, PathConstraint
from ...problem import Problem
from ...registry import builder
from ...settings import Discretisation, PlantSimulation, ScenarioSettings
from .f8_aircraft import F8_REFERENCE, F8_TIME_OPTIMAL_S, F8_XI_RAD, f8_rhs

__all__ = ["DOUBLE_INTEGRATOR_MIN_TIME_S", "double_integrator_min_time", "f8_aircraft_min_time"]

DOUBLE_INTEGRATOR_MIN_TIME_S = 2.0
"""From (1, 0) to rest at the origin with |a| = 1: brake for 1 s to -1 m/s, accelerate for 1 s
(Pontryagin: bang-bang with one switch at T / 2; T = 2 sqrt(x0) for x0 = 1)."""


def _at_rest(x: ca.SX, name: str) -> list[PathConstraint]:
    """x(T) = 0 as the two inequalities x >= 0 and -x >= 0 (terminal constraints are g >= 0)."""
    return [PathConstraint(f"{name}_lower", x), PathConstraint(f"{name}_upper", -x)]


@builder("double_integrator_min_time", "rocket car: x'' = a, a in {-1, 1}, from (1, 0) to rest at 0 in minimum time")
def double_integrator_min_time(
    n_intervals: int = 20,
    horizon_s: float = 3.0,
    min_time_s: float = 0.5,
    max_time_s: float = 10.0,
) -> Problem:
    """The time-optimal double integrator (the "rocket car"; Pontryagin's textbook example, in
    mintOC's collection of time-optimal MIOCPs):

        minimise T   subject to   x' = v,  v' = a,  a in {-1, 1},  x(0) = (1, 0),  x(T) = (0, 0).

    Modes ``brake`` (a = -1) and ``accelerate`` (a = +1). The optimum is bang-bang, T = 2 with
    the switch at t = 1 (:data:`DOUBLE_INTEGRATOR_MIN_TIME_S`); on an even grid the plan (brake for
    N / 2 intervals, then accelerate) reaches it exactly, and RK4 integrates a constant
    acceleration exactly. ``horizon_s`` is T's first guess, in [min_time_s, max_time_s].
    """
    x, w, t = ca.SX.sym("x", 2), ca.SX.sym("w", 2), ca.SX.sym("t")
    drift = ca.vertcat(x[1], 0)
    return Problem(
        name="double_integrator_min_time",
        scenario="double_integrator_min_time",
        x=x,
        w=w,
        t=t,
        drift=drift,
        mode_dynamics=[ca.vertcat(0, -1.0), ca.vertcat(0, 1.0)],
        mode_groups=[ModeGroup("thrust", ("brake", "accelerate"), ("a = -1 m/s^2", "a = +1 m/s^2"))],
        state_names=["position_m", "velocity_mps"],
        x0=[1.0, 0.0],
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        stage_cost=0.0,
        terminal_cost=t,
        terminal_constraints=_at_rest(x, "rest"),
        free_end_time=(min_time_s, max_time_s),
        settings=ScenarioSettings(Discretisation("rk4"), PlantSimulation("rk4", 1)),
        description="time-optimal double integrator (rocket car)",
        metadata={"reference": {"time_optimal_s": DOUBLE_INTEGRATOR_MIN_TIME_S}},
    )


@builder(
    "f8_aircraft_min_time", "mintOC F-8 aircraft, v in {-xi, xi}: reach x(T) = 0 in minimum time (best T = 3.78086)"
)
def f8_aircraft_min_time(
    n_intervals: int = 100,
    substeps: int = 3,
    plant_substeps: int = 10,
    max_switches: int | None = 3,
    horizon_s: float = F8_TIME_OPTIMAL_S,
    min_time_s: float = 1.0,
    max_time_s: float = 8.0,
) -> Problem:
    """The original, time-optimal F-8 aircraft of mintOC: the dynamics of
    :func:`formulations.library.mintoc.f8_aircraft.f8_aircraft` (Kaya and Noakes 2003), minimise T subject to
    x(T) = 0 (hard). Best known T = 3.78086 s with three switches (mintOC, "an even better
    solution" than Sager's 5.73406). ``horizon_s`` is T's first guess. Three RK4 steps per interval
    (two in the fixed-time variant): with the switching times optimised (``sto``) the plan meets
    x(T) = 0 in the plant's finer simulation to 3e-7, with two only to 1.3e-6.
    """
    x, w, t = ca.SX.sym("x", 3), ca.SX.sym("w", 2), ca.SX.sym("t")
    drift = f8_rhs(x, 0.0)
    return Problem(
        name="f8_aircraft_min_time",
        scenario="f8_aircraft_min_time",
        x=x,
        w=w,
        t=t,
        drift=drift,
        mode_dynamics=[f8_rhs(x, -F8_XI_RAD) - drift, f8_rhs(x, F8_XI_RAD) - drift],
        mode_groups=[ModeGroup("tail_deflection", ("minus_xi", "plus_xi"))],
        state_names=["angle_of_attack_rad", "pitch_angle_rad", "pitch_rate_radps"],
        x0=[0.4655, 0.0, 0.0],
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        stage_cost=0.0,
        terminal_cost=t,
        terminal_constraints=_at_rest(x, "origin"),
        free_end_time=(min_time_s, max_time_s),
        settings=ScenarioSettings(Discretisation("rk4", substeps), PlantSimulation("rk4", plant_substeps)),
        max_switches=max_switches,
        description="F-8 aircraft, time-optimal (mintOC)",
        metadata={"reference": F8_REFERENCE},
    )
