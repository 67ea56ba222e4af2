"""``nsb_crossing_<n>``: n robots crossing a field in lanes through seeded static and moving obstacles
(the generator :func:`generate_crossing` and the problem :func:`build_crossing`); h = 2 per robot, or
h = 3 with the inter-robot collision task. See :mod:`formulations.library.nsb.extended`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ... import limits
from ...limits import check_count
from ...nsb import collision_task, composite_tasks, distance, motion_task, obstacle_task
from ...nsb_supervisor import FiniteStateSupervisor, Threat, threat_function
from ...problem import Agent, ModeGroup, PathConstraint, Problem, ProblemError, RuleSupervisor
from ...settings import Discretisation, PlantSimulation, ScenarioSettings
from .field import (
    NEIGHBOUR_PARAMS,
    PREDICTORS,
    RULES,
    FieldWorld,
    ReferenceRun,
    check_bool,
    check_grid,
    check_int,
    check_positive,
    clearances_outputs,
    mode_description,
    mode_name,
    preference_costs,
    reference_run,
    with_overrides,
)
from .paper import MODE_NAMES as PAPER_MODE_NAMES
from .paper import PARAMS_PER_ROBOT, Obstacle, logic_rule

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

    Avoidable by construction (d = safe_distance_m, v = speed_mps, v_O = the largest moving speed,
    lambda = lambda_obstacle, dt = horizon_s / n_intervals the sample time, tol = avoid_tolerance_m):

    - Reaction distance. With the obstacle task on top the clearance error e = d - ||p - p_O||
      obeys e' = -lambda e + v_r (eq. 18; v_r the approach speed of the object, which the task does
      not feed forward). A supervisor sees an object at most one sample late and the task needs
      one time constant 1 / lambda to take over the approach, both at the closing speed v + v_O:
      the sensing radius defaults to d + (v + v_O) (dt + 1 / lambda) (1.32 m at the defaults).
    - Moving obstacles. An object approaching at v_r leaves the steady error v_r / lambda: with
      ``require_avoidable`` the moving speeds are at most lambda * tol (0.75 m/s at the defaults).
    - No head-on obstacles. An object on a robot's path is the saddle of mode A (eq. 19): the
      motion task's component along the circle, about v b / d at lateral offset b, vanishes, the
      robot stalls on the circle while its reference runs away, and leaves it with a catch-up of
      many times v (at b = 0 it never leaves). Static obstacles, and moving ones when the
      references reach their line, are at least ``head_on_offset_m`` from every lane's axis.
    - Reference check. The layout is simulated without noise under a reference supervisor that
      sees what the robots see (the closest object within the sensing radius, predicted static)
      and puts obstacle avoidance on top only when one sample of motion-first would take the
      robot inside d. Every clearance (to obstacles, and to robots with ``robots_as_obstacles``)
      must stay above -tol until the references leave the field (field_length_m / speed_mps),
      at the samples dt (so a layout is drawn for its sample time).
      Obstacles near a robot that fails are redrawn from the seed's stream until none fails
      (``require_avoidable``); otherwise the layout is kept and labelled (``CrossingLayout.avoidable``).
      The check uses the h = 2 robots for the h = 3 crossings too (the same layout).
    """

    n_robots: int = 3
    seed: int = 0
    field_length_m: float = 24.0
    lane_spacing_m: float = 2.0
    speed_mps: float = 2.0
    static_per_robot: float = 1.0
    moving_per_robot: float = 0.2
    moving_speed_mps: tuple[float, float] = (0.3, 0.75)
    min_obstacle_gap_m: float = 3.0
    head_on_offset_m: float = 0.2
    safe_distance_m: float = 1.0
    robot_safe_distance_m: float = 1.0
    sensing_radius_m: float | None = None  # None: d + reaction distance (docstring)
    noise_std_m: float = 0.0
    noise_seed: int | None = None  # None: the layout seed
    robots_as_obstacles: bool = True  # h = 2: the other robots are sensed like obstacles
    robot_task: bool = False  # h = 3: inter-robot collision task on the neighbour's state
    projection: str = "nested"  # composition of h = 3 composites (nested eq. 5 or augmented)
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
    avoid_tolerance_m: float = 0.05
    require_avoidable: bool = True

    def __post_init__(self) -> None:
        check_int("n_robots", self.n_robots, 1)
        check_count("n_robots", self.n_robots, limits.MAX_ROBOTS, "MAX_ROBOTS")
        check_int("seed", self.seed, 0)
        check_bool(self, ("robots_as_obstacles", "robot_task", "require_avoidable"))
        if self.noise_seed is not None:
            check_int("noise_seed", self.noise_seed, 0)
        check_grid(self.n_intervals, self.max_switches)
        check_positive(
            self,
            (
                "field_length_m",
                "lane_spacing_m",
                "speed_mps",
                "min_obstacle_gap_m",
                "safe_distance_m",
                "robot_safe_distance_m",
                "lambda_obstacle",
                "lambda_motion",
                "lambda_robot",
                "horizon_s",
                "t_final_s",
                "avoid_tolerance_m",
            ),
        )
        if self.sensing_radius_m is not None:
            check_positive(self, ("sensing_radius_m",))
        check_positive(
            self,
            (
                "static_per_robot",
                "moving_per_robot",
                "noise_std_m",
                "tracking_weight",
                "slack_weight",
                "preference_weight",
                "hysteresis_m",
                "head_on_offset_m",
            ),
            allow_zero=True,
        )
        if self.head_on_offset_m >= 0.5 * self.lane_spacing_m:
            raise ProblemError(
                f"head_on_offset_m: must be below half the lane spacing ({0.5 * self.lane_spacing_m:g} m), "
                f"got {self.head_on_offset_m!r}"
            )
        check_count(
            "obstacles ((static_per_robot + moving_per_robot) * n_robots)",
            (self.static_per_robot + self.moving_per_robot) * self.n_robots,
            limits.MAX_OBSTACLES,
            "MAX_OBSTACLES",
        )
        self._check_moving_speeds()
        if self.field_length_m < 14.0:
            raise ProblemError(
                f"field_length_m: must be >= 14 m (obstacles are placed 4-6 m from the edges), "
                f"got {self.field_length_m!r}"
            )
        if self.predictor not in PREDICTORS:
            raise ProblemError(f"predictor: unknown predictor {self.predictor!r} (known: {', '.join(PREDICTORS)})")
        if self.rule not in RULES:
            raise ProblemError(f"rule: unknown rule {self.rule!r} (known: {', '.join(RULES)})")
        if self.rule == "paper" and self.robot_task:
            raise ProblemError("rule: the paper's rule knows two tasks; with robot_task=True use rule='fsm'")
        if self.projection not in ("nested", "augmented"):
            raise ProblemError(f"projection: unknown projection {self.projection!r} (known: nested, augmented)")

    def _check_moving_speeds(self) -> None:
        """(low, high) with 0 < low <= high, stored as a tuple; with ``require_avoidable`` high is
        at most lambda_obstacle * avoid_tolerance_m."""
        speeds = np.asarray(self.moving_speed_mps, dtype=float) if np.ndim(self.moving_speed_mps) == 1 else np.zeros(0)
        if speeds.shape != (2,) or not np.isfinite(speeds).all() or not 0 < speeds[0] <= speeds[1]:
            raise ProblemError(
                f"moving_speed_mps: expected (low, high) with 0 < low <= high, got {self.moving_speed_mps!r}"
            )
        object.__setattr__(self, "moving_speed_mps", (float(speeds[0]), float(speeds[1])))
        if self.require_avoidable and speeds[1] > self.dodge_speed_mps * (1 + 1e-9):
            raise ProblemError(
                f"moving_speed_mps: an obstacle faster than lambda_obstacle * avoid_tolerance_m = "
                f"{self.dodge_speed_mps:g} m/s cannot be avoided within the tolerance, got {self.moving_speed_mps!r} "
                f"(or set require_avoidable=False)"
            )

    @property
    def dt_s(self) -> float:
        """The sample time horizon_s / n_intervals (s)."""
        return self.horizon_s / self.n_intervals

    @property
    def dodge_speed_mps(self) -> float:
        """The fastest moving obstacle whose steady error v / lambda_obstacle is within avoid_tolerance_m."""
        return self.lambda_obstacle * self.avoid_tolerance_m

    @property
    def reaction_distance_m(self) -> float:
        """(speed_mps + fastest moving obstacle) * (dt + 1 / lambda_obstacle): see the class docstring."""
        return (self.speed_mps + max(self.moving_speed_mps)) * (self.dt_s + 1.0 / self.lambda_obstacle)

    @property
    def effective_sensing_radius_m(self) -> float:
        """``sensing_radius_m``, or safe_distance_m + reaction_distance_m where it is None."""
        if self.sensing_radius_m is not None:
            return float(self.sensing_radius_m)
        return self.safe_distance_m + self.reaction_distance_m


