"""Size limits: a problem or run so large that building it would exhaust the machine is refused
at once, with one line naming the limit, instead of growing memory for minutes.

The limits are generous (far beyond every shipped scenario) and each is a module constant, so a
user with a bigger machine can raise it before building (``formulations.limits.MAX_ROBOTS = 5000``).
:func:`check_nlp_memory` compares an estimate of the symbolic NLP's size with the memory the
machine has available (Linux ``MemAvailable``).
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import LimitError

MAX_INTERVALS = 100_000
"""``n_intervals`` of a problem (or ``solve --N``)."""
MAX_SUBSTEPS = 10_000
"""Integrator steps per interval (a problem's ``substeps`` / ``plant_substeps``, a solver's ``substeps``)."""
MAX_INTEGRATOR_STEPS = 2_000_000
"""Integrator steps over the horizon, ``n_intervals * substeps``: each is a copy of the dynamics in the NLP."""
MAX_SAMPLES = 1_000_000
"""Closed-loop samples of a run, ``t_final_s / dt_s``."""
MAX_ROBOTS = 1_000
"""Robots (agents) of a generated multi-robot scenario."""
MAX_OBSTACLES = 10_000
"""Obstacles of a scenario (given or generated)."""
BYTES_PER_NODE = 8_000
"""Memory per node of :func:`nlp_nodes_estimate`, with the derivative graphs and the solver's work
arrays: measured 7.9-8.1 kB on egerstedt (N = 1,000 to 20,000, Ipopt with exact Hessian: the
largest seen), 1.9 kB on lotka_volterra (N = 400, 120 substeps)."""
MEMORY_FRACTION = 0.8
"""An NLP whose estimate exceeds this fraction of the available memory is refused."""


def check_count(name: str, value: int | float, limit: int, constant: str) -> None:
    """A LimitError if ``value`` exceeds ``limit``, naming the quantity and the constant to raise."""
    if value > limit:
        shown = f"{value:,}" if isinstance(value, int) else f"{value:g}"
        raise LimitError(
            f"{name}: {shown} exceeds the limit of {limit:,} "
            f"(formulations.limits.{constant}; raise it there if this machine can take it)"
        )


def available_memory_bytes() -> int | None:
    """Memory available to a new process (Linux ``MemAvailable``), None where unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def nlp_nodes_estimate(
    n_intervals: int, substeps: int, n_states: int, n_modes: int, n_controls: int, n_nodes_dynamics: int
) -> int:
    """Expression-graph nodes of a multiple-shooting NLP: every integrator step holds a copy of the
    dynamics (``n_nodes_dynamics`` nodes), every interval its variables."""
    per_interval = substeps * max(n_nodes_dynamics, n_states) + 4 * (n_states + n_modes + n_controls)
    return int(n_intervals) * int(per_interval)


def check_nlp_memory(problem, substeps: int | None = None, available_bytes: int | None = None) -> None:
    """A ProblemError if the NLP of ``problem`` (with ``substeps`` per interval, default the problem's)
    would not fit in the available memory, by :func:`nlp_nodes_estimate` x :data:`BYTES_PER_NODE`."""
    substeps = int(substeps or problem.settings.discretisation.substeps)
    check_count("substeps", substeps, MAX_SUBSTEPS, "MAX_SUBSTEPS")
    check_count("n_intervals * substeps", problem.n_intervals * substeps, MAX_INTEGRATOR_STEPS, "MAX_INTEGRATOR_STEPS")
    available = available_memory_bytes() if available_bytes is None else available_bytes
    if available is None:
        return
    nodes = nlp_nodes_estimate(
        problem.n_intervals, substeps, problem.nx, problem.nw, problem.nu, problem.xdot_function.n_instructions()
    )
    need = nodes * BYTES_PER_NODE
    if need > MEMORY_FRACTION * available:
        raise LimitError(
            f"{problem.name}: its NLP needs about {need / 2**30:.1f} GiB ({nodes:,} expression nodes, "
            f"n_intervals {problem.n_intervals} x substeps {substeps}), more than "
            f"{MEMORY_FRACTION:.0%} of the {available / 2**30:.1f} GiB available "
            "(formulations.limits.MEMORY_FRACTION)"
        )


OPTION_LIMITS = {
    "n_intervals": "MAX_INTERVALS",
    "substeps": "MAX_SUBSTEPS",
    "plant_substeps": "MAX_SUBSTEPS",
    "n_robots": "MAX_ROBOTS",
    "n_obstacles": "MAX_OBSTACLES",
}
"""Builder options (and template placeholders) checked before the builder runs."""


def check_builder_options(options: dict) -> None:
    """The size options of a scenario within their limits, before anything is built."""
    for key, constant in OPTION_LIMITS.items():
        value = options.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            check_count(key, value, globals()[constant], constant)


def check_grid(n_intervals: int, substeps: int, plant_substeps: int, n_samples: float) -> None:
    """A problem's grid within the limits (called by Problem's validation)."""
    check_count("n_intervals", n_intervals, MAX_INTERVALS, "MAX_INTERVALS")
    check_count("substeps", substeps, MAX_SUBSTEPS, "MAX_SUBSTEPS")
    check_count("plant_substeps", plant_substeps, MAX_SUBSTEPS, "MAX_SUBSTEPS")
    check_count("n_intervals * substeps", n_intervals * substeps, MAX_INTEGRATOR_STEPS, "MAX_INTEGRATOR_STEPS")
    check_count("closed-loop samples (t_final_s / dt_s)", n_samples, MAX_SAMPLES, "MAX_SAMPLES")
