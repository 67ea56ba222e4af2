"""The paper's problem: an MPC task supervisor for NSB control of three robots (Chen et al. 2020, Sec. IV).

Each robot i is a single integrator p_i' = sum_j w_ij v_ij (eq. 7) whose modes are the composite
tasks of the motion task (eqs. 15-16) and the obstacle-avoidance task (eqs. 17-18):

- A = obstacle > motion: v = v_A + (I - J_A^+ J_A) v_B (eq. 19),
- B = motion > obstacle: v = v_B (eq. 20, since J_B = I leaves no null space).

Cost (eq. 10): integral of K_i ||rho_d^i(t) - p_i||^2 + P_i u_i^2 with the soft safe-distance
constraint ||p_i - p_O^i|| >= d - u_i, u_i >= 0 (eqs. 11c-d), on N = 60 intervals over T = 3 s,
discretised by explicit Euler (eq. 12); the terminal node carries one more dt-weighted stage term,
as the sum k = 0..N of eq. (12a) does.

Interpretations (the paper leaves these open, or its text was damaged by extraction):

- Robot 1's reference is [1 + 1.9 t, 1 + 1.9 t] (the text says 0.9: only with 1.9 does robot 1
  meet the moving obstacle at t = 4.3-5.3 s, as Figs. 9 and 12 show).
- Table 1 read as Lambda_A = 15, Lambda_B = 13, d = 1 m, MPC and logic at 20 Hz, T = 3 s, N = 60.
- K_i = 1, P_i = 100 and a sensing radius of 1.5 m are our choices (parameters below).
- Perception: at each sample a robot senses the obstacles within the sensing radius at their
  current position and keeps the closest; the MPC predicts it standing still over the horizon
  (``predictor="static"``, the paper's choice) or moving at the velocity estimated by finite
  differences of the robot's last two measurements (``predictor="constant_velocity"``).
  Sensing is sampled with the MPC (20 Hz) and held between samples.
- With no obstacle sensed the obstacle task is inactive (zero velocity, identity projector), so
  mode A means the same motion as mode B and the safe-distance constraint is void. The choice
  between A and B is then degenerate; a mode cost of ``preference_weight`` (1e-3 per second) on A
  *only while nothing is sensed* makes every backend pick B there, as the paper's Figs. 7 and 11
  show, and leaves the paper's OCP unchanged whenever an obstacle is sensed.
- The composite-task velocity is a command computed at each sample and held for the sample
  (20 Hz); the robots are single integrators, so the plant step x+ = x + dt v(x_k) is exact
  (``plant_integrator="euler"``). The logic baseline's chattering at the safe-distance circle
  (Figs. 5 and 7) appears only with this sampled actuation.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import casadi as ca
import numpy as np

from ...fingerprint import fingerprinted_as
from ...integrators import NumericCall
from ...nsb import composite_tasks, distance, motion_task, obstacle_task
from ...problem import Agent, ModeGroup, PathConstraint, Problem, ProblemError
from ...registry import builder, keyword_options
from ...settings import Discretisation, PlantSimulation, ScenarioSettings

PARAMS_PER_ROBOT = (
    "obstacle_x_m",
    "obstacle_y_m",
    "obstacle_vx_mps",
    "obstacle_vy_mps",
    "obstacle_seen",
    "measured_at_s",
)
UNSEEN_OFFSET_M = 1.0e3
"""An unsensed obstacle is parked this far from the robot; it is inactive anyway (seen = 0)."""
MODE_NAMES: dict[tuple[str, ...], str] = {("obstacle", "motion"): "A", ("motion", "obstacle"): "B"}
MODE_DESCRIPTIONS = {"A": "obstacle avoidance > motion", "B": "motion > obstacle avoidance"}


def _array(value) -> np.ndarray:
    """A float array of ``value``, or an empty one when it is ragged or not numeric."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return np.zeros(0)


# the name it had before the problem library moved under formulations/library/: problems keep their fingerprints
@fingerprinted_as("formulations.nsb_paper.Obstacle")
@dataclass(frozen=True)
class Obstacle:
    """A point obstacle at position_m + velocity_mps * t (metres, seconds)."""

    position_m: tuple[float, float]
    velocity_mps: tuple[float, float] = (0.0, 0.0)

    def at(self, t_s: float) -> np.ndarray:
        return np.asarray(self.position_m, float) + t_s * np.asarray(self.velocity_mps, float)


