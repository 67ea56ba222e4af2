"""NSB beyond the paper: many robots crossing a field, and a formation with h = 3 tasks.

Two scenario families, built from the NSB core (:mod:`formulations.nsb`) and the paper's problem
structure (:mod:`formulations.nsb_paper`: per-robot parameters, soft safe distance, eq. 10 cost):

- ``nsb_crossing_<n>``: n robots (any n >= 1; 3, 10, 30 registered) cross a field from west to east
  in parallel lanes, through seeded static obstacles and obstacles that move across the lanes.
  Each robot runs the paper's two tasks (motion, obstacle avoidance; M = 2 modes A and B) and
  senses the closest object within its sensing radius: an obstacle or, by default, another robot
  (``robots_as_obstacles``), whose measured position enters as a parameter. No task couples the
  robots' states, so the problem splits into one problem per robot (Remark 2; separability() is
  ""). ``robot_task=True`` (``nsb_crossing_h3_<n>``; 3 and 10 registered) instead adds the
  inter-robot collision-avoidance task on the neighbour's *state* (h = 3, M = 6 per robot): the
  robots are coupled and solved centralized.
- ``nsb_formation``: four robots in a rigid square formation whose centroid follows a reference
  past static and moving obstacles, with three team tasks (obstacle avoidance, rigid formation,
  centroid; h = 3, M = 6 composite tasks, Antonelli et al. 2009). The formation and centroid tasks
  couple every robot, so the priority order is a team decision: one mode group for the team, and
  the problem is centralized.

Sensing: at every sample each robot measures the objects within ``sensing_radius_m``, with
Gaussian position noise of ``noise_std_m`` per axis drawn from a generator seeded by
(``noise_seed``, sample time): the same run gives the same noise, and it does not depend on how
often measure is called. The MPC predicts a sensed object standing still (the paper) or moving at
the velocity estimated from the robot's last two measurements (``predictor="constant_velocity"``,
history kept in the run's memory).

Mode costs: composite tasks can coincide (all of them while nothing is sensed; in the formation
"formation > centroid > obstacle" and "centroid > formation > obstacle" always, since those two tasks
span the whole configuration space and the formation is invariant to translation). A tie-break
cost of ``preference_weight * rank / (M - 1)`` per second, rank the mode's place in the
supervisor's preference order (safe mode first), makes every backend pick the same representative
(1e-3 by default, as the paper scenarios' preference for B).

Logic baseline: :class:`formulations.nsb_supervisor.FiniteStateSupervisor` from the problem's own
clearances (``rule="fsm"``, default), or the paper's stateless rule for h = 2 (``rule="paper"``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import casadi as ca
import numpy as np

from .nsb import (
    centroid_task,
    clik_task,
    collision_task,
    composite_tasks,
    distance,
    formation_task,
    motion_task,
    obstacle_task,
)
from . import limits
from .limits import check_count
from .nsb_paper import MODE_NAMES as PAPER_MODE_NAMES
from .nsb_paper import PARAMS_PER_ROBOT, UNSEEN_OFFSET_M, Obstacle, logic_rule
from .nsb_supervisor import FiniteStateSupervisor, Threat, threat_function
from .problem import Agent, ModeGroup, PathConstraint, Problem, ProblemError
from .registry import builder, keyword_options

PREDICTORS = ("static", "constant_velocity")
RULES = ("fsm", "paper")
TASK_INITIALS = {"obstacle": "O", "robot": "R", "motion": "M", "formation": "F", "centroid": "C"}
TASK_TITLES = {"obstacle": "obstacle avoidance", "robot": "robot avoidance", "motion": "motion",
               "formation": "formation", "centroid": "centroid"}
NEIGHBOUR_PARAMS = ("neighbour_seen", "neighbour_parked_x_m", "neighbour_parked_y_m")
"""After the paper's six parameters, h = 3 crossing robots get these and a one-hot neighbour index.