@dataclass(frozen=True)
class CrossingLayout:
    """A generated crossing: starts and references of the robots, and the obstacles (metres, m/s),
    with what the reference supervisor made of it (see CrossingParams)."""

    starts_m: tuple[tuple[float, float], ...]
    reference_starts_m: tuple[tuple[float, float], ...]
    reference_velocity_mps: tuple[float, float]
    static_obstacles: tuple[Obstacle, ...]
    moving_obstacles: tuple[Obstacle, ...]
    avoidable: bool = True  # the reference supervisor keeps every clearance within avoid_tolerance_m
    reference_violation_m: float = 0.0  # the reference supervisor's largest violation

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return (*self.static_obstacles, *self.moving_obstacles)

    def references(self, t_s: np.ndarray) -> np.ndarray:
        """Reference positions of every robot at the times t_s, shape (n_robots, len(t_s), 2)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        start = np.asarray(self.reference_starts_m, float)
        return start[:, None, :] + t[None, :, None] * np.asarray(self.reference_velocity_mps, float)


REPAIR_ROUNDS = 30
"""Rounds of redrawing the obstacles near robots that the reference supervisor cannot keep safe."""


class _ObstacleDraws:
    """The seeded draws of a crossing's obstacles: static ones at least min_obstacle_gap_m apart,
    moving ones timed to be within the lanes when the references reach their line, neither within
    head_on_offset_m of a lane's axis (the moving ones at that time)."""

    def __init__(self, params: CrossingParams, n_static: int):
        self.params, self.n_static, self.attempts = params, n_static, 0
        self.rng = np.random.default_rng([params.seed, params.n_robots])
        self.y_range_m = (-0.5 * params.lane_spacing_m, (params.n_robots - 0.5) * params.lane_spacing_m)

    def lane_y(self) -> float:
        """A y within the lanes, at least head_on_offset_m from every lane's axis."""
        spacing, last = self.params.lane_spacing_m, self.params.n_robots - 1
        while True:
            y = self.rng.uniform(*self.y_range_m)
            if abs(y - spacing * np.clip(np.round(y / spacing), 0, last)) >= self.params.head_on_offset_m:
                return float(y)

    def static(self, others: np.ndarray) -> np.ndarray:
        """A static obstacle (x, y) at least min_obstacle_gap_m from ``others`` (k x 2)."""
        prm, length = self.params, self.params.field_length_m
        while True:
            self.attempts += 1
            if self.attempts > 200 * self.n_static:
                raise ProblemError(
                    f"static_per_robot: cannot place {self.n_static} obstacles {prm.min_obstacle_gap_m} m "
                    f"apart in the field; lower static_per_robot or min_obstacle_gap_m"
                )
            candidate = np.array([self.rng.uniform(4.0, length - 4.0), self.lane_y()])
            if not len(others) or np.linalg.norm(others - candidate, axis=1).min() >= prm.min_obstacle_gap_m:
                return candidate

    def moving(self) -> Obstacle:
        """A moving obstacle on a vertical line, within the lanes when the references reach the line."""
        prm = self.params
        x_line = self.rng.uniform(6.0, prm.field_length_m - 6.0)
        speed = self.rng.uniform(*prm.moving_speed_mps) * self.rng.choice([-1.0, 1.0])
        arrival_s = max(x_line - 1.0, 0.0) / prm.speed_mps  # when the reference reaches the line
        y_meet = self.lane_y()
        return Obstacle((float(x_line), float(y_meet - speed * arrival_s)), (0.0, float(speed)))


