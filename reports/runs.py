"""The runs of a report section and what their stored trajectories hold.

A trajectory file is read by column names only (benchmark/simulate.py ``Trajectory.to_frame``):
robots are the state pairs ``<robot>_x_m`` / ``<robot>_y_m``, mode groups the ``mode_<group>``
columns, their modes the ``w_<group>_<mode>`` columns, and per-robot outputs are ``<key>_<i>``
(or ``<key>`` for a single robot). Nothing here assumes a number of robots, modes or obstacles;
a missing column is a missing figure, never an exception.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.store.folder_files import opened
from benchmark.store.storage import read_parquet
from solvers import hooks

from .svg import label


@dataclass
class Run:
    """One results row, its display name and colour, and its trajectory (None when not stored)."""

    row: dict
    name: str
    color: str
    frame: pd.DataFrame | None

    @property
    def trajectory(self) -> pd.DataFrame:
        """The stored trajectory, for the figures of runs that have one (they select those first)."""
        if self.frame is None:
            raise ValueError(f"{self.name}: no trajectory stored (status {self.status})")
        return self.frame

    @property
    def solver(self) -> str:
        return str(self.row.get("solver", ""))

    @property
    def status(self) -> str:
        return str(self.row.get("status", ""))

    @property
    def legend(self) -> str:
        """The name as a matplotlib label (no mathtext)."""
        return label(self.name)


def options_text(options: object) -> str:
    """Solver options as ``key=value, ...`` (empty for none); a string that is not a JSON object
    is shown as it is."""
    text = "" if options is None or (isinstance(options, float) and np.isnan(options)) else str(options)
    try:
        parsed = json.loads(text) if text else {}
    except ValueError:
        return text
    if not isinstance(parsed, dict):
        return text
    return ", ".join(f"{k}={v}" for k, v in parsed.items())


def run_name(row: dict, with_seed: bool = False) -> str:
    """``solver[options]`` as the CLI spells it (plus the seed where a section has several)."""
    options = options_text(row.get("options"))
    name = f"{row.get('solver', '')}[{options}]" if options else str(row.get("solver", ""))
    return f"{name} seed {row.get('seed')}" if with_seed else name


def load_runs(rows: pd.DataFrame, directory: Path) -> list[Run]:
    """The runs of one section in row order, each with its trajectory when the file exists and reads."""
    several_seeds = rows["seed"].nunique(dropna=True) > 1 if "seed" in rows else False
    runs = []
    for k, (_, row) in enumerate(rows.iterrows()):
        record = row.to_dict()
        frame = None
        run_id = str(record.get("run_id") or "")
        path = directory / "trajectories" / f"{run_id}.parquet"
        if run_id and path.is_file():
            try:
                with opened(path, folder=directory) as handle:  # no link, no FIFO
                    frame = read_parquet(handle)
            except Exception:  # noqa: BLE001 - an unreadable trajectory is a run without figures
                frame = None
            if frame is not None and ("t_s" not in frame or frame.empty):
                frame = None
        runs.append(Run(record, run_name(record, several_seeds), f"C{k % 10}", frame))
    return runs


def robots(frame: pd.DataFrame) -> list[str]:
    """Robot names in state order: every ``<name>_x_m`` that has a ``<name>_y_m``."""
    return [
        c[: -len("_x_m")]
        for c in frame.columns
        if c.endswith("_x_m") and not c.startswith(("measured_", "w_")) and f"{c[: -len('_x_m')]}_y_m" in frame
    ]


def positions(frame: pd.DataFrame, robot: str) -> np.ndarray:
    """A robot's (x, y) in metres at each sample time, shape (n, 2)."""
    return frame[[f"{robot}_x_m", f"{robot}_y_m"]].to_numpy(float)


def per_robot(frame: pd.DataFrame, key: str, index: int, n_robots: int) -> np.ndarray | None:
    """Output ``key`` of robot ``index`` (0-based): column ``<key>_<index+1>``, or ``<key>`` when
    the problem has one robot; None when absent."""
    column = f"{key}_{index + 1}" if n_robots > 1 or f"{key}_{index + 1}" in frame else key
    if column not in frame:
        return None
    return frame[column].to_numpy(float)


@dataclass(frozen=True)
class ModeGroupColumns:
    """A mode group as the trajectory stores it: ``mode_<name>`` (active index) and the modes'
    binary and relaxed columns, in mode order."""

    name: str
    modes: tuple[str, ...]

    @property
    def active(self) -> str:
        return f"mode_{self.name}"

    def w(self, mode: str) -> str:
        return f"w_{self.name}_{mode}"

    def w_rel(self, mode: str) -> str:
        return f"w_rel_{self.name}_{mode}"


def mode_groups(frame: pd.DataFrame) -> list[ModeGroupColumns]:
    """The mode groups of a trajectory with their mode names, read off the column names (a
    ``w_...`` column belongs to the group with the longest matching name)."""
    names = [c[len("mode_") :] for c in frame.columns if c.startswith("mode_")]
    modes: dict[str, list[str]] = {n: [] for n in names}
    for column in frame.columns:
        if not column.startswith("w_") or column.startswith("w_rel_"):
            continue
        owners = [n for n in names if column.startswith(f"w_{n}_")]
        if owners:
            owner = max(owners, key=len)
            modes[owner].append(column[len(f"w_{owner}_") :])
    return [ModeGroupColumns(n, tuple(modes[n])) for n in names if modes[n]]


def state_columns(frame: pd.DataFrame) -> list[str]:
    """The state columns: those between ``t_s`` and the first ``mode_`` column (to_frame order)."""
    columns = list(frame.columns)
    if "t_s" not in columns:
        return []
    out = []
    for column in columns[columns.index("t_s") + 1 :]:
        if column.startswith(("mode_", "w_", "measured_")) or column in ("stage_cost", "step_ms"):
            break
        out.append(column)
    return out


def baseline(runs: list[Run]) -> Run | None:
    """The baseline of a section: the first run with a trajectory of a solver that declares itself
    one (:func:`solvers.hooks.is_baseline`), runs without options first."""
    found = [r for r in runs if r.frame is not None and hooks.is_baseline(r.solver)]
    found.sort(key=lambda r: options_text(r.row.get("options")) != "")
    return found[0] if found else None


def split_figureless(runs: list[Run]) -> tuple[list[Run], list[Run]]:
    """The runs to draw in per-solver trajectory figures, and those left out: the runs of solvers
    that declare no trajectory figures (:func:`solvers.hooks.draws_trajectories`), unless there
    is nothing else to draw."""
    draws = [hooks.draws_trajectories(r.solver) for r in runs]
    if not any(draws):
        return runs, []
    return [r for r, d in zip(runs, draws) if d], [r for r, d in zip(runs, draws) if not d]
