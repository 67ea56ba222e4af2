"""Run metadata for the report header: what ran, when, where, with which solver versions.

The harness writes ``DIR/metadata.json`` (keys: ``command``, ``started_at``, ``finished_at``,
``version``, ``machine`` {``cpu``, ``cores``, ``platform``, ``python``}, ``solver_versions``,
``jobs``, ``scheduler``, ``suite``, and ``invocations``: every run into the folder, resumes
included; ``problem_fingerprints``, which the header does not show, and ``scenarios``, what the
figures draw of each scenario; see benchmark/store/metadata.py).
Every key is optional: what the file does not say is filled from the results rows (version,
start times) or from the machine rendering the report, and the header says which machine it
describes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

from benchmark.store.folder_files import CorruptResults
from benchmark.store.inputs import InputError, loads_json, read_text
from benchmark.store.metadata import machine as this_machine
from benchmark.store.metadata import solver_versions as installed_versions


@dataclass
class RunMetadata:
    """What the report header shows; ``machine_source`` says whose machine ``machine`` is."""

    version: str = ""
    command: str = ""
    started_at: str = ""
    finished_at: str = ""
    last_started_at: str = ""  # the last run's start, when no finish time is known
    rendered_at: str = ""
    machine: dict = field(default_factory=dict)
    machine_source: str = "runs"  # "runs": from metadata.json; "rendering": this machine
    solver_versions: dict = field(default_factory=dict)
    solver_versions_source: str = "runs"
    jobs: int | None = None
    scheduler: str | None = None
    suite: str = ""
    invocations: list[dict] = field(default_factory=list)
    """Earlier and later runs into the same folder (command, started_at, finished_at, jobs), when more than one."""
    scenarios: dict[str, dict] = field(default_factory=dict)
    """What the runs recorded of each scenario for the figures, by label (:mod:`benchmark.run.scenario_record`)."""
    directory: str = ""
    from_file: bool = False  # a readable metadata.json was found
    n_runs: int = 0
    notes: list[str] = field(default_factory=list)


def _read_json(path: Path, notes: list[str]) -> dict:
    if not path.is_file():
        return {}
    try:
        data = loads_json(read_text(path, "metadata", folder=path.parent), path.name)  # bounded size and nesting
    except (InputError, CorruptResults) as exc:
        notes.append(f"{path.name} is unreadable ({str(exc).split(': ', 1)[-1][:80]}); header from the results rows")
        return {}
    if not isinstance(data, dict):
        notes.append(f"{path.name} is not a JSON object; header from the results rows")
        return {}
    return data


def _text(value) -> str:
    return "" if value is None else str(value)


def _column_span(rows: pd.DataFrame, column: str) -> tuple[str, str]:
    if column not in rows:
        return "", ""
    values = sorted(str(v) for v in rows[column] if isinstance(v, str) and v)
    return (values[0], values[-1]) if values else ("", "")


def run_metadata(directory: str | os.PathLike, rows: pd.DataFrame) -> RunMetadata:
    """The header of a results folder's report: metadata.json where present, else the rows and
    the rendering machine (marked as such)."""
    directory = Path(directory)
    notes: list[str] = []
    data = _read_json(directory / "metadata.json", notes)
    first, last = _column_span(rows, "started_at")
    versions = sorted({str(v) for v in rows.get("version", pd.Series(dtype=object)) if isinstance(v, str) and v})
    meta = RunMetadata(
        version=_text(data.get("version")) or ", ".join(versions),
        command=_text(data.get("command")),
        started_at=_text(data.get("started_at")) or first,
        finished_at=_text(data.get("finished_at")),
        rendered_at=datetime.now(UTC).isoformat(timespec="seconds"),
        directory=str(directory),
        from_file=bool(data),
        n_runs=len(rows),
        notes=notes,
    )
    if not meta.finished_at and last and last != meta.started_at:
        meta.last_started_at = last
    machine = data.get("machine")
    if isinstance(machine, dict) and machine:
        meta.machine = {k: _text(v) for k, v in machine.items()}
    else:
        meta.machine, meta.machine_source = {k: _text(v) for k, v in this_machine().items()}, "rendering"
    solver_versions = data.get("solver_versions")
    if isinstance(solver_versions, dict) and solver_versions:
        meta.solver_versions = {str(k): _text(v) for k, v in solver_versions.items()}
    else:
        meta.solver_versions, meta.solver_versions_source = installed_versions(), "rendering"
    meta.suite = _text(data.get("suite"))
    invocations = data.get("invocations")
    if isinstance(invocations, list) and len(invocations) > 1:
        meta.invocations = [
            {k: _text(inv.get(k)) for k in ("command", "started_at", "finished_at", "jobs")}
            for inv in invocations
            if isinstance(inv, dict)
        ]
    jobs = data.get("jobs")
    meta.jobs = int(jobs) if isinstance(jobs, (int, float)) and not isinstance(jobs, bool) else None
    scheduler = data.get("scheduler")
    meta.scheduler = None if scheduler in (None, "") else str(scheduler)
    scenarios = data.get("scenarios")
    if isinstance(scenarios, dict):
        meta.scenarios = {str(k): v for k, v in scenarios.items() if isinstance(v, dict)}
    return meta