@dataclass(frozen=True)
class NsbParams:
    """Scenario parameters; defaults are the paper's (Table 1, eqs. 21-24) plus our documented choices."""

    lambda_a: float = 15.0
    lambda_b: float = 13.0
    safe_distance_m: float = 1.0
    horizon_s: float = 3.0
    n_intervals: int = 60
    t_final_s: float = 12.0
    tracking_weight: float | tuple[float, ...] = 1.0  # K_i, one for all or one per robot
    slack_weight: float | tuple[float, ...] = 100.0  # P_i
    sensing_radius_m: float = 1.5
    preference_weight: float = 1e-3  # mode cost of A while no obstacle is sensed (1/s)
    predictor: str = "static"  # or "constant_velocity"
    integrator: str = "euler"
    starts_m: tuple[tuple[float, float], ...] = ((0.0, 1.0), (-5.0, 1.0), (0.0, -4.0))
    reference_offsets_m: tuple[tuple[float, float], ...] = ((1.0, 1.0), (-4.0, 1.0), (1.0, -4.0))
    reference_speed_mps: float = 1.9  # per axis, eqs. (21)-(23) with the 0.9 read as 1.9
    obstacles: tuple[Obstacle, ...] = (Obstacle((10.0, 10.5)), Obstacle((8.0, 12.5)), Obstacle((16.0, 11.5)))
    moving_obstacle: Obstacle | None = None  # replaces obstacles[0]; nsb_dynamic: eq. (24)

    def __post_init__(self) -> None:
        """Every field checked by name: bad values fail here, not inside CasADi or numpy."""

        def positive(name: str, allow_zero: bool = False) -> None:
            value = getattr(self, name)
            values = np.atleast_1d(np.asarray(value, dtype=float))
            ok = np.isfinite(values).all() and ((values >= 0).all() if allow_zero else (values > 0).all())
            if not ok:
                raise ProblemError(f"{name}: must be finite and {'>= 0' if allow_zero else '> 0'}, got {value!r}")

        for name in (
            "lambda_a",
            "lambda_b",
            "safe_distance_m",
            "horizon_s",
            "t_final_s",
            "sensing_radius_m",
            "reference_speed_mps",
        ):
            positive(name)
        for name in ("tracking_weight", "slack_weight", "preference_weight"):
            positive(name, allow_zero=True)
        if (
            isinstance(self.n_intervals, bool)
            or not isinstance(self.n_intervals, (int, np.integer))
            or self.n_intervals < 1
        ):
            raise ProblemError(f"n_intervals: must be an integer >= 1, got {self.n_intervals!r}")
        n = len(self.starts_m)
        for name in ("starts_m", "reference_offsets_m"):
            arr = _array(getattr(self, name))
            if arr.shape != (n, 2) or not np.isfinite(arr).all():
                raise ProblemError(f"{name}: expected {n} finite (x, y) pairs in metres, got {getattr(self, name)!r}")
        if n < 1:
            raise ProblemError("starts_m: at least one robot is required")
        for name in ("tracking_weight", "slack_weight"):
            if np.ndim(getattr(self, name)) and len(getattr(self, name)) != n:
                raise ProblemError(
                    f"{name}: expected a scalar or one value per robot ({n}), got {getattr(self, name)!r}"
                )
        for k, obstacle in enumerate((*self.obstacles, *([self.moving_obstacle] if self.moving_obstacle else []))):
            for part in ("position_m", "velocity_mps"):
                arr = _array(getattr(obstacle, part))
                if arr.shape != (2,) or not np.isfinite(arr).all():
                    raise ProblemError(
                        f"obstacles[{k}].{part}: expected a finite (x, y) pair, got {getattr(obstacle, part)!r}"
                    )
        if self.predictor not in ("static", "constant_velocity"):
            raise ProblemError(f"predictor: unknown predictor {self.predictor!r} (known: static, constant_velocity)")

    def per_robot(self, name: str) -> list[float]:
        """A weight as one value per robot (K_i, P_i may be given as a scalar or per robot)."""
        value = getattr(self, name)
        return [float(v) for v in value] if np.ndim(value) else [float(value)] * len(self.starts_m)


