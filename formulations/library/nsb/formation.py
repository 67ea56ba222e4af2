"""``nsb_formation``: robots in a rigid formation whose centroid follows a reference past static and
moving obstacles, with three team tasks (h = 3, M = 6, one mode group for the team). See
:mod:`formulations.library.nsb.extended`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ...nsb import ElementaryTask, centroid_task, clik_task, composite_tasks, distance, formation_task
from ...nsb_supervisor import FiniteStateSupervisor, Threat, threat_function
from ...problem import Agent, ModeGroup, PathConstraint, Problem, ProblemError
from ...settings import Discretisation, PlantSimulation, ScenarioSettings
from .field import (
    PREDICTORS,
    FieldWorld,
    check_grid,
    check_int,
    check_obstacles,
    check_positive,
    clearances_outputs,
    mode_description,
    mode_name,
    preference_costs,
    with_overrides,
)
from .paper import Obstacle

# ----------------------------------------------------------------------------- formation


FORMATION_OBSTACLES = (Obstacle((6.0, 1.3)), Obstacle((12.0, -1.4)), Obstacle((15.5, -9.0), (0.0, 1.0)))
"""Two static obstacles in the path of the square's upper and lower robots, and one that crosses the path
upwards at 1 m/s (at y = 0 when t = 9 s, when the centroid reference is at x = 14.5 m)."""


@dataclass(frozen=True)
class FormationParams:
    """``nsb_formation``: robots in a rigid formation whose centroid follows a straight reference.

    The formation (``offsets_m``, metres from the centroid; default a 2 m square of four robots)
    starts centred on ``centroid_start_m``; the centroid reference is centroid_start + (1 + v t, 0)
    (the paper's 1 m lead). Team tasks: obstacle avoidance of the robot whose sensed obstacle is
    closest, rigid formation, centroid (h = 3, M = 6 team modes, augmented projectors).
    """

    offsets_m: tuple[tuple[float, float], ...] = ((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))
    centroid_start_m: tuple[float, float] = (0.0, 0.0)
    speed_mps: float = 1.5
    obstacles: tuple[Obstacle, ...] = FORMATION_OBSTACLES
    safe_distance_m: float = 1.0
    sensing_radius_m: float = 1.5
    noise_std_m: float = 0.0
    noise_seed: int = 0
    lambda_obstacle: float = 15.0
    lambda_formation: float = 10.0
    lambda_centroid: float = 13.0
    centroid_weight: float = 1.0  # K of ||c_d - c||^2
    formation_weight: float = 1.0  # K_f of sum_i ||delta_i - (p_i - c)||^2
    slack_weight: float = 100.0
    preference_weight: float = 1e-3
    predictor: str = "static"
    integrator: str = "euler"
    horizon_s: float = 3.0
    n_intervals: int = 60
    t_final_s: float = 14.0
    hysteresis_m: float = 0.2
    max_switches: int | None = 2

    def __post_init__(self) -> None:
        try:
            offsets = np.asarray(self.offsets_m, dtype=float)
        except (TypeError, ValueError):
            offsets = np.zeros(0)
        if offsets.ndim != 2 or offsets.shape[1:] != (2,) or len(offsets) < 2 or not np.isfinite(offsets).all():
            raise ProblemError(f"offsets_m: expected at least two finite (x, y) offsets, got {self.offsets_m!r}")
        gaps = [np.linalg.norm(a - b) for k, a in enumerate(offsets) for b in offsets[k + 1 :]]
        if min(gaps) <= 0:
            raise ProblemError("offsets_m: two robots share a place in the formation")
        start = np.asarray(self.centroid_start_m, dtype=float) if np.ndim(self.centroid_start_m) == 1 else np.zeros(0)
        if start.shape != (2,) or not np.isfinite(start).all():
            raise ProblemError(f"centroid_start_m: expected a finite (x, y) pair, got {self.centroid_start_m!r}")
        check_obstacles(self.obstacles)
        check_int("noise_seed", self.noise_seed, 0)
        check_grid(self.n_intervals, self.max_switches)
        check_positive(
            self,
            (
                "speed_mps",
                "safe_distance_m",
                "sensing_radius_m",
                "lambda_obstacle",
                "lambda_formation",
                "lambda_centroid",
                "horizon_s",
                "t_final_s",
            ),
        )
        check_positive(
            self,
            ("noise_std_m", "centroid_weight", "formation_weight", "slack_weight", "preference_weight", "hysteresis_m"),
            allow_zero=True,
        )
        if self.predictor not in PREDICTORS:
            raise ProblemError(f"predictor: unknown predictor {self.predictor!r} (known: {', '.join(PREDICTORS)})")


FORMATION_SAFE_MODE = "FCO"
FORMATION_AVOID_MODE = "OFC"


@dataclass(frozen=True)
class _TeamSensing:
    """Each robot's sensed obstacle (seen flag, distance), and the team's: that of the robot whose
    sensed obstacle is closest (the one-hot selection parameters)."""

    seen: list[ca.SX]
    distance: list[ca.SX]
    team_distance: ca.SX
    team_seen: ca.SX


def _team_sensing(p: ca.SX, t: ca.SX, positions: Sequence[ca.SX], k_par: int) -> _TeamSensing:
    """The robots' sensed obstacles (predicted from their parameters) and the team's selected one."""
    n = len(positions)
    selection = p[n * k_par :]
    obstacle_at, seen, dist = [], [], []
    for i in range(n):
        pi = p[k_par * i : k_par * (i + 1)]
        obstacle_at.append(pi[0:2] + pi[2:4] * (t - pi[5]))
        seen.append(pi[4])
        dist.append(distance(positions[i], obstacle_at[-1]))
    # the team's obstacle task serves the robot whose sensed obstacle is closest (one-hot selection)
    team_distance = sum((selection[i] * dist[i] for i in range(1, n)), selection[0] * dist[0])
    team_seen = sum((selection[i] * seen[i] for i in range(1, n)), selection[0] * seen[0])
    return _TeamSensing(seen, dist, team_distance, team_seen)


def _formation_modes(tasks: Sequence[ElementaryTask], n_robots: int) -> tuple[list[str], list[str], list[ca.SX], ca.SX]:
    """The h! = 6 team modes (augmented projectors): names, descriptions, each mode's x' (one shared
    graph, the modes share their projections) and the safe mode's x' (for the supervisor)."""
    names, descriptions, mode_dynamics, safe_velocity = [], [], [], None
    for order, velocity in composite_tasks(tasks, "augmented"):
        names.append(mode_name(order))
        descriptions.append(mode_description(order))
        mode_dynamics.append(velocity)
        if names[-1] == FORMATION_SAFE_MODE:
            safe_velocity = velocity
    stacked = ca.cse(ca.vertcat(*mode_dynamics))  # one graph: the modes share their projections
    mode_dynamics = [stacked[2 * n_robots * j : 2 * n_robots * (j + 1)] for j in range(len(names))]
    assert safe_velocity is not None  # the h! orders include FORMATION_SAFE_MODE
    return names, descriptions, mode_dynamics, safe_velocity


@dataclass(frozen=True)
class _FormationErrors:
    """The team's tracking: centroid and formation errors, their weighted cost, each robot's error."""

    cost: ca.SX  # K ||c_d - c||^2 + K_f sum_i ||delta_i - (p_i - c)||^2
    centroid_error: ca.SX
    formation_error: ca.SX
    robot_tracking: list[ca.SX]  # ||c_d + delta_i - p_i|| per robot


def _formation_errors(
    prm: FormationParams, positions: Sequence[ca.SX], offsets_m: np.ndarray, reference: ca.SX
) -> _FormationErrors:
    """The centroid and rigid-formation errors of the robots' positions, and the cost they weigh into."""
    n = len(positions)
    c = sum(positions[1:], positions[0]) / n
    centroid_error = reference - c
    formation_error = ca.vertcat(*[ca.DM(offsets_m[i]) - (positions[i] - c) for i in range(n)])
    cost = prm.centroid_weight * ca.dot(centroid_error, centroid_error) + prm.formation_weight * ca.dot(
        formation_error, formation_error
    )
    robot_tracking = [ca.norm_2(reference + ca.DM(offsets_m[i]) - positions[i]) for i in range(n)]
    return _FormationErrors(cost, centroid_error, formation_error, robot_tracking)


def _formation_terms(
    prm: FormationParams, names: Sequence[str], sensing: _TeamSensing, errors: _FormationErrors
) -> dict[str, Any]:
    """The Problem's costs (dt-weighted terminal node), preference mode costs, soft safe distance and outputs."""
    dt_s = prm.horizon_s / prm.n_intervals
    safe_distance = PathConstraint(
        "safe_distance",
        ca.vertcat(*[s * (d - prm.safe_distance_m) for s, d in zip(sensing.seen, sensing.distance)]),
        soft=True,
        slack_weight=prm.slack_weight,
    )
    return {
        "stage_cost": errors.cost,
        "terminal_cost": dt_s * errors.cost,
        "mode_costs": preference_costs(names, (FORMATION_SAFE_MODE, FORMATION_AVOID_MODE), prm.preference_weight),
        "path_constraints": [safe_distance],
        "outputs": {
            "distance": clearances_outputs(sensing.distance, sensing.seen),
            "tracking_error": ca.vertcat(*errors.robot_tracking),
            "centroid_error": ca.norm_2(errors.centroid_error),
            "formation_error": ca.norm_2(errors.formation_error),
        },
    }


def _formation_metadata(
    prm: FormationParams, offsets_m: np.ndarray, start_m: np.ndarray, rule: FiniteStateSupervisor
) -> dict[str, object]:
    """What the metrics and the report read, with each robot's reference c_d(t) + delta_i (metres)."""
    speed, lead = prm.speed_mps, start_m + [1.0, 0.0]

    def references(t_s: np.ndarray) -> np.ndarray:
        t_arr = np.atleast_1d(np.asarray(t_s, float))
        centre = lead + t_arr[:, None] * np.array([speed, 0.0])
        return centre[None, :, :] + offsets_m[:, None, :]

    return {
        "params": prm,
        "safe_distance_m": prm.safe_distance_m,
        "sensing_radius_m": prm.sensing_radius_m,
        "references": references,
        "obstacles": [(o.position_m, o.velocity_mps) for o in prm.obstacles],
        "supervisor": rule,
    }


def build_formation(params: FormationParams | None = None, scenario: str = "nsb_formation", **overrides) -> Problem:
    """``nsb_formation``: h = 3 team tasks, M = 6 team modes, centralized (see :class:`FormationParams`)."""
    prm = with_overrides(params or FormationParams(), overrides)
    offsets = np.asarray(prm.offsets_m, float) - np.asarray(prm.offsets_m, float).mean(axis=0)
    n = len(offsets)
    start = np.asarray(prm.centroid_start_m, float)
    world = FieldWorld(
        prm.obstacles, n, prm.sensing_radius_m, prm.predictor, prm.noise_std_m, prm.noise_seed, team_selection=True
    )
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n)
    p = ca.SX.sym("p", world.n_params)
    positions = [x[2 * i : 2 * i + 2] for i in range(n)]
    sensing = _team_sensing(p, t, positions, world.params_per_robot)
    reference = ca.DM(start + [1.0, 0.0]) + ca.DM([prm.speed_mps, 0.0]) * t
    tasks = [
        clik_task(
            "obstacle", sensing.team_distance, x, prm.safe_distance_m, 0.0, prm.lambda_obstacle, sensing.team_seen
        ),
        formation_task(positions, x, offsets, prm.lambda_formation),
        centroid_task(positions, x, reference, t, prm.lambda_centroid),
    ]
    names, descriptions, mode_dynamics, safe_velocity = _formation_modes(tasks, n)
    errors = _formation_errors(prm, positions, offsets, reference)
    threats = threat_function(x, p, t, sensing.team_distance - prm.safe_distance_m, sensing.team_seen, safe_velocity)
    rule = FiniteStateSupervisor(
        FORMATION_SAFE_MODE, (Threat("obstacle near", FORMATION_AVOID_MODE),), threats, prm.hysteresis_m
    )
    x0 = (start + offsets).reshape(-1)
    return Problem(
        name="nsb",
        scenario=scenario,
        x=x,
        w=ca.SX.sym("w", len(names)),
        t=t,
        p=p,
        mode_dynamics=mode_dynamics,
        mode_groups=[ModeGroup("team", tuple(names), tuple(descriptions))],
        state_names=[f"robot{i + 1}_{c}_m" for i in range(n) for c in "xy"],
        parameter_names=world.parameter_names(),
        x0=x0,
        p_default=world.measure(0.0, x0, {}),
        horizon_s=prm.horizon_s,
        n_intervals=prm.n_intervals,
        **_formation_terms(prm, names, sensing, errors),
        agents=[Agent(f"robot{i + 1}", (2 * i, 2 * i + 1), 0, world.robot_parameters(i)) for i in range(n)],
        rule=rule,
        environment=world,
        settings=ScenarioSettings(Discretisation(prm.integrator), PlantSimulation("euler", 1), prm.t_final_s),
        max_switches=prm.max_switches,
        description=f"{n} robots in a rigid formation, h = 3 team tasks (obstacle, formation, centroid), M = 6 modes",
        metadata=_formation_metadata(prm, offsets, start, rule),
    )
