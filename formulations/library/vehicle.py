"""A car with a three-speed gearbox that tracks a target speed: the kind of problem a new user writes.

States position (m), speed v (m/s) and fuel used (kg); one SOS1 group of modes, the gear
(``gear1``, ``gear2``, ``gear3``); optionally a continuous throttle in [0, 1] (``throttle=True``;
without it the driver holds full throttle and only the gear is chosen):

    position' = v,
    v'        = (sum_g w_g F_g(v) theta - F_drag(v) - F_roll(v)) / m,
    fuel'     = fuel_idle + sum_g w_g k_fuel theta omega_g(v),
    minimise  int (v - v_target)^2 + fuel_weight * fuel' dt,
    0 <= v <= v_max,   8 - v >= 0 while gear1 is engaged (first gear only up to 8 m/s).

In gear g the engine turns at omega_g = v G_g / r_wheel (rad/s; G_g the gear ratio times the final
drive) and the wheels get F_g = eta T(omega_g) G_g / r_wheel (N), with the full-throttle torque
curve T(omega) = T_max (0.5 + 2 s - 2.5 s^2) / 0.9, s = omega / omega_redline: 50 % of the peak at
standstill (an idealised clutch), the peak T_max at 40 % of the redline, zero at the redline and
negative above it (engine braking). Aerodynamic drag F_drag = rho c_d A v^2 / 2; rolling resistance
F_roll = c_rr m g tanh(v / 0.5 m/s) (smoothed through v = 0, so a car at rest stays at rest). Fuel
flow is proportional to throttle times engine speed (air mass per revolution), plus idling: low
gears turn the engine faster and burn more for the same speed.

With the defaults (1200 kg) full throttle settles at 13.4 m/s in gear1, 22.0 m/s in gear2 and
31.7 m/s in gear3: gear2 keeps 0 <= v <= v_max = 30 m/s from any speed in the bounds, at any
throttle (the safe mode), gear3 held long enough breaks v_max, and gear1 is the strongest but
allowed only up to 8 m/s. The seed draws the target speed (23..29 m/s at full throttle, between
gear2's and the bound, so the gears must alternate; 10..29 m/s with a throttle) and the initial
speed (1..6 m/s) where they are not given.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import ProblemError
from ..problem import ModeGroup, PathConstraint, Problem
from ..registry import builder
from ..settings import Discretisation, ScenarioSettings

__all__ = ["GEAR1_MAX_MPS", "GEAR_RATIOS", "vehicle_gears"]

GEAR_RATIOS = (3.5, 2.1, 1.4)
"""Gearbox ratios of gear1, gear2, gear3 (engine turns per wheel turn, before the final drive)."""
FINAL_DRIVE = 4.0
WHEEL_RADIUS_M = 0.3
DRIVELINE_EFFICIENCY = 0.9
ENGINE_TORQUE_MAX_NM = 160.0
REDLINE_RADPS = 630.0
"""About 6000 rpm: full-throttle torque is zero here and negative above (engine braking)."""
AIR_DENSITY_KGPM3 = 1.2
DRAG_AREA_M2 = 0.66
"""c_d A: drag coefficient 0.3 times frontal area 2.2 m^2."""
ROLLING_COEFFICIENT = 0.01
GRAVITY_MPS2 = 9.81
ROLLING_SMOOTHING_MPS = 0.5
FUEL_IDLE_KGPS = 2.5e-4
FUEL_PER_RAD_KG = 1.1e-5
"""Fuel per radian of engine rotation at full throttle (about 5 g/s at 440 rad/s, ~50 kW)."""
GEAR1_MAX_MPS = 8.0
"""First gear is engaged only up to this speed (the vanishing constraint ``gear1_speed``)."""
TARGET_DRAWN_MPS = {False: (23.0, 29.0), True: (10.0, 29.0)}
"""Range of the seeded target speed, without and with a throttle control."""
V0_DRAWN_MPS = (1.0, 6.0)


def engine_speed_radps(v_mps, gear: int):
    """Engine speed (rad/s) at road speed ``v_mps`` in gear ``gear`` (0, 1, 2)."""
    return v_mps * GEAR_RATIOS[gear] * FINAL_DRIVE / WHEEL_RADIUS_M


def traction_n(v_mps, gear: int):
    """Wheel force (N) at full throttle in a gear: the torque curve through the driveline."""
    s = engine_speed_radps(v_mps, gear) / REDLINE_RADPS
    torque_nm = ENGINE_TORQUE_MAX_NM * (0.5 + 2 * s - 2.5 * s**2) / 0.9
    return DRIVELINE_EFFICIENCY * torque_nm * GEAR_RATIOS[gear] * FINAL_DRIVE / WHEEL_RADIUS_M


def resistance_n(v_mps, mass_kg: float, tanh=np.tanh):
    """Aerodynamic drag plus (smoothed) rolling resistance (N)."""
    drag = 0.5 * AIR_DENSITY_KGPM3 * DRAG_AREA_M2 * v_mps**2
    return drag + ROLLING_COEFFICIENT * mass_kg * GRAVITY_MPS2 * tanh(v_mps / ROLLING_SMOOTHING_MPS)


def _positive(name: str, value, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ProblemError(f"{name}: expected a finite number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise ProblemError(f"{name}: must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return float(value)


def _speeds(seed, throttle: bool, target_mps, v0_mps, v_max_mps: float) -> tuple[float, float]:
    """Target and initial speed: the given ones, checked, or the seed's."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**32:
        raise ProblemError(f"seed: expected an integer in [0, 2**32), got {seed!r}")
    rng = np.random.default_rng(int(seed))
    drawn_target, drawn_v0 = rng.uniform(*TARGET_DRAWN_MPS[throttle]), rng.uniform(*V0_DRAWN_MPS)
    target = drawn_target if target_mps is None else _positive("target_mps", target_mps)
    v0 = drawn_v0 if v0_mps is None else _positive("v0_mps", v0_mps, allow_zero=True)
    for name, value in (("target_mps", target), ("v0_mps", v0)):
        if value > v_max_mps:
            raise ProblemError(f"{name}: {value} is above v_max_mps = {v_max_mps}")
    return float(target), float(v0)