With no neighbour sensed the task's "neighbour" is parked UNSEEN_OFFSET_M from the robot (as an
unsensed obstacle is), so that its Jacobian stays defined; the task is inactive anyway."""


# ----------------------------------------------------------------------------- validation helpers


def _check_positive(obj, names: Sequence[str], allow_zero: bool = False) -> None:
    """Each named field is a finite number > 0 (or >= 0); anything else is a ProblemError naming it."""
    for name in names:
        value = getattr(obj, name)
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
        ok = ok and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
        if not ok:
            raise ProblemError(f"{name}: must be finite and {'>= 0' if allow_zero else '> 0'}, got {value!r}")


def _check_bool(obj, names: Sequence[str]) -> None:
    for name in names:
        if not isinstance(getattr(obj, name), bool):
            raise ProblemError(f"{name}: must be True or False, got {getattr(obj, name)!r}")


def _check_int(name: str, value, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ProblemError(f"{name}: must be an integer >= {minimum}, got {value!r}")


def _check_obstacles(obstacles: Sequence[Obstacle], name: str = "obstacles") -> None:
    check_count(f"{name} (count)", len(obstacles), limits.MAX_OBSTACLES, "MAX_OBSTACLES")
    for k, obstacle in enumerate(obstacles):
        if not isinstance(obstacle, Obstacle):
            raise ProblemError(f"{name}[{k}]: expected an Obstacle, got {type(obstacle).__name__}")
        for part in ("position_m", "velocity_mps"):
            try:
                arr = np.asarray(getattr(obstacle, part), dtype=float)
            except (TypeError, ValueError):
                arr = np.zeros(0)
            if arr.shape != (2,) or not np.isfinite(arr).all():
                raise ProblemError(f"{name}[{k}].{part}: expected a finite (x, y) pair, got {getattr(obstacle, part)!r}")


def _replace(base, overrides: dict):
    """``base`` with some fields replaced; an unknown field is a ProblemError naming it."""
    known = {f.name for f in fields(base)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ProblemError(f"{unknown[0]}: unknown parameter of {type(base).__name__} (known: {', '.join(sorted(known))})")
    return replace(base, **overrides)


# ----------------------------------------------------------------------------- the world and its sensors


class FieldWorld:
    """Obstacles moving on straight lines, and every robot's range sensor (the problem's Environment).

    Parameters per robot: the paper's six (closest sensed object's position, velocity estimate,
    seen flag, measurement time); with ``neighbour_slots`` also NEIGHBOUR_PARAMS and a one-hot
    index of the closest sensed robot (n values). With ``team_selection`` the vector ends with a
    one-hot index of the robot whose sensed obstacle is closest (the formation's obstacle task;
    robot 1 when nothing is sensed, so that the task's Jacobian is never zero).
    """

    def __init__(self, obstacles: Sequence[Obstacle], n_robots: int, sensing_radius_m: float,
                 predictor: str = "static", noise_std_m: float = 0.0, noise_seed: int = 0,
                 robots_as_obstacles: bool = False, neighbour_slots: bool = False, team_selection: bool = False):
        if predictor not in PREDICTORS:
            raise ProblemError(f"predictor: unknown predictor {predictor!r} (known: {', '.join(PREDICTORS)})")
        if not (np.isfinite(sensing_radius_m) and sensing_radius_m > 0):
            raise ProblemError(f"sensing_radius_m: must be finite and > 0, got {sensing_radius_m!r}")
        if not (np.isfinite(noise_std_m) and noise_std_m >= 0):
            raise ProblemError(f"noise_std_m: must be finite and >= 0, got {noise_std_m!r}")
        _check_int("noise_seed", noise_seed, 0)
        _check_int("n_robots", n_robots, 1)
        _check_obstacles(obstacles)
        self.obstacles = tuple(obstacles)
        self.n_robots = int(n_robots)
        self.sensing_radius_m = float(sensing_radius_m)
        self.predictor = predictor
        self.noise_std_m = float(noise_std_m)
        self.noise_seed = int(noise_seed)
        self.robots_as_obstacles = bool(robots_as_obstacles)
        self.neighbour_slots = bool(neighbour_slots)
        self.team_selection = bool(team_selection)

    # -- layout of the parameter vector
    @property
    def params_per_robot(self) -> int:
        return len(PARAMS_PER_ROBOT) + ((len(NEIGHBOUR_PARAMS) + self.n_robots) if self.neighbour_slots else 0)

    @property
    def n_params(self) -> int:
        return self.n_robots * self.params_per_robot + (self.n_robots if self.team_selection else 0)

    def parameter_names(self) -> list[str]:
        n = self.n_robots
        per_robot = list(PARAMS_PER_ROBOT)
        if self.neighbour_slots:
            per_robot += [*NEIGHBOUR_PARAMS, *(f"neighbour_is_robot{j + 1}" for j in range(n))]
        names = [f"robot{i + 1}_{q}" for i in range(n) for q in per_robot]
        if self.team_selection:
            names += [f"team_obstacle_robot{i + 1}" for i in range(n)]
        return names

    def robot_parameters(self, i: int) -> tuple[int, ...]:
        """Indices of robot i's own parameters (its sensor), for Agent.parameters."""
        k = self.params_per_robot
        return tuple(range(k * i, k * (i + 1)))

    # -- the world
    def positions(self, t_s: float) -> np.ndarray:
        """True obstacle positions at t, shape (n_obstacles, 2)."""
        return np.array([o.at(t_s) for o in self.obstacles], float).reshape(-1, 2)

    def noise(self, t_s: float) -> np.ndarray:
        """Measurement noise of every robot's sensor on every object at t, shape (n_robots, n_objects, 2).

        Seeded by (noise_seed, t in microseconds): reproducible, independent of the call order.
        """
        n_objects = len(self.obstacles) + self.n_robots
        if self.noise_std_m == 0.0:
            return np.zeros((self.n_robots, n_objects, 2))
        rng = np.random.default_rng([self.noise_seed, int(round(abs(t_s) * 1e6))])
        return self.noise_std_m * rng.standard_normal((self.n_robots, n_objects, 2))

    def _sense(self, t_s: float, x: np.ndarray, radius_m: float, memory: dict | None, noisy: bool) -> np.ndarray:
        n, n_obs = self.n_robots, len(self.obstacles)
        robots = np.asarray(x, float).reshape(n, 2)
        obstacles = self.positions(t_s)
        noise = self.noise(t_s) if noisy else np.zeros((n, n_obs + n, 2))
        k = len(PARAMS_PER_ROBOT)
        p = np.zeros((n, self.params_per_robot))
        closest_obstacle = np.full(n, np.inf)
        for i in range(n):
            others = [j for j in range(n) if j != i]
            candidates, keys = [obstacles + noise[i, :n_obs]], [("obstacle", m) for m in range(n_obs)]
            if self.robots_as_obstacles and others:
                candidates.append(robots[others] + noise[i, [n_obs + j for j in others]])
                keys += [("robot", j) for j in others]
            observed = np.vstack(candidates).reshape(-1, 2)
            dist = np.linalg.norm(observed - robots[i], axis=1) if len(observed) else np.zeros(0)
            seen = np.flatnonzero(dist <= radius_m)
            if seen.size == 0:
                p[i, :k] = [robots[i, 0] + UNSEEN_OFFSET_M, robots[i, 1], 0.0, 0.0, 0.0, t_s]
            else:
                m = int(seen[np.argmin(dist[seen])])
                closest_obstacle[i] = dist[m]
                velocity = np.zeros(2)
                if memory is not None and self.predictor == "constant_velocity":
                    previous = memory.get((i, keys[m]))
                    if previous is not None and t_s > previous[0]:
                        velocity = (observed[m] - previous[1]) / (t_s - previous[0])
                    memory[(i, keys[m])] = (t_s, observed[m].copy())
                p[i, :k] = [*observed[m], *velocity, 1.0, t_s]
            if self.neighbour_slots:
                near = np.zeros(0, dtype=int)
                if others:
                    observed_robots = robots[others] + noise[i, [n_obs + j for j in others]]
                    dist_r = np.linalg.norm(observed_robots - robots[i], axis=1)
                    near = np.flatnonzero(dist_r <= radius_m)
                k_hot = k + len(NEIGHBOUR_PARAMS)
                if near.size:
                    j = others[int(near[np.argmin(dist_r[near])])]
                    p[i, k] = 1.0
                    p[i, k_hot + j] = 1.0
                else:
                    p[i, k + 1: k + 3] = [robots[i, 0] + UNSEEN_OFFSET_M, robots[i, 1]]
        out = p.reshape(-1)
        if self.team_selection:
            selection = np.zeros(n)  # nothing sensed: robot 1, inactive anyway (its seen flag is 0)
            selection[int(np.argmin(closest_obstacle)) if np.isfinite(closest_obstacle).any() else 0] = 1.0
            out = np.concatenate([out, selection])
        return out

    def measure(self, t_s: float, x: np.ndarray, memory: dict) -> np.ndarray:
        """What the controllers see at t: per robot the closest sensed object (noisy), and so on."""
        return self._sense(t_s, x, self.sensing_radius_m, memory, noisy=True)

    def truth(self, t_s: float, x: np.ndarray) -> np.ndarray:
        """The nearest objects of every robot wherever they are, without noise (for the metrics)."""
        return self._sense(t_s, x, np.inf, None, noisy=False)


# ----------------------------------------------------------------------------- shared problem pieces


def mode_name(order: Sequence[str]) -> str:
    """A composite task's name: the initials of its tasks in priority order, e.g. ``OFC``."""
    return "".join(TASK_INITIALS[t] for t in order)


def mode_description(order: Sequence[str]) -> str:
    return " > ".join(TASK_TITLES[t] for t in order)


def preference_costs(names: Sequence[str], preference: Sequence[str], weight: float) -> list[ca.SX]:
    """Tie-break mode costs weight * rank / (M - 1): the modes in ``preference`` first, the rest after."""
    order = list(dict.fromkeys([*preference, *names]))
    scale = weight / max(len(names) - 1, 1)
    return [ca.SX(scale * order.index(name)) for name in names]


def _clearances_outputs(distances: list[ca.SX], seen: list[ca.SX]) -> ca.SX:
    """The ``distance`` output: the distance where something is sensed, +inf where not."""
    return ca.vertcat(*[ca.if_else(s > 0.5, d, ca.inf) for d, s in zip(distances, seen)])


# ----------------------------------------------------------------------------- crossing: generator


@dataclass(frozen=True)
class CrossingParams:
    """The crossing scenario: n robots, west to east in lanes, through static and moving obstacles.

    Robot i starts at (0, i * lane_spacing_m) and follows the reference (1 + speed t, y_i) (the
    paper's 1 m lead). Static obstacles: ``static_per_robot * n`` (at least one) uniform in the
    field x in [4, L - 4] m, y within the lanes, at least ``min_obstacle_gap_m`` apart. Moving
    obstacles: ``moving_per_robot * n`` (at least one), each on a vertical line x in [6, L - 6] m at
    a speed in ``moving_speed_mps`` (up or down), timed to be within the lanes when the robots reach
    its line. All drawn from ``seed``.
    """

    n_robots: int = 3
    seed: int = 0
    field_length_m: float = 24.0
    lane_spacing_m: float = 2.0
    speed_mps: float = 2.0
    static_per_robot: float = 1.0
    moving_per_robot: float = 0.2
    moving_speed_mps: tuple[float, float] = (0.8, 2.0)
    min_obstacle_gap_m: float = 3.0
    safe_distance_m: float = 1.0
    robot_safe_distance_m: float = 1.0
    sensing_radius_m: float = 1.5
    noise_std_m: float = 0.0
    noise_seed: int | None = None       # None: the layout seed
    robots_as_obstacles: bool = True    # h = 2: the other robots are sensed like obstacles
    robot_task: bool = False            # h = 3: inter-robot collision task on the neighbour's state
    projection: str = "nested"          # composition of h = 3 composites (nested eq. 5 or augmented)
    lambda_obstacle: float = 15.0
    lambda_motion: float = 13.0
    lambda_robot: float = 15.0
    tracking_weight: float = 1.0
    slack_weight: float = 100.0
    preference_weight: float = 1e-3
    predictor: str = "static"
    integrator: str = "euler"
    horizon_s: float = 2.0
    n_intervals: int = 40
    t_final_s: float = 12.0
    rule: str = "fsm"
    hysteresis_m: float = 0.2
    max_switches: int | None = 2

    def __post_init__(self) -> None:
        _check_int("n_robots", self.n_robots, 1)
        check_count("n_robots", self.n_robots, limits.MAX_ROBOTS, "MAX_ROBOTS")
        _check_int("seed", self.seed, 0)
        _check_bool(self, ("robots_as_obstacles", "robot_task"))
        if self.noise_seed is not None:
            _check_int("noise_seed", self.noise_seed, 0)
        _check_int("n_intervals", self.n_intervals, 1)
        if self.max_switches is not None:
            _check_int("max_switches", self.max_switches, 0)
        _check_positive(self, ("field_length_m", "lane_spacing_m", "speed_mps", "min_obstacle_gap_m", "safe_distance_m",
                               "robot_safe_distance_m", "sensing_radius_m", "lambda_obstacle", "lambda_motion",
                               "lambda_robot", "horizon_s", "t_final_s"))
        _check_positive(self, ("static_per_robot", "moving_per_robot", "noise_std_m", "tracking_weight", "slack_weight",
                               "preference_weight", "hysteresis_m"), allow_zero=True)
        check_count("obstacles ((static_per_robot + moving_per_robot) * n_robots)",
                    (self.static_per_robot + self.moving_per_robot) * self.n_robots, limits.MAX_OBSTACLES,
                    "MAX_OBSTACLES")
        speeds = np.asarray(self.moving_speed_mps, dtype=float) if np.ndim(self.moving_speed_mps) == 1 else np.zeros(0)
        if speeds.shape != (2,) or not np.isfinite(speeds).all() or not 0 < speeds[0] <= speeds[1]:
            raise ProblemError(f"moving_speed_mps: expected (low, high) with 0 < low <= high, got {self.moving_speed_mps!r}")
        if self.field_length_m < 14.0:
            raise ProblemError(f"field_length_m: must be >= 14 m (obstacles are placed 4-6 m from the edges), "
                               f"got {self.field_length_m!r}")
        if self.predictor not in PREDICTORS:
            raise ProblemError(f"predictor: unknown predictor {self.predictor!r} (known: {', '.join(PREDICTORS)})")
        if self.rule not in RULES:
            raise ProblemError(f"rule: unknown rule {self.rule!r} (known: {', '.join(RULES)})")
        if self.rule == "paper" and self.robot_task:
            raise ProblemError("rule: the paper's rule knows two tasks; with robot_task=True use rule='fsm'")
        if self.projection not in ("nested", "augmented"):
            raise ProblemError(f"projection: unknown projection {self.projection!r} (known: nested, augmented)")


@dataclass(frozen=True)
class CrossingLayout:
    """A generated crossing: starts and references of the robots, and the obstacles (metres, m/s)."""

    starts_m: tuple[tuple[float, float], ...]
    reference_starts_m: tuple[tuple[float, float], ...]
    reference_velocity_mps: tuple[float, float]
    static_obstacles: tuple[Obstacle, ...]
    moving_obstacles: tuple[Obstacle, ...]

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return (*self.static_obstacles, *self.moving_obstacles)

    def references(self, t_s: np.ndarray) -> np.ndarray:
        """Reference positions of every robot at the times t_s, shape (n_robots, len(t_s), 2)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        start = np.asarray(self.reference_starts_m, float)
        return start[:, None, :] + t[None, :, None] * np.asarray(self.reference_velocity_mps, float)


def generate_crossing(params: CrossingParams) -> CrossingLayout:
    """The seeded layout of a crossing (obstacle positions and timings from ``params.seed``)."""
    n, s, length = params.n_robots, params.lane_spacing_m, params.field_length_m
    rng = np.random.default_rng([params.seed, n])
    lanes = s * np.arange(n)
    y_low, y_high = -0.5 * s, lanes[-1] + 0.5 * s
    starts = tuple((0.0, float(y)) for y in lanes)
    n_static = max(1, int(round(params.static_per_robot * n)))
    static: list[np.ndarray] = []
    attempts = 0
    while len(static) < n_static:
        attempts += 1
        if attempts > 200 * n_static:
            raise ProblemError(f"static_per_robot: cannot place {n_static} obstacles {params.min_obstacle_gap_m} m "
                               f"apart in the field; lower static_per_robot or min_obstacle_gap_m")
        candidate = np.array([rng.uniform(4.0, length - 4.0), rng.uniform(y_low, y_high)])
        if all(np.linalg.norm(candidate - o) >= params.min_obstacle_gap_m for o in static):
            static.append(candidate)
    n_moving = max(1, int(round(params.moving_per_robot * n)))
    moving = []
    for _ in range(n_moving):
        x_line = rng.uniform(6.0, length - 6.0)
        speed = rng.uniform(*params.moving_speed_mps) * rng.choice([-1.0, 1.0])
        arrival_s = max(x_line - 1.0, 0.0) / params.speed_mps  # when the reference reaches the line
        y_meet = rng.uniform(y_low, y_high)
        moving.append(Obstacle((float(x_line), float(y_meet - speed * arrival_s)), (0.0, float(speed))))
    return CrossingLayout(
        starts_m=starts,
        reference_starts_m=tuple((1.0, float(y)) for y in lanes),
        reference_velocity_mps=(float(params.speed_mps), 0.0),
        static_obstacles=tuple(Obstacle((float(o[0]), float(o[1]))) for o in static),
        moving_obstacles=tuple(moving),
    )


# ----------------------------------------------------------------------------- crossing: problem


def build_crossing(n_robots: int = 3, params: CrossingParams | None = None, scenario: str | None = None,
                   **overrides) -> Problem:
    """``nsb_crossing_<n>``: n robots crossing the field (see :class:`CrossingParams` for the overrides)."""
    prm = _replace(params or CrossingParams(), {"n_robots": n_robots, **overrides})
    return build_crossing_from_params(prm, scenario or f"nsb_crossing_{prm.n_robots}")


@dataclass
class _CrossingRobot:
    """One robot's share of the crossing problem: its mode fields and names, cost, soft rows and outputs."""

    mode_dynamics: list
    names: list
    descriptions: list
    safe_field: ca.SX        # the field of its safe mode (for the FSM supervisor's approach test)
    cost: ca.SX
    soft_obstacle: ca.SX
    soft_robot: ca.SX | None
    d_obstacle: ca.SX
    seen: ca.SX
    tracking: ca.SX
    clearance: list          # obstacle (and neighbour) clearance
    threat_seen: list


def _crossing_robot(i: int, prm: CrossingParams, layout, world: FieldWorld, p: ca.SX, t: ca.SX,
                    positions: list, safe_mode: str) -> _CrossingRobot:
    """Robot i's tasks (obstacle, optional neighbour collision, motion), their composite modes and terms."""
    n, k_par, k6 = prm.n_robots, world.params_per_robot, len(PARAMS_PER_ROBOT)
    pos = positions[i]
    pi = p[k_par * i: k_par * (i + 1)]
    obstacle = pi[0:2] + pi[2:4] * (t - pi[5])
    seen = pi[4]
    reference = ca.DM(layout.reference_starts_m[i]) + ca.DM(layout.reference_velocity_mps) * t
    tasks = [obstacle_task(pos, obstacle, prm.safe_distance_m, prm.lambda_obstacle, activation=seen)]
    d_obstacle = distance(pos, obstacle)
    clearance, threat_seen, soft_robot = [d_obstacle - prm.safe_distance_m], [seen], None
    if prm.robot_task:
        neighbour_seen = pi[k6]
        k_hot = k6 + len(NEIGHBOUR_PARAMS)
        neighbour = sum((pi[k_hot + j] * positions[j] for j in range(n) if j != i), pi[k6 + 1: k6 + 3])
        tasks.append(collision_task(pos, neighbour, pos, prm.robot_safe_distance_m, prm.lambda_robot,
                                    activation=neighbour_seen))
        d_robot = distance(pos, neighbour)
        clearance.append(d_robot - prm.robot_safe_distance_m)
        threat_seen.append(neighbour_seen)
        soft_robot = neighbour_seen * (d_robot - prm.robot_safe_distance_m)
    tasks.append(motion_task(pos, reference, t, prm.lambda_motion))
    fields, names, descriptions, safe_field = [], [], [], ca.SX.zeros(2 * n)
    for order, velocity in composite_tasks(tasks, prm.projection):
        name = PAPER_MODE_NAMES[order] if len(tasks) == 2 else mode_name(order)
        field_i = ca.SX.zeros(2 * n)
        field_i[2 * i: 2 * i + 2] = velocity
        fields.append(field_i)
        names.append(name)
        descriptions.append(mode_description(order))
        if name == safe_mode:
            safe_field = safe_field + field_i
    error = reference - pos
    return _CrossingRobot(fields, names, descriptions, safe_field, prm.tracking_weight * ca.dot(error, error),
                          seen * (d_obstacle - prm.safe_distance_m), soft_robot, d_obstacle, seen,
                          ca.norm_2(error), clearance, threat_seen)


def build_crossing_from_params(prm: CrossingParams, scenario: str = "custom") -> Problem:
    """The crossing problem of ``prm``: per-robot mode groups, separable unless ``robot_task``."""
    layout = generate_crossing(prm)
    n = prm.n_robots
    world = FieldWorld(layout.obstacles, n, prm.sensing_radius_m, prm.predictor, prm.noise_std_m,
                       prm.seed if prm.noise_seed is None else prm.noise_seed,
                       robots_as_obstacles=prm.robots_as_obstacles and not prm.robot_task,
                       neighbour_slots=prm.robot_task)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n)
    p = ca.SX.sym("p", world.n_params)
    positions = [x[2 * i: 2 * i + 2] for i in range(n)]
    if prm.robot_task:
        safe_mode, threats = "MOR", (Threat("obstacle near", "ORM"), Threat("robot near", "ROM"))
    else:
        safe_mode, threats = "B", (Threat("obstacle near", "A"),)
    preference = (safe_mode, *(th.mode for th in threats))
    robots = [_crossing_robot(i, prm, layout, world, p, t, positions, safe_mode) for i in range(n)]
    mode_dynamics = [f for r in robots for f in r.mode_dynamics]
    mode_costs = [c for r in robots for c in preference_costs(r.names, preference, prm.preference_weight)]
    groups = [ModeGroup(f"robot{i + 1}", tuple(r.names), tuple(r.descriptions)) for i, r in enumerate(robots)]
    agents = [Agent(f"robot{i + 1}", (2 * i, 2 * i + 1), i, world.robot_parameters(i)) for i in range(n)]
    cost = sum((r.cost for r in robots), ca.SX(0))
    soft_obstacle = [r.soft_obstacle for r in robots]
    soft_robot = [r.soft_robot for r in robots if r.soft_robot is not None]
    distances, seen_all, tracking = [r.d_obstacle for r in robots], [r.seen for r in robots], [r.tracking for r in robots]
    clearance = [c for r in robots for c in r.clearance]
    threat_seen = [s_ for r in robots for s_ in r.threat_seen]
    safe_velocity = sum((r.safe_field for r in robots), ca.SX.zeros(2 * n))
    distance_out = _clearances_outputs(distances, seen_all)
    constraints = [PathConstraint("safe_distance", ca.vertcat(*soft_obstacle), soft=True, slack_weight=prm.slack_weight)]
    if prm.robot_task:
        robot_distance = [c + prm.robot_safe_distance_m for c in clearance[1::2]]
        distance_out = ca.vertcat(distance_out, _clearances_outputs(robot_distance, threat_seen[1::2]))
        constraints.append(PathConstraint("robot_distance", ca.vertcat(*soft_robot), soft=True,
                                          slack_weight=prm.slack_weight))
    if prm.rule == "paper":
        rule = logic_rule
    else:
        rule = FiniteStateSupervisor(safe_mode, threats, threat_function(
            x, p, t, ca.vertcat(*clearance), ca.vertcat(*threat_seen), safe_velocity), prm.hysteresis_m)
    dt = prm.horizon_s / prm.n_intervals
    x0 = np.asarray(layout.starts_m, float).reshape(-1)
    return Problem(
        name="nsb", scenario=scenario, x=x, w=ca.SX.sym("w", len(mode_dynamics)), t=t, p=p,
        mode_dynamics=mode_dynamics, mode_groups=groups,
        state_names=[f"robot{i + 1}_{c}_m" for i in range(n) for c in "xy"],
        parameter_names=world.parameter_names(), x0=x0, p_default=world.measure(0.0, x0, {}),
        horizon_s=prm.horizon_s, n_intervals=prm.n_intervals, t_final_s=prm.t_final_s,
        stage_cost=cost, terminal_cost=dt * cost, mode_costs=mode_costs, path_constraints=constraints,
        outputs={"distance": distance_out, "tracking_error": ca.vertcat(*tracking)},
        agents=agents, rule=rule, environment=world, integrator=prm.integrator,
        plant_integrator="euler", plant_substeps=1, max_switches=prm.max_switches,
        description=f"{n} robots crossing a field, h = {3 if prm.robot_task else 2} tasks "
                    f"(M = {6 if prm.robot_task else 2} modes per robot), seed {prm.seed}",
        metadata={"params": prm, "layout": layout, "safe_distance_m": prm.safe_distance_m,
                  "sensing_radius_m": prm.sensing_radius_m, "references": layout.references,
                  "obstacles": [(o.position_m, o.velocity_mps) for o in layout.obstacles],
                  "supervisor": rule},
    )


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
    centroid_weight: float = 1.0     # K of ||c_d - c||^2
    formation_weight: float = 1.0    # K_f of sum_i ||delta_i - (p_i - c)||^2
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
        gaps = [np.linalg.norm(a - b) for k, a in enumerate(offsets) for b in offsets[k + 1:]]
        if min(gaps) <= 0:
            raise ProblemError("offsets_m: two robots share a place in the formation")
        start = np.asarray(self.centroid_start_m, dtype=float) if np.ndim(self.centroid_start_m) == 1 else np.zeros(0)
        if start.shape != (2,) or not np.isfinite(start).all():
            raise ProblemError(f"centroid_start_m: expected a finite (x, y) pair, got {self.centroid_start_m!r}")
        _check_obstacles(self.obstacles)
        _check_int("noise_seed", self.noise_seed, 0)
        _check_int("n_intervals", self.n_intervals, 1)
        if self.max_switches is not None:
            _check_int("max_switches", self.max_switches, 0)
        _check_positive(self, ("speed_mps", "safe_distance_m", "sensing_radius_m", "lambda_obstacle", "lambda_formation",
                               "lambda_centroid", "horizon_s", "t_final_s"))
        _check_positive(self, ("noise_std_m", "centroid_weight", "formation_weight", "slack_weight", "preference_weight",
                               "hysteresis_m"), allow_zero=True)
        if self.predictor not in PREDICTORS:
            raise ProblemError(f"predictor: unknown predictor {self.predictor!r} (known: {', '.join(PREDICTORS)})")


