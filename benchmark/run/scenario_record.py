"""What a report draws of a scenario, recorded where its problem is built for the run, so that the
report reads it (``metadata.json`` ``scenarios``, by scenario label) instead of building the problem.

The record is JSON, read from ``Problem.metadata`` (every key optional): ``safe_distance_m``,
``sensing_radius_m`` (or that of ``params``), ``obstacles`` (``(position_m, velocity_mps)`` pairs,
tables or objects with those attributes) and the robots' references (``references``, a callable of
``t_s`` giving every robot's position, or the straight lines of ``params.reference_offsets_m`` and
``params.reference_speed_mps``); and the scenario's description and its modes' descriptions. A
reference is recorded as straight lines (each robot's start and velocity) when it is one at the
problem's sample times; another is not recorded, and ``complete`` is false (the report builds
the problem for it).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

import formulations
from formulations.problem import Problem

from . import runner

LINE_TOL = 1e-9
"""A reference is a straight line when it differs from one by at most this (relative to its size)."""


def positive_number(value: Any) -> float | None:
    """``value`` as a float if it is a finite positive number, else None."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if np.isfinite(number) and number > 0 else None


def obstacles(metadata: Mapping[str, Any]) -> list[list[float]]:
    """``[x_m, y_m, vx_mps, vy_mps]`` of each obstacle of ``metadata`` that reads as one (finite numbers)."""
    out = []
    for item in metadata.get("obstacles") or ():
        try:
            if isinstance(item, dict):
                position, velocity = item.get("position_m"), item.get("velocity_mps", (0.0, 0.0))
            elif hasattr(item, "position_m"):
                position, velocity = item.position_m, getattr(item, "velocity_mps", (0.0, 0.0))
            else:
                position, velocity = item
            p, v = np.asarray(position, float).reshape(2), np.asarray(velocity, float).reshape(2)
        except (TypeError, ValueError):
            continue
        if np.isfinite(p).all() and np.isfinite(v).all():
            out.append([float(p[0]), float(p[1]), float(v[0]), float(v[1])])
    return out


def reference_function(metadata: Mapping[str, Any]) -> Callable[[np.ndarray], np.ndarray] | None:
    """Reference positions of the robots, ``t_s (n,) -> (n_robots, n, 2)`` metres: metadata
    ``references`` (a callable of t_s) or the NSB parameters' straight lines ``offset + speed * t``
    (eqs. 21-23); None without either."""
    given = metadata.get("references")
    if callable(given):
        return lambda t_s: np.asarray(given(np.asarray(t_s, float)), float)
    params = metadata.get("params")
    offsets, speed = getattr(params, "reference_offsets_m", None), getattr(params, "reference_speed_mps", None)
    if offsets is None or speed is None:
        return None
    try:
        off, speed = np.asarray(offsets, float).reshape(-1, 2), float(speed)
    except (TypeError, ValueError):
        return None
    return lambda t_s: off[:, None, :] + speed * np.asarray(t_s, float)[None, :, None]


def reference_lines(problem: Problem) -> tuple[dict[str, list] | None, bool]:
    """The robots' references as straight lines (``start_m`` and ``velocity_mps`` per robot), and
    whether that is all of them: False for a reference that is not a line at the sample times."""
    reference = reference_function(problem.metadata or {})
    if reference is None:
        return None, True
    end_s = max(problem.t_final_s or 0.0, problem.horizon_s)
    t_s = np.linspace(0.0, end_s, max(2, int(round(end_s / problem.dt_s)) + 1))
    try:
        positions = np.asarray(reference(t_s), float)
        start, velocity = positions[:, 0, :], (positions[:, -1, :] - positions[:, 0, :]) / end_s
        lines = start[:, None, :] + t_s[None, :, None] * velocity[:, None, :]
        straight = bool(np.all(np.abs(positions - lines) <= LINE_TOL * (1.0 + np.abs(positions))))
    except (TypeError, ValueError, IndexError):
        return None, True  # a reference that does not evaluate: none drawn, as before
    if not straight:
        return None, False
    return {"start_m": start.tolist(), "velocity_mps": velocity.tolist()}, True


def mode_descriptions(problem: Problem) -> list[list[str]]:
    """``[mode, what it means]`` of each mode that has a description (first description of a name)."""
    seen: dict[str, str] = {}
    for group in getattr(problem, "mode_groups", ()):
        for mode, text in zip(group.modes, group.descriptions or ()):
            if text:
                seen.setdefault(str(mode), str(text))
    return [[mode, text] for mode, text in seen.items()]


def scenario_record(problem: Problem, summary: str = "") -> dict[str, Any]:
    """The record of ``problem`` (see the module docstring); ``summary`` is the scenario's one line
    (its description when it has one, else the problem's)."""
    metadata = dict(problem.metadata or {})
    sensing = metadata.get("sensing_radius_m", getattr(metadata.get("params"), "sensing_radius_m", None))
    lines, complete = reference_lines(problem)
    return {
        "description": str(summary or getattr(problem, "description", "") or ""),
        "safe_distance_m": positive_number(metadata.get("safe_distance_m")),
        "sensing_radius_m": positive_number(sensing),
        "obstacles": obstacles(metadata),
        "mode_descriptions": mode_descriptions(problem),
        "reference_lines": lines,
        "complete": complete,
    }


def built_records(cases: Iterable[runner.Case]) -> dict[str, dict[str, Any]]:
    """The records of the cases' scenarios whose problem this process built for the plan (the
    problems of :data:`benchmark.runner.PROBLEMS`, a seeded scenario's of seed 0), by scenario label."""
    records: dict[str, dict[str, Any]] = {}
    for case in cases:
        label = case.scenario_label
        if label in records:
            continue
        try:
            scenario = formulations.get(case.scenario)
        except formulations.ProblemError:
            continue
        spec = case.scenario_spec
        problem = runner.PROBLEMS.get((case.scenario, spec.options_json, 0 if scenario.seeded else None))
        if problem is not None:
            records[label] = scenario_record(problem, scenario.summary)
    return records