def crossing_reference_run(params: CrossingParams, layout: CrossingLayout) -> ReferenceRun:
    """The layout under the reference supervisor until the references leave the field (CrossingParams)."""
    return reference_run(
        layout.obstacles,
        np.asarray(layout.starts_m),
        (np.asarray(layout.reference_starts_m), np.asarray(layout.reference_velocity_mps)),
        (params.lambda_obstacle, params.lambda_motion),
        (params.safe_distance_m, params.effective_sensing_radius_m),
        (params.dt_s, params.field_length_m / params.speed_mps),
        params.robots_as_obstacles,
    )


def _layout(params: CrossingParams, static: np.ndarray, moving: Sequence[Obstacle]) -> CrossingLayout:
    lanes = params.lane_spacing_m * np.arange(params.n_robots)
    return CrossingLayout(
        starts_m=tuple((0.0, float(y)) for y in lanes),
        reference_starts_m=tuple((1.0, float(y)) for y in lanes),
        reference_velocity_mps=(float(params.speed_mps), 0.0),
        static_obstacles=tuple(Obstacle((float(o[0]), float(o[1]))) for o in static),
        moving_obstacles=tuple(moving),
    )


def generate_crossing(params: CrossingParams) -> CrossingLayout:
    """The seeded layout of a crossing (obstacle positions and timings from ``params.seed``), checked
    against the reference supervisor and repaired (or only labelled) as CrossingParams describes."""
    n_static = max(1, int(round(params.static_per_robot * params.n_robots)))
    draws = _ObstacleDraws(params, n_static)
    static = np.zeros((0, 2))
    for _ in range(n_static):
        static = np.vstack([static, draws.static(static)])
    moving = [draws.moving() for _ in range(max(1, int(round(params.moving_per_robot * params.n_robots))))]
    for _ in range(REPAIR_ROUNDS + 1):
        layout = _layout(params, static, moving)
        run = crossing_reference_run(params, layout)
        failing = np.flatnonzero(run.clearance_m < -params.avoid_tolerance_m)
        violation_m = max(0.0, -float(run.clearance_m.min()))
        if not failing.size or not params.require_avoidable:
            return replace(layout, avoidable=not failing.size, reference_violation_m=violation_m)
        redraw = np.unique(run.culprits[failing])
        if not (redraw >= 0).any():
            break
        for k in redraw[redraw >= 0]:
            if k < n_static:
                static[k] = draws.static(np.delete(static, k, axis=0))
            else:
                moving[k - n_static] = draws.moving()
    raise ProblemError(
        f"require_avoidable: no layout found that the reference supervisor crosses within "
        f"{params.avoid_tolerance_m} m of the safe distance (robot {int(failing[0]) + 1} fails by "
        f"{violation_m:.3g} m); "
        f"lower static_per_robot or moving_per_robot, widen lane_spacing_m, or set require_avoidable=False"
    )


