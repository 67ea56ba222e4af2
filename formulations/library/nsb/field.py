"""The field of the NSB scenarios beyond the paper: the world with its static and moving obstacles
and noisy sensors (:class:`FieldWorld`), the checks their parameters share, and the problem pieces
both families use (mode names, preference costs, clearances). See :mod:`formulations.library.nsb.extended`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import casadi as ca
import numpy as np

from ... import limits
from ...fingerprint import fingerprinted_as
from ...limits import check_count
from ...problem import ProblemError
from .paper import PARAMS_PER_ROBOT, UNSEEN_OFFSET_M, Obstacle

PREDICTORS = ("static", "constant_velocity")
RULES = ("fsm", "paper")
TASK_INITIALS = {"obstacle": "O", "robot": "R", "motion": "M", "formation": "F", "centroid": "C"}
TASK_TITLES = {
    "obstacle": "obstacle avoidance",
    "robot": "robot avoidance",
    "motion": "motion",
    "formation": "formation",
    "centroid": "centroid",
}
NEIGHBOUR_PARAMS = ("neighbour_seen", "neighbour_parked_x_m", "neighbour_parked_y_m")
"""After the paper's six parameters, h = 3 crossing robots get these and a one-hot neighbour index.

With no neighbour sensed the task's "neighbour" is parked UNSEEN_OFFSET_M from the robot (as an
unsensed obstacle is), so that its Jacobian stays defined; the task is inactive anyway."""


# ----------------------------------------------------------------------------- validation helpers


def check_positive(obj, names: Sequence[str], allow_zero: bool = False) -> None:
    """Each named field is a finite number > 0 (or >= 0); anything else is a ProblemError naming it."""
    for name in names:
        value = getattr(obj, name)
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
        ok = ok and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
        if not ok:
            raise ProblemError(f"{name}: must be finite and {'>= 0' if allow_zero else '> 0'}, got {value!r}")


def check_bool(obj, names: Sequence[str]) -> None:
    for name in names:
        if not isinstance(getattr(obj, name), bool):
            raise ProblemError(f"{name}: must be True or False, got {getattr(obj, name)!r}")


def check_int(name: str, value, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ProblemError(f"{name}: must be an integer >= {minimum}, got {value!r}")


def check_grid(n_intervals, max_switches) -> None:
    """The grid's N >= 1 intervals and, where given, a switch limit >= 0."""
    check_int("n_intervals", n_intervals, 1)
    if max_switches is not None:
        check_int("max_switches", max_switches, 0)


def check_obstacles(obstacles: Sequence[Obstacle], name: str = "obstacles") -> None:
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
                raise ProblemError(
                    f"{name}[{k}].{part}: expected a finite (x, y) pair, got {getattr(obstacle, part)!r}"
                )