FORMATION_SAFE_MODE = "FCO"
FORMATION_AVOID_MODE = "OFC"


def build_formation(params: FormationParams | None = None, scenario: str = "nsb_formation", **overrides) -> Problem:
    """``nsb_formation``: h = 3 team tasks, M = 6 team modes, centralized (see :class:`FormationParams`)."""
    prm = _replace(params or FormationParams(), overrides)
    offsets = np.asarray(prm.offsets_m, float) - np.asarray(prm.offsets_m, float).mean(axis=0)
    n = len(offsets)
    start = np.asarray(prm.centroid_start_m, float)
    world = FieldWorld(prm.obstacles, n, prm.sensing_radius_m, prm.predictor, prm.noise_std_m, prm.noise_seed,
                       team_selection=True)
    k_par = world.params_per_robot
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n)
    p = ca.SX.sym("p", world.n_params)
    positions = [x[2 * i: 2 * i + 2] for i in range(n)]
    selection = p[n * k_par:]
    obstacle_at, seen, dist = [], [], []
    for i in range(n):
        pi = p[k_par * i: k_par * (i + 1)]
        obstacle_at.append(pi[0:2] + pi[2:4] * (t - pi[5]))
        seen.append(pi[4])
        dist.append(distance(positions[i], obstacle_at[-1]))
    # the team's obstacle task serves the robot whose sensed obstacle is closest (one-hot selection)
    team_distance = sum((selection[i] * dist[i] for i in range(1, n)), selection[0] * dist[0])
    team_seen = sum((selection[i] * seen[i] for i in range(1, n)), selection[0] * seen[0])
    reference = ca.DM(start + [1.0, 0.0]) + ca.DM([prm.speed_mps, 0.0]) * t
    tasks = [clik_task("obstacle", team_distance, x, prm.safe_distance_m, 0.0, prm.lambda_obstacle, team_seen),
             formation_task(positions, x, offsets, prm.lambda_formation),
             centroid_task(positions, x, reference, t, prm.lambda_centroid)]
    names, descriptions, mode_dynamics, safe_velocity = [], [], [], None
    for order, velocity in composite_tasks(tasks, "augmented"):
        names.append(mode_name(order))
        descriptions.append(mode_description(order))
        mode_dynamics.append(velocity)
        if names[-1] == FORMATION_SAFE_MODE:
            safe_velocity = velocity
    stacked = ca.cse(ca.vertcat(*mode_dynamics))  # one graph: the modes share their projections
    mode_dynamics = [stacked[2 * n * j: 2 * n * (j + 1)] for j in range(len(names))]
    c = sum(positions[1:], positions[0]) / n
    centroid_error = reference - c
    formation_error = ca.vertcat(*[ca.DM(offsets[i]) - (positions[i] - c) for i in range(n)])
    cost = prm.centroid_weight * ca.dot(centroid_error, centroid_error) \
        + prm.formation_weight * ca.dot(formation_error, formation_error)
    robot_tracking = [ca.norm_2(reference + ca.DM(offsets[i]) - positions[i]) for i in range(n)]
    rule = FiniteStateSupervisor(FORMATION_SAFE_MODE, (Threat("obstacle near", FORMATION_AVOID_MODE),), threat_function(
        x, p, t, team_distance - prm.safe_distance_m, team_seen, safe_velocity), prm.hysteresis_m)
    dt = prm.horizon_s / prm.n_intervals
    x0 = (start + offsets).reshape(-1)
    speed, lead = prm.speed_mps, start + [1.0, 0.0]

    def references(t_s: np.ndarray) -> np.ndarray:
        t_arr = np.atleast_1d(np.asarray(t_s, float))
        centre = lead + t_arr[:, None] * np.array([speed, 0.0])
        return centre[None, :, :] + offsets[:, None, :]

    return Problem(
        name="nsb", scenario=scenario, x=x, w=ca.SX.sym("w", len(names)), t=t, p=p,
        mode_dynamics=mode_dynamics, mode_groups=[ModeGroup("team", tuple(names), tuple(descriptions))],
        state_names=[f"robot{i + 1}_{c}_m" for i in range(n) for c in "xy"],
        parameter_names=world.parameter_names(), x0=x0, p_default=world.measure(0.0, x0, {}),
        horizon_s=prm.horizon_s, n_intervals=prm.n_intervals, t_final_s=prm.t_final_s,
        stage_cost=cost, terminal_cost=dt * cost,
        mode_costs=preference_costs(names, (FORMATION_SAFE_MODE, FORMATION_AVOID_MODE), prm.preference_weight),
        path_constraints=[PathConstraint("safe_distance", ca.vertcat(*[s * (d - prm.safe_distance_m) for s, d in zip(seen, dist)]),
                                         soft=True, slack_weight=prm.slack_weight)],
        outputs={"distance": _clearances_outputs(dist, seen), "tracking_error": ca.vertcat(*robot_tracking),
                 "centroid_error": ca.norm_2(centroid_error), "formation_error": ca.norm_2(formation_error)},
        agents=[Agent(f"robot{i + 1}", (2 * i, 2 * i + 1), 0, world.robot_parameters(i)) for i in range(n)],
        rule=rule, environment=world, integrator=prm.integrator, plant_integrator="euler", plant_substeps=1,
        max_switches=prm.max_switches,
        description=f"{n} robots in a rigid formation, h = 3 team tasks (obstacle, formation, centroid), M = 6 modes",
        metadata={"params": prm, "safe_distance_m": prm.safe_distance_m, "sensing_radius_m": prm.sensing_radius_m,
                  "references": references, "obstacles": [(o.position_m, o.velocity_mps) for o in prm.obstacles],
                  "supervisor": rule},
    )