# ----------------------------------------------------------------------------- crossing: problem


def build_crossing(
    n_robots: int = 3, params: CrossingParams | None = None, scenario: str | None = None, **overrides
) -> Problem:
    """``nsb_crossing_<n>``: n robots crossing the field (see :class:`CrossingParams` for the overrides)."""
    prm = with_overrides(params or CrossingParams(), {"n_robots": n_robots, **overrides})
    return build_crossing_from_params(prm, scenario or f"nsb_crossing_{prm.n_robots}")


@dataclass
class _CrossingRobot:
    """One robot's share of the crossing problem: its mode fields and names, cost, soft rows and outputs."""

    mode_dynamics: list
    names: list
    descriptions: list
    safe_field: ca.SX  # the field of its safe mode (for the FSM supervisor's approach test)
    cost: ca.SX
    soft_obstacle: ca.SX
    soft_robot: ca.SX | None
    d_obstacle: ca.SX
    seen: ca.SX
    tracking: ca.SX
    clearance: list  # obstacle (and neighbour) clearance
    threat_seen: list


def _crossing_robot(
    i: int, prm: CrossingParams, layout, world: FieldWorld, p: ca.SX, t: ca.SX, positions: list, safe_mode: str
) -> _CrossingRobot:
    """Robot i's tasks (obstacle, optional neighbour collision, motion), their composite modes and terms."""
    n, k_par, k6 = prm.n_robots, world.params_per_robot, len(PARAMS_PER_ROBOT)
    pos = positions[i]
    pi = p[k_par * i : k_par * (i + 1)]
    obstacle = pi[0:2] + pi[2:4] * (t - pi[5])
    seen = pi[4]
    reference = ca.DM(layout.reference_starts_m[i]) + ca.DM(layout.reference_velocity_mps) * t
    tasks = [obstacle_task(pos, obstacle, prm.safe_distance_m, prm.lambda_obstacle, activation=seen)]
    d_obstacle = distance(pos, obstacle)
    clearance, threat_seen, soft_robot = [d_obstacle - prm.safe_distance_m], [seen], None
    if prm.robot_task:
        neighbour_seen = pi[k6]
        k_hot = k6 + len(NEIGHBOUR_PARAMS)
        neighbour = sum((pi[k_hot + j] * positions[j] for j in range(n) if j != i), pi[k6 + 1 : k6 + 3])
        tasks.append(
            collision_task(pos, neighbour, pos, prm.robot_safe_distance_m, prm.lambda_robot, activation=neighbour_seen)
        )
        d_robot = distance(pos, neighbour)
        clearance.append(d_robot - prm.robot_safe_distance_m)
        threat_seen.append(neighbour_seen)
        soft_robot = neighbour_seen * (d_robot - prm.robot_safe_distance_m)
    tasks.append(motion_task(pos, reference, t, prm.lambda_motion))
    fields, names, descriptions, safe_field = [], [], [], ca.SX.zeros(2 * n)
    for order, velocity in composite_tasks(tasks, prm.projection):
        name = PAPER_MODE_NAMES[order] if len(tasks) == 2 else mode_name(order)
        field_i = ca.SX.zeros(2 * n)
        field_i[2 * i : 2 * i + 2] = velocity
        fields.append(field_i)
        names.append(name)
        descriptions.append(mode_description(order))
        if name == safe_mode:
            safe_field = safe_field + field_i
    error = reference - pos
    return _CrossingRobot(
        fields,
        names,
        descriptions,
        safe_field,
        prm.tracking_weight * ca.dot(error, error),
        seen * (d_obstacle - prm.safe_distance_m),
        soft_robot,
        d_obstacle,
        seen,
        ca.norm_2(error),
        clearance,
        threat_seen,
    )


