"""Run metadata (``DIR/metadata.json``): what ran, where, with which solver versions.

Keys of the latest invocation at the top level (``command``, ``started_at``, ``finished_at``,
``version``, ``machine`` {cpu, cores, platform, python}, ``solver_versions``, ``jobs`` — how many
runs shared the machine; null on a remote Dask cluster, whose workers' sharing the client does
not know —, ``scheduler``, ``suite``), and every invocation into the folder (first run, resumes)
in ``invocations``. The report prints them. ``problem_fingerprints`` is the folder's, not an
invocation's: per scenario (its label, ``scenario[k=v]``) and seed, the ``problem_fingerprint`` of
the problem its stored runs solved (:func:`problem_fingerprints`), as of the latest invocation's end.
``scenarios`` is the folder's too: per scenario label, what the report draws of it
(:mod:`benchmark.run.scenario_record`), recorded by the invocation that built its problem for the plan.
"""

from __future__ import annotations

import json
import os
import platform
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pandas as pd

from ..tables import scenario_labels
from .inputs import InputError, loads_json, read_text
from .storage import atomic_write_text

SOLVER_PACKAGES = ("casadi", "pyomo", "highspy", "pyscipopt", "numba", "numpy", "pandas", "distributed")


def package_version() -> str:
    """The installed version of miocp-bench (``unknown`` when it runs from a source tree)."""
    try:
        return version("miocp-bench")
    except PackageNotFoundError:
        return "unknown"


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo), else what platform says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
    }


def solver_versions() -> dict[str, str]:
    """Installed versions of the numerical packages the backends use (missing ones left out)."""
    found = {}
    for name in SOLVER_PACKAGES:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            continue
    return found


def invocation(command: str, suite: str, jobs: int | None, scheduler: str | None, n_cases: int, n_skipped: int) -> dict:
    """The metadata of one ``miocp-bench run`` (``finished_at`` is filled in by :func:`record`)."""
    return {
        "command": command,
        "suite": suite,
        "started_at": now_iso(),
        "finished_at": None,
        "version": package_version(),
        "machine": machine(),
        "solver_versions": solver_versions(),
        "jobs": jobs,
        "scheduler": scheduler,
        "cases": n_cases,
        "skipped_as_done": n_skipped,
    }


def problem_fingerprints(rows: pd.DataFrame) -> dict[str, dict[str, str]]:
    """``{scenario label: {seed: fingerprint}}`` of the rows that have one (sorted; where runs of one
    scenario and seed differ, the last stored run's)."""
    if rows.empty or "problem_fingerprint" not in rows.columns:
        return {}
    found: dict[str, dict[str, str]] = {}
    for label, seed, fingerprint in zip(scenario_labels(rows), rows["seed"], rows["problem_fingerprint"]):
        if isinstance(fingerprint, str) and fingerprint:
            found.setdefault(str(label), {})["" if pd.isna(seed) else str(int(seed))] = fingerprint
    return {
        label: dict(sorted(seeds.items(), key=lambda kv: (len(kv[0]), kv[0]))) for label, seeds in sorted(found.items())
    }


def record(
    directory: str | os.PathLike, current: dict, problems: dict | None = None, scenarios: dict | None = None
) -> None:
    """Write ``current`` as the latest invocation of the folder, keeping earlier ones, ``problems``
    as the folder's ``problem_fingerprints`` (None: keep the file's) and ``scenarios`` (records of
    :mod:`benchmark.run.scenario_record` by scenario label) over the file's."""
    path = Path(directory) / "metadata.json"
    try:  # the store checked the file when it opened the folder (benchmark.storage.inspect_folder)
        before = loads_json(read_text(path, "metadata", folder=Path(directory)), str(path)) if path.exists() else {}
        earlier = before.get("invocations", [])
        kept = before.get("problem_fingerprints")
        drawn = before.get("scenarios")
    except (InputError, AttributeError):
        earlier, kept, drawn = [], None, None
    earlier = [
        inv
        for inv in earlier
        if inv.get("started_at") != current["started_at"] or inv.get("command") != current["command"]
    ]
    problems = problems if problems is not None else kept if isinstance(kept, dict) else {}
    drawn = {**(drawn if isinstance(drawn, dict) else {}), **(scenarios or {})}
    document = {**current, "problem_fingerprints": problems, "scenarios": drawn, "invocations": [*earlier, current]}
    atomic_write_text(path, json.dumps(document, indent=2) + "\n")