@builder("vehicle_gears", "car with three gears tracking a seeded target speed; gear1 only up to 8 m/s")
def vehicle_gears(
    seed: int = 0,
    n_intervals: int = 30,
    throttle: bool = False,
    horizon_s: float = 15.0,
    t_final_s: float = 30.0,
    target_mps: float | None = None,
    v0_mps: float | None = None,
    v_max_mps: float = 30.0,
    mass_kg: float = 1200.0,
    fuel_weight: float = 100.0,
    integrator: str = "rk4",
    substeps: int = 1,
) -> Problem:
    """The car of the module docstring. ``throttle``: a continuous throttle in [0, 1] (else full
    throttle); ``target_mps``, ``v0_mps``: None draws them from the seed; ``fuel_weight``: cost of a
    kg/s of fuel flow, in (m/s)^2 of speed error."""
    if not isinstance(throttle, (bool, np.bool_)):
        raise ProblemError(f"throttle: expected true or false, got {throttle!r}")
    v_max_mps = _positive("v_max_mps", v_max_mps)
    mass_kg = _positive("mass_kg", mass_kg)
    fuel_weight = _positive("fuel_weight", fuel_weight, allow_zero=True)
    target, v0 = _speeds(seed, bool(throttle), target_mps, v0_mps, v_max_mps)
    x = ca.SX.sym("x", 3)  # position (m), speed (m/s), fuel used (kg)
    w = ca.SX.sym("w", 3)  # gear1, gear2, gear3: exactly one is engaged
    t = ca.SX.sym("t")
    u = ca.SX.sym("u", 1) if throttle else ca.SX(0, 1)
    theta = u[0] if throttle else 1.0
    v = x[1]
    fuel_flows = [FUEL_PER_RAD_KG * theta * engine_speed_radps(v, g) for g in range(3)]
    gears = [ca.vertcat(0, traction_n(v, g) * theta / mass_kg, fuel_flows[g]) for g in range(3)]
    drift = ca.vertcat(v, -resistance_n(v, mass_kg, ca.tanh) / mass_kg, FUEL_IDLE_KGPS)
    return Problem(
        name="vehicle_gears",
        scenario="vehicle_gears",
        x=x,
        w=w,
        t=t,
        u=u,
        drift=drift,
        mode_dynamics=gears,
        mode_groups=[
            ModeGroup(
                "gear",
                ("gear1", "gear2", "gear3"),
                tuple(f"ratio {r} x {FINAL_DRIVE}" for r in GEAR_RATIOS),
            )
        ],
        mode_costs=[fuel_weight * flow for flow in fuel_flows],
        state_names=["position_m", "speed_mps", "fuel_kg"],
        control_names=["throttle"] if throttle else (),
        x0=[0.0, v0, 0.0],
        x_lb=[-np.inf, 0.0, 0.0],
        x_ub=[np.inf, v_max_mps, np.inf],
        u_lb=0.0,
        u_ub=1.0,
        u_init=0.5,
        stage_cost=(v - target) ** 2 + fuel_weight * FUEL_IDLE_KGPS,
        path_constraints=[PathConstraint("gear1_speed", GEAR1_MAX_MPS - v, mode="gear1")],
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        settings=ScenarioSettings(Discretisation(integrator, substeps), t_final_s=t_final_s),
        description=f"car with three gears{' and a throttle' if throttle else ''}, target {target:.1f} m/s",
        metadata={"seed": seed, "target_mps": target, "v0_mps": v0, "safe_mode": "gear2"},
    )