def _crossing_world(prm: CrossingParams, layout: CrossingLayout) -> FieldWorld:
    """The field with the layout's obstacles and the robots' sensors (neighbour slots for h = 3)."""
    return FieldWorld(
        layout.obstacles,
        prm.n_robots,
        prm.effective_sensing_radius_m,
        prm.predictor,
        prm.noise_std_m,
        prm.seed if prm.noise_seed is None else prm.noise_seed,
        robots_as_obstacles=prm.robots_as_obstacles and not prm.robot_task,
        neighbour_slots=prm.robot_task,
    )


def _crossing_threats(prm: CrossingParams) -> tuple[str, tuple[Threat, ...]]:
    """The supervisor's safe mode and threat states: obstacle near, and robot near with the h = 3 task."""
    if prm.robot_task:
        return "MOR", (Threat("obstacle near", "ORM"), Threat("robot near", "ROM"))
    return "B", (Threat("obstacle near", "A"),)


def _crossing_constraints(prm: CrossingParams, robots: Sequence[_CrossingRobot]) -> tuple[list[PathConstraint], ca.SX]:
    """The soft safe-distance rows (obstacles, and robots with the h = 3 task) and the distance output."""
    distance_out = clearances_outputs([r.d_obstacle for r in robots], [r.seen for r in robots])
    soft_obstacle = [r.soft_obstacle for r in robots]
    constraints = [
        PathConstraint("safe_distance", ca.vertcat(*soft_obstacle), soft=True, slack_weight=prm.slack_weight)
    ]
    if prm.robot_task:
        clearance = [c for r in robots for c in r.clearance]
        threat_seen = [s_ for r in robots for s_ in r.threat_seen]
        robot_distance = [c + prm.robot_safe_distance_m for c in clearance[1::2]]
        distance_out = ca.vertcat(distance_out, clearances_outputs(robot_distance, threat_seen[1::2]))
        soft_robot = [r.soft_robot for r in robots if r.soft_robot is not None]
        constraints.append(
            PathConstraint("robot_distance", ca.vertcat(*soft_robot), soft=True, slack_weight=prm.slack_weight)
        )
    return constraints, distance_out