MOVING_OBSTACLE = Obstacle((10.0, 0.0), (0.0, 2.14))
"""Eq. (24): (10, 2.14 t) m, replacing robot 1's static obstacle in ``nsb_dynamic``."""


# the name it had before the problem library moved under formulations/library/: problems keep their fingerprints
@fingerprinted_as("formulations.nsb_paper.NsbWorld")
class NsbWorld:
    """Obstacles in the world and the robots' sensors (the problem's Environment)."""

    def __init__(self, obstacles: Sequence[Obstacle], n_robots: int, sensing_radius_m: float, predictor: str):
        if predictor not in ("static", "constant_velocity"):
            raise ProblemError(f"predictor: unknown predictor {predictor!r} (known: static, constant_velocity)")
        if not sensing_radius_m > 0:
            raise ProblemError(f"sensing_radius_m: must be > 0, got {sensing_radius_m!r}")
        self.obstacles = tuple(obstacles)
        self.n_robots = n_robots
        self.sensing_radius_m = sensing_radius_m
        self.predictor = predictor
        self._start_m = np.array([o.position_m for o in self.obstacles], float).reshape(-1, 2)
        self._velocity_mps = np.array([o.velocity_mps for o in self.obstacles], float).reshape(-1, 2)

    def positions(self, t_s: float) -> np.ndarray:
        """True obstacle positions at t, shape (n_obstacles, 2) (each :meth:`Obstacle.at`)."""
        return self._start_m + t_s * self._velocity_mps

    def _sense(self, t_s: float, x: np.ndarray, radius_m: float, memory: dict | None) -> np.ndarray:
        """Per robot: the closest obstacle within ``radius_m`` (the first of equals), all robots at once."""
        obstacles = self.positions(t_s)
        robots = x[: 2 * self.n_robots].reshape(self.n_robots, 2)
        p = np.zeros((self.n_robots, len(PARAMS_PER_ROBOT)))
        p[:, 0], p[:, 1], p[:, 5] = robots[:, 0] + UNSEEN_OFFSET_M, robots[:, 1], t_s
        if not len(obstacles):
            return p.reshape(-1)
        dist = np.linalg.norm(obstacles[None, :, :] - robots[:, None, :], axis=2)
        seen = dist <= radius_m
        nearest = np.where(seen, dist, np.inf).argmin(axis=1)
        for i in np.flatnonzero(seen.any(axis=1)).tolist():
            k = int(nearest[i])
            velocity = np.zeros(2)
            if memory is not None and self.predictor == "constant_velocity":
                previous = memory.get((i, k))
                if previous is not None and t_s > previous[0]:
                    velocity = (obstacles[k] - previous[1]) / (t_s - previous[0])
                memory[(i, k)] = (t_s, obstacles[k].copy())
            p[i] = [*obstacles[k], *velocity, 1.0, t_s]
        return p.reshape(-1)

    def measure(self, t_s: float, x: np.ndarray, memory: dict) -> np.ndarray:
        """What the controller sees: the closest obstacle within the sensing radius, per robot."""
        return self._sense(t_s, np.asarray(x, float), self.sensing_radius_m, memory)

    def truth(self, t_s: float, x: np.ndarray) -> np.ndarray:
        """The nearest obstacle of each robot, wherever it is (for the metrics)."""
        return self._sense(t_s, np.asarray(x, float), np.inf, None)


