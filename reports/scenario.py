"""What the figures need to know about a scenario, read from its problem definition.

Obstacles, safe distance, sensing radius and reference trajectories come from the problem's
``metadata`` (never copied numbers), so a scenario added later is drawn from its own definition:
from the record a run stores of it (:mod:`benchmark.run.scenario_record`, ``metadata.json``
``scenarios``), or, for a folder without one, from the problem built here. Everything is
optional: a scenario that cannot be built, or whose metadata lacks a key, gets figures without
that element.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from benchmark.run.scenario_record import positive_number, reference_function, scenario_record


@dataclass(frozen=True)
class ObstacleInfo:
    """A point obstacle at position_m + velocity_mps * t."""

    position_m: tuple[float, float]
    velocity_mps: tuple[float, float] = (0.0, 0.0)

    @property
    def moving(self) -> bool:
        return bool(np.any(np.asarray(self.velocity_mps, float) != 0.0))

    def at(self, t_s: np.ndarray | float) -> np.ndarray:
        """Positions at the times ``t_s``, shape (len(t_s), 2) (or (2,) for a scalar)."""
        t = np.asarray(t_s, float)
        return np.asarray(self.position_m, float) + t[..., None] * np.asarray(self.velocity_mps, float)


@dataclass(frozen=True)
class ScenarioInfo:
    """The parts of a problem definition the report draws (all optional)."""

    safe_distance_m: float | None = None
    sensing_radius_m: float | None = None
    obstacles: tuple[ObstacleInfo, ...] = ()
    reference: Callable[[np.ndarray], np.ndarray] | None = field(default=None, compare=False)
    """t_s (n,) -> reference positions of every robot, shape (n_robots, n, 2), metres."""
    description: str = ""
    mode_descriptions: tuple[tuple[str, str], ...] = ()
    """(mode, what it means) for every mode that has a description, e.g. ("A", "obstacle avoidance > motion")."""


def _lines(record: Mapping) -> Callable[[np.ndarray], np.ndarray] | None:
    """The recorded straight-line references as ``t_s (n,) -> (n_robots, n, 2)``."""
    lines = record.get("reference_lines")
    if not isinstance(lines, Mapping):
        return None
    try:
        start = np.asarray(lines["start_m"], float).reshape(-1, 2)
        velocity = np.asarray(lines["velocity_mps"], float).reshape(-1, 2)
    except (KeyError, TypeError, ValueError):
        return None
    return lambda t_s: start[:, None, :] + np.asarray(t_s, float)[None, :, None] * velocity[:, None, :]


def info_of_record(record: Mapping) -> ScenarioInfo:
    """The report's view of a scenario from its record (:mod:`benchmark.run.scenario_record`, as a run
    stores it in ``metadata.json``)."""
    obstacles = []
    for item in record.get("obstacles") or ():
        try:
            x, y, vx, vy = (float(v) for v in item)
        except (TypeError, ValueError):
            continue
        obstacles.append(ObstacleInfo((x, y), (vx, vy)))
    modes = [(str(m[0]), str(m[1])) for m in record.get("mode_descriptions") or () if len(m) == 2]
    return ScenarioInfo(
        safe_distance_m=positive_number(record.get("safe_distance_m")),
        sensing_radius_m=positive_number(record.get("sensing_radius_m")),
        obstacles=tuple(obstacles),
        reference=_lines(record),
        description=str(record.get("description") or ""),
        mode_descriptions=tuple(modes),
    )


def scenario_info(scenario: str, options_json: str = "", record: Mapping | None = None) -> ScenarioInfo:
    """The report's view of a scenario: from its ``record`` (what the run stored), else (a folder
    written without one, or a reference that is not a straight line) from its problem, built with
    the options of a results row's ``scenario_options`` JSON; an empty view if it cannot be built."""
    if isinstance(record, Mapping) and record.get("complete") is True:
        return info_of_record(record)
    return _built_info(scenario, options_json)


@lru_cache(maxsize=64)
def _built_info(scenario: str, options_json: str) -> ScenarioInfo:
    """The view of the scenario's problem built here (once per scenario and options)."""
    try:
        import formulations

        spec = formulations.get(scenario)
        options = json.loads(options_json) if options_json else {}
        problem = spec.build(options)
    except Exception:  # noqa: BLE001 - an unknown or broken scenario still gets its tables
        return ScenarioInfo()
    info = info_of_record(scenario_record(problem, spec.summary))
    return replace(info, reference=reference_function(problem.metadata or {}))