@builder("nsb", "{n_robots} robots crossing a field through seeded static and moving obstacles, h = 2 "
         "(M = 2 per robot), separable per robot", instances=(3, 10, 30))
@keyword_options(CrossingParams, exclude=("robot_task",))
def nsb_crossing(**overrides) -> Problem:
    """``nsb_crossing_<n_robots>``: n robots crossing the field, h = 2 (options: :class:`CrossingParams` fields)."""
    return build_crossing(**overrides)


@builder("nsb", "{n_robots} robots crossing a field, h = 3 with inter-robot collision avoidance "
         "(M = 6 per robot), centralized", instances=(3, 10))
@keyword_options(CrossingParams, exclude=("robot_task",))
def nsb_crossing_h3(**overrides) -> Problem:
    """``nsb_crossing_h3_<n_robots>``: the crossing with the inter-robot collision task, h = 3."""
    n_robots = overrides.pop("n_robots", CrossingParams.n_robots)
    return build_crossing(n_robots, scenario=f"nsb_crossing_h3_{n_robots}", robot_task=True, **overrides)


@builder("nsb", "4 robots in a rigid square formation past static and moving obstacles: h = 3 team tasks "
         "(obstacle, formation, centroid), M = 6, centralized")
@keyword_options(FormationParams)
def nsb_formation(**overrides) -> Problem:
    """``nsb_formation`` (options: :class:`FormationParams` fields)."""
    return build_formation(**overrides)


__all__ = ["CrossingLayout", "CrossingParams", "FieldWorld", "FormationParams", "build_crossing",
           "build_crossing_from_params", "build_formation", "generate_crossing", "nsb_crossing", "nsb_crossing_h3",
           "nsb_formation"]