_SOFT_CALLS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Each problem's soft constraints as a :class:`~formulations.integrators.NumericCall` (the rule
runs once per sample)."""


# the name it had before the problem library moved under formulations/library/: problems keep their fingerprints
@fingerprinted_as("formulations.nsb_paper.logic_rule")
def logic_rule(problem: Problem, x: np.ndarray, p: np.ndarray, t_s: float) -> np.ndarray:
    """The paper's rule: mode A if the closest sensed obstacle is nearer than d, else B.

    Read off the problem's own soft safe-distance constraint g_i = seen_i (||p_i - p_O|| - d):
    g_i < 0 exactly when a sensed obstacle is nearer than d.
    """
    call = _SOFT_CALLS.get(problem)
    if call is None:
        call = _SOFT_CALLS[problem] = NumericCall(problem.soft_constraint_function)
    g = call(x, problem.u_init, p, t_s)[0]
    a, b = problem.mode_index("A"), problem.mode_index("B")
    return np.where(g < 0.0, a, b)


def build(scenario: str = "nsb_static", params: NsbParams | None = None, **overrides) -> Problem:
    """The paper's problem for ``scenario`` (``nsb_static`` or ``nsb_dynamic``).

    ``overrides`` replace fields of :class:`NsbParams` (e.g. ``slack_weight=1000``, or
    ``moving_obstacle=Obstacle((10, 0), (0, 1.5))`` for a slower eq. (24)). An unknown field is a
    ValueError naming it.
    """
    if scenario == "nsb_dynamic":
        overrides.setdefault("moving_obstacle", MOVING_OBSTACLE)
    elif scenario != "nsb_static":
        raise ProblemError(f"scenario: unknown NSB paper scenario {scenario!r} (known: nsb_static, nsb_dynamic)")
    return build_from_params(_params(params or NsbParams(), overrides), name="nsb", scenario=scenario)


ENCOUNTER = NsbParams(
    starts_m=((9.0, 9.4),),
    reference_offsets_m=((1.0 + 1.9 * 4.5, 1.0 + 1.9 * 4.5),),
    obstacles=(Obstacle((10.0, 10.5)),),
    n_intervals=20,
    horizon_s=1.0,
    t_final_s=1.0,
)
"""Robot 1 of the paper at t = 4.5 s, 1.1 m before its obstacle, as a small open-loop OCP (t shifted to 0)."""


@builder("nsb", "one robot 1.1 m before its obstacle, N = 20 over 1 s (open-loop instance)")
@keyword_options(NsbParams, **{f.name: getattr(ENCOUNTER, f.name) for f in fields(NsbParams)})
def build_encounter(**overrides) -> Problem:
    """``nsb_encounter``: one robot meeting its obstacle; an open-loop instance for exact MIOCP solvers."""
    return build_from_params(_params(ENCOUNTER, overrides), name="nsb", scenario="nsb_encounter")


@builder("nsb", "Chen et al. 2020: 3 robots, static obstacles (Figs. 4-7)")
@keyword_options(NsbParams)
def nsb_static(**overrides) -> Problem:
    """``nsb_static``: the paper's three robots and static obstacles (options: :class:`NsbParams` fields)."""
    return build("nsb_static", **overrides)


@builder("nsb", "Chen et al. 2020: robot 1's obstacle moves at 2.14 m/s (eq. 24, Figs. 8-12)")
@keyword_options(NsbParams, moving_obstacle=MOVING_OBSTACLE)
def nsb_dynamic(**overrides) -> Problem:
    """``nsb_dynamic``: robot 1's obstacle moves (eq. 24) (options: :class:`NsbParams` fields)."""
    return build("nsb_dynamic", **overrides)