def with_overrides(base, overrides: dict):
    """``base`` with some fields replaced; an unknown field is a ProblemError naming it."""
    known = {f.name for f in fields(base)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ProblemError(
            f"{unknown[0]}: unknown parameter of {type(base).__name__} (known: {', '.join(sorted(known))})"
        )
    return replace(base, **overrides)


# ----------------------------------------------------------------------------- the world and its sensors


# the name it had before the problem library moved under formulations/library/: problems keep their fingerprints
@fingerprinted_as("formulations.nsb_field.FieldWorld")
class FieldWorld:
    """Obstacles moving on straight lines, and every robot's range sensor (the problem's Environment).

    Parameters per robot: the paper's six (closest sensed object's position, velocity estimate,
    seen flag, measurement time); with ``neighbour_slots`` also NEIGHBOUR_PARAMS and a one-hot
    index of the closest sensed robot (n values). With ``team_selection`` the vector ends with a
    one-hot index of the robot whose sensed obstacle is closest (the formation's obstacle task;
    robot 1 when nothing is sensed, so that the task's Jacobian is never zero).
    """

    def __init__(
        self,
        obstacles: Sequence[Obstacle],
        n_robots: int,
        sensing_radius_m: float,
        predictor: str = "static",
        noise_std_m: float = 0.0,
        noise_seed: int = 0,
        robots_as_obstacles: bool = False,
        neighbour_slots: bool = False,
        team_selection: bool = False,
    ):
        if predictor not in PREDICTORS:
            raise ProblemError(f"predictor: unknown predictor {predictor!r} (known: {', '.join(PREDICTORS)})")
        if not (np.isfinite(sensing_radius_m) and sensing_radius_m > 0):
            raise ProblemError(f"sensing_radius_m: must be finite and > 0, got {sensing_radius_m!r}")
        if not (np.isfinite(noise_std_m) and noise_std_m >= 0):
            raise ProblemError(f"noise_std_m: must be finite and >= 0, got {noise_std_m!r}")
        check_int("noise_seed", noise_seed, 0)
        check_int("n_robots", n_robots, 1)
        check_obstacles(obstacles)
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
                    p[i, k + 1 : k + 3] = [robots[i, 0] + UNSEEN_OFFSET_M, robots[i, 1]]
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


def clearances_outputs(distances: list[ca.SX], seen: list[ca.SX]) -> ca.SX:
    """The ``distance`` output: the distance where something is sensed, +inf where not."""
    return ca.vertcat(*[ca.if_else(s > 0.5, d, ca.inf) for d, s in zip(distances, seen)])


# ----------------------------------------------------------------------------- reference supervisor

REFERENCE_MAX_SAMPLES = 5_000
"""Samples of a reference run at most: a finer sample time is checked at duration / this."""


@dataclass(frozen=True)
class ReferenceRun:
    """A noise-free closed loop of h = 2 robots under the reference supervisor (:func:`reference_run`).

    Per robot: ``clearance_m``, the smallest distance to any object minus the safe distance over the
    samples (negative: a violation), and ``culprits``, the obstacles involved there: the nearest
    object if it is an obstacle, the obstacle the robot sensed last and, if the nearest object is a
    robot, the obstacle that robot sensed last (-1 for none; obstacles numbered as given).
    """

    clearance_m: np.ndarray
    culprits: np.ndarray


def _candidates(y_ranges: np.ndarray, obstacle_ranges: np.ndarray, band_m: float, robots: bool) -> np.ndarray:
    """Per robot the objects (obstacles, then robots) that can come within ``band_m`` of its
    reference's y range, padded with the index of a far-away dummy object (n_obstacles + n_robots)."""
    n, m = len(y_ranges), len(obstacle_ranges)
    low, high = y_ranges[:, :1] - band_m, y_ranges[:, 1:] + band_m
    near = (obstacle_ranges[None, :, 1] >= low) & (obstacle_ranges[None, :, 0] <= high)
    neighbours = (y_ranges[None, :, 1] >= low) & (y_ranges[None, :, 0] <= high) & robots
    np.fill_diagonal(neighbours, False)
    rows = [np.r_[np.flatnonzero(near[i]), m + np.flatnonzero(neighbours[i])] for i in range(n)]
    width = max(1, max(len(r) for r in rows))
    return np.array([np.r_[r, np.full(width - len(r), m + n)] for r in rows], dtype=int)


def reference_run(
    obstacles: Sequence[Obstacle],
    starts_m: np.ndarray,
    references: tuple[np.ndarray, np.ndarray],
    gains: tuple[float, float],
    distances_m: tuple[float, float],
    times_s: tuple[float, float],
    robots_as_obstacles: bool = True,
) -> ReferenceRun:
    """Robots with the paper's two tasks (gains: lambda_obstacle, lambda_motion) following straight
    references p_d = start + v t (``references``: starts, v), each sensing the closest object within
    the sensing radius (``distances_m``: safe distance, sensing radius; obstacles and, with
    ``robots_as_obstacles``, the other robots) and predicting it static; sampled every dt with the
    command held (explicit Euler, as the plant) for the duration (``times_s``: dt, duration). The
    reference supervisor puts obstacle avoidance on top (mode A, eq. 19) only when one sample of
    motion first (mode B) would take the robot inside the safe distance. Objects farther than
    3 (radius + safe distance) from a robot's reference line are left out; a robot that strays
    that far counts as a violation of the whole safe distance.
    """
    (lambda_obstacle, lambda_motion), (d, radius), (dt_s, duration_s) = gains, distances_m, times_s
    dt_s = max(dt_s, duration_s / REFERENCE_MAX_SAMPLES)
    x = np.array(starts_m, float).reshape(-1, 2)
    ref0, vref = np.array(references[0], float).reshape(-1, 2), np.asarray(references[1], float)
    n, m = len(x), len(obstacles)
    p0 = np.array([o.position_m for o in obstacles], float).reshape(-1, 2)
    v0 = np.array([o.velocity_mps for o in obstacles], float).reshape(-1, 2)
    band = 3.0 * (radius + d)
    y_ref = np.sort(np.c_[ref0[:, 1], ref0[:, 1] + vref[1] * duration_s], axis=1)
    y_obstacles = np.sort(np.c_[p0[:, 1], p0[:, 1] + v0[:, 1] * duration_s], axis=1)
    candidates = _candidates(y_ref, y_obstacles, band, robots_as_obstacles)
    rows, far = np.arange(n), np.full((1, 2), 1e9)
    worst, culprits, last = np.full(n, np.inf), np.full((n, 3), -1), np.full(n, -1)
    for k in range(int(np.ceil(duration_s / dt_s - 1e-9)) + 1):
        t = k * dt_s
        objects = np.vstack([p0 + t * v0, x, far])
        dist_all = np.linalg.norm(x[:, None, :] - objects[candidates], axis=2)
        j = np.argmin(dist_all, axis=1)
        dist, obj = dist_all[rows, j], candidates[rows, j]
        reference = ref0 + t * vref
        clearance = np.where(np.abs(x[:, 1] - reference[:, 1]) > band - radius, -d, dist - d)
        better = clearance < worst
        other = np.where((obj >= m) & (obj < m + n), last[np.clip(obj - m, 0, n - 1)], -1)
        worst[better] = clearance[better]
        culprits[better] = np.c_[np.where(obj < m, obj, -1), last, other][better]
        seen = dist <= radius
        last = np.where(seen & (obj < m), obj, last)
        v_motion = vref + lambda_motion * (reference - x)
        r = x - objects[obj]
        unit = r / np.maximum(dist, 1e-9)[:, None]
        inside_next = np.linalg.norm(r + dt_s * v_motion, axis=1) < d
        v_obstacle = unit * (lambda_obstacle * (d - dist))[:, None]
        v_a = v_obstacle + v_motion - unit * np.sum(unit * v_motion, axis=1)[:, None]
        x = x + dt_s * np.where((seen & inside_next)[:, None], v_a, v_motion)
    return ReferenceRun(worst, culprits)