def _crossing_rule(
    prm: CrossingParams,
    safe_mode: str,
    threats: tuple[Threat, ...],
    robots: Sequence[_CrossingRobot],
    symbols: tuple[ca.SX, ca.SX, ca.SX],
) -> RuleSupervisor:
    """The logic baseline: the paper's rule, or the finite-state supervisor on the robots' clearances."""
    if prm.rule == "paper":
        return logic_rule
    x, p, t = symbols
    clearance = ca.vertcat(*[c for r in robots for c in r.clearance])
    threat_seen = ca.vertcat(*[s_ for r in robots for s_ in r.threat_seen])
    safe_velocity = sum((r.safe_field for r in robots), ca.SX.zeros(2 * prm.n_robots))
    return FiniteStateSupervisor(
        safe_mode, threats, threat_function(x, p, t, clearance, threat_seen, safe_velocity), prm.hysteresis_m
    )


def _crossing_metadata(prm: CrossingParams, layout: CrossingLayout, rule: RuleSupervisor) -> dict[str, object]:
    """What the metrics and the report read: parameters, layout, references, obstacles, supervisor."""
    return {
        "params": prm,
        "layout": layout,
        "safe_distance_m": prm.safe_distance_m,
        "sensing_radius_m": prm.effective_sensing_radius_m,
        "avoidable": layout.avoidable,
        "reference_violation_m": layout.reference_violation_m,
        "references": layout.references,
        "obstacles": [(o.position_m, o.velocity_mps) for o in layout.obstacles],
        "supervisor": rule,
    }


def build_crossing_from_params(prm: CrossingParams, scenario: str = "custom") -> Problem:
    """The crossing problem of ``prm``: per-robot mode groups, separable unless ``robot_task``."""
    layout = generate_crossing(prm)
    n = prm.n_robots
    world = _crossing_world(prm, layout)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n)
    p = ca.SX.sym("p", world.n_params)
    positions = [x[2 * i : 2 * i + 2] for i in range(n)]
    safe_mode, threats = _crossing_threats(prm)
    preference = (safe_mode, *(th.mode for th in threats))
    robots = [_crossing_robot(i, prm, layout, world, p, t, positions, safe_mode) for i in range(n)]
    mode_dynamics = [f for r in robots for f in r.mode_dynamics]
    cost = sum((r.cost for r in robots), ca.SX(0))
    constraints, distance_out = _crossing_constraints(prm, robots)
    rule = _crossing_rule(prm, safe_mode, threats, robots, (x, p, t))
    dt_s = prm.horizon_s / prm.n_intervals
    x0 = np.asarray(layout.starts_m, float).reshape(-1)
    return Problem(
        name="nsb",
        scenario=scenario,
        x=x,
        w=ca.SX.sym("w", len(mode_dynamics)),
        t=t,
        p=p,
        mode_dynamics=mode_dynamics,
        mode_groups=[ModeGroup(f"robot{i + 1}", tuple(r.names), tuple(r.descriptions)) for i, r in enumerate(robots)],
        state_names=[f"robot{i + 1}_{c}_m" for i in range(n) for c in "xy"],
        parameter_names=world.parameter_names(),
        x0=x0,
        p_default=world.measure(0.0, x0, {}),
        horizon_s=prm.horizon_s,
        n_intervals=prm.n_intervals,
        stage_cost=cost,
        terminal_cost=dt_s * cost,
        mode_costs=[c for r in robots for c in preference_costs(r.names, preference, prm.preference_weight)],
        path_constraints=constraints,
        outputs={"distance": distance_out, "tracking_error": ca.vertcat(*[r.tracking for r in robots])},
        agents=[Agent(f"robot{i + 1}", (2 * i, 2 * i + 1), i, world.robot_parameters(i)) for i in range(n)],
        rule=rule,
        environment=world,
        settings=ScenarioSettings(Discretisation(prm.integrator), PlantSimulation("euler", 1), prm.t_final_s),
        max_switches=prm.max_switches,
        description=f"{n} robots crossing a field, h = {3 if prm.robot_task else 2} tasks "
        f"(M = {6 if prm.robot_task else 2} modes per robot), seed {prm.seed}",
        metadata=_crossing_metadata(prm, layout, rule),
    )