def _params(base: NsbParams, overrides: dict) -> NsbParams:
    known = {f.name for f in fields(NsbParams)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ProblemError(f"{unknown[0]}: unknown NSB parameter (known: {', '.join(sorted(known))})")
    return replace(base, **overrides)


@dataclass(frozen=True)
class _PaperRobot:
    """Robot i's share of the paper's problem: its modes, cost term, soft safe-distance row and outputs."""

    mode_dynamics: list[ca.SX]  # the full x' of each of its modes (zero outside its rows)
    mode_costs: list[ca.SX]
    group: ModeGroup
    agent: Agent
    cost: ca.SX  # K_i ||rho_d^i - p_i||^2
    soft_distance: ca.SX  # seen_i (||p_i - p_O^i|| - d)
    distance: ca.SX  # to the sensed obstacle, inf when none is sensed
    tracking: ca.SX  # ||rho_d^i - p_i||


def _paper_robot(i: int, params: NsbParams, x: ca.SX, p: ca.SX, t: ca.SX) -> _PaperRobot:
    """Robot i's tasks (obstacle avoidance, motion; eqs. 15-18), its two composite modes and its terms."""
    n, k_par = len(params.starts_m), len(PARAMS_PER_ROBOT)
    pos = x[2 * i : 2 * i + 2]
    pi = p[k_par * i : k_par * (i + 1)]
    obstacle = pi[0:2] + pi[2:4] * (t - pi[5])
    seen = pi[4]
    reference = ca.vertcat(*(off + params.reference_speed_mps * t for off in params.reference_offsets_m[i]))
    tasks = [
        obstacle_task(pos, obstacle, params.safe_distance_m, params.lambda_a, activation=seen),
        motion_task(pos, reference, t, params.lambda_b),
    ]
    mode_dynamics, mode_costs, names = [], [], []
    for order, velocity in composite_tasks(tasks):
        field_i = ca.SX.zeros(2 * n)
        field_i[2 * i : 2 * i + 2] = velocity
        mode_dynamics.append(field_i)
        names.append(MODE_NAMES[order])
        mode_costs.append(params.preference_weight * (1 - seen) if names[-1] == "A" else ca.SX(0.0))
    error = reference - pos
    dist = distance(pos, obstacle)
    return _PaperRobot(
        mode_dynamics=mode_dynamics,
        mode_costs=mode_costs,
        group=ModeGroup(f"robot{i + 1}", tuple(names), tuple(MODE_DESCRIPTIONS[m] for m in names)),
        agent=Agent(f"robot{i + 1}", (2 * i, 2 * i + 1), i, tuple(range(k_par * i, k_par * (i + 1)))),
        cost=params.per_robot("tracking_weight")[i] * ca.dot(error, error),
        soft_distance=seen * (dist - params.safe_distance_m),
        distance=ca.if_else(seen > 0.5, dist, ca.inf),  # no obstacle: infinitely far
        tracking=ca.norm_2(error),
    )


def _paper_terms(params: NsbParams, robots: Sequence[_PaperRobot]) -> dict[str, Any]:
    """The Problem's costs (eq. 10, with the dt-weighted terminal node of eq. 12a), soft constraint and outputs."""
    cost: ca.SX | float = 0
    for robot in robots:
        cost = cost + robot.cost
    dt_s = params.horizon_s / params.n_intervals
    safe_distance = PathConstraint(
        "safe_distance",
        ca.vertcat(*[r.soft_distance for r in robots]),
        soft=True,
        slack_weight=params.per_robot("slack_weight"),
    )
    return {
        "stage_cost": cost,
        "terminal_cost": dt_s * cost,
        "mode_costs": [c for r in robots for c in r.mode_costs],
        "path_constraints": [safe_distance],
        "outputs": {
            "distance": ca.vertcat(*[r.distance for r in robots]),
            "tracking_error": ca.vertcat(*[r.tracking for r in robots]),
        },
    }


def _paper_obstacles(params: NsbParams) -> tuple[Obstacle, ...]:
    """The world's obstacles: ``params.obstacles`` with the first replaced by the moving one, if any."""
    if params.moving_obstacle is not None:
        return (params.moving_obstacle, *params.obstacles[1:])
    return params.obstacles


def build_from_params(params: NsbParams, name: str = "nsb", scenario: str = "custom") -> Problem:
    """An NSB task-priority problem for any number of robots and obstacles, from ``params``."""
    n = len(params.starts_m)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n)
    w = ca.SX.sym("w", 2 * n)
    p = ca.SX.sym("p", len(PARAMS_PER_ROBOT) * n)
    robots = [_paper_robot(i, params, x, p, t) for i in range(n)]
    obstacles = _paper_obstacles(params)
    world = NsbWorld(obstacles, n, params.sensing_radius_m, params.predictor)
    x0 = np.asarray(params.starts_m, float).reshape(-1)
    return Problem(
        name=name,
        scenario=scenario,
        x=x,
        w=w,
        t=t,
        p=p,
        mode_dynamics=[f for r in robots for f in r.mode_dynamics],
        mode_groups=[r.group for r in robots],
        state_names=[f"robot{i + 1}_{c}_m" for i in range(n) for c in "xy"],
        parameter_names=[f"robot{i + 1}_{q}" for i in range(n) for q in PARAMS_PER_ROBOT],
        x0=x0,
        p_default=world.measure(0.0, x0, {}),
        horizon_s=params.horizon_s,
        n_intervals=params.n_intervals,
        **_paper_terms(params, robots),
        agents=[r.agent for r in robots],
        rule=logic_rule,
        environment=world,
        settings=ScenarioSettings(Discretisation(params.integrator), PlantSimulation("euler", 1), params.t_final_s),
        description=__doc__.split("\n")[0],
        metadata={
            "params": params,
            "safe_distance_m": params.safe_distance_m,
            "obstacles": [(o.position_m, o.velocity_mps) for o in obstacles],
        },
    )
