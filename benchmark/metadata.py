"""Run metadata (``DIR/metadata.json``): what ran, where, with which solver versions.

Keys of the latest invocation at the top level (``command``, ``started_at``, ``finished_at``,
``version``, ``machine`` {cpu, cores, platform, python}, ``solver_versions``, ``jobs`` — how many
runs shared the machine; null on a remote Dask cluster, whose workers' sharing the client does
not know —, ``scheduler``, ``suite``), and every invocation into the folder (first run, resumes)
in ``invocations``. The report prints them.
"""

from __future__ import annotations

import json
import os
import platform
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from .inputs import InputError, loads_json, read_text
from .storage import atomic_write_text

SOLVER_PACKAGES = ("casadi", "pyomo", "highspy", "pyscipopt", "numba", "numpy", "pandas", "distributed")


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


def invocation(command: str, suite: str, jobs: int, scheduler: str | None, n_cases: int, n_skipped: int) -> dict:
    """The metadata of one ``miocp-bench run`` (``finished_at`` is filled in by :func:`record`)."""
    from .runner import package_version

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


def record(directory: str | os.PathLike, current: dict) -> None:
    """Write ``current`` as the latest invocation of the folder, keeping earlier ones."""
    path = Path(directory) / "metadata.json"
    try:  # the store checked the file when it opened the folder (benchmark.storage.inspect_folder)
        earlier = loads_json(read_text(path, "metadata"), str(path)).get("invocations", []) if path.exists() else []
    except (InputError, AttributeError):
        earlier = []
    earlier = [
        inv
        for inv in earlier
        if inv.get("started_at") != current["started_at"] or inv.get("command") != current["command"]
    ]
    atomic_write_text(path, json.dumps({**current, "invocations": [*earlier, current]}, indent=2) + "\n")
