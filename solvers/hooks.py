"""Every extension point of miocp-bench: what a plugin declares, who calls it, when, and what it returns.

The harness (``benchmark``) and the report (``reports``) name no solver and no problem family:
they reach each one through the hooks listed here, the built-ins as any plugin. There are three
kinds of plugin, each an entry-point group (the built-ins are registered in this package's
``pyproject.toml`` the same way):

- **a solver**, group :data:`SOLVERS_GROUP` (``miocp_bench.solvers``, name = ``--solver NAME``):
  a :class:`solvers.Solver` subclass. Its hooks are class attributes and methods with defaults
  on ``Solver``:

  - ``Options``, ``summary``, ``install_hint``, ``capabilities``: read by ``list``, ``show``,
    the runner (``benchmark.runner``: ``open_loop``, ``closed_loop``, ``free_end_time`` decide
    whether a run is made) and the conformance suite (``benchmark.conformance``:
    ``switch_limits``, ``warm_start``, ``continuous_controls`` are promises it checks);
  - ``available()`` -> :class:`~solvers.base.Availability`: asked before a solver is
    constructed (:func:`solvers.create`), by ``list`` and ``show``;
  - ``expand_options(problem, options)`` -> the runs one ``--solver`` entry stands for, asked
    by the runner when it expands a suite into cases, for every scenario;
  - ``compile(problem)`` -> a :class:`~solvers.base.Compiled`, in the run's worker, once per
    run; then ``Compiled.reset()`` before a closed loop and ``Compiled.solve(x0, t0_s, p)`` ->
    :class:`~solvers.base.Solution` at every sample (``benchmark.simulate``);
  - ``options_json()`` -> the ``options`` column, when the row is written;
  - ``limit_threads(env, cores)``, ``explain_defaults(problem)``, ``baseline`` and
    ``trajectory_figures``: see :func:`limit_threads`, :func:`explain_defaults`,
    :func:`is_baseline` and :func:`draws_trajectories` below, which call them.

- **a problem**, group :data:`PROBLEMS_GROUP` (``miocp_bench.problems``, name = scenario): a
  callable whose keyword parameters are the scenario's options and which returns a
  :class:`formulations.Problem`, called by the planner, the worker and the report
  (:mod:`formulations.registry`). ``Problem.name`` is its *family* as the results' ``problem``
  column spells it (the report's sections and figures go by it; :func:`formulations.builder`
  names the family a suite's ``problems = [...]`` selects); ``Problem.rule`` is the rule
  supervisor a baseline solver runs.

- **a problem family's report figures**, group :data:`FIGURES_GROUP` (``miocp_bench.figures``,
  name = the family): a :class:`SectionFigures` callable, see :func:`family_figures`.

Why here: the solver hooks' defaults live on :class:`solvers.base.Solver`, which a plugin
subclasses, and the names are resolved by :mod:`solvers.registry`; this module sits beside them,
the lowest layer where every declaration can live, and both the harness and the report read it
downwards. The problem group is formulations' own (imported from below). The figure hook is
called by the report only and is declared here by its signature, its argument types the
report's (named for type checkers only), so that the report finds a family's figures without
naming the family.
"""

from __future__ import annotations

import warnings
from functools import lru_cache
from typing import TYPE_CHECKING, Protocol

from formulations.problem import Problem
from formulations.registry import GROUP as PROBLEMS_GROUP

from . import registry
from .base import Solver, SolverError
from .registry import GROUP as SOLVERS_GROUP
from .registry import PluginError

if TYPE_CHECKING:
    from importlib.metadata import EntryPoint

    from reports.blocks import Block
    from reports.runs import Run
    from reports.scenario import ScenarioInfo

FIGURES_GROUP = "miocp_bench.figures"
"""Entry points of problem families' report figures: name = the family, value = a :class:`SectionFigures`."""

__all__ = [
    "FIGURES_GROUP",
    "PROBLEMS_GROUP",
    "SOLVERS_GROUP",
    "SectionFigures",
    "baselines",
    "draws_trajectories",
    "explain_defaults",
    "family_figures",
    "is_baseline",
    "limit_threads",
    "registered_solvers",
    "solver_class",
]


# --------------------------------------------------------------------------- solvers
def solver_class(solver: str) -> type[Solver] | None:
    """The class of ``solver`` (a registered name or ``module:Class``); None where it does not
    load here, so that its hooks are the defaults (the run itself says why it does not load)."""
    try:
        return registry.get(solver)
    except SolverError:
        return None


def registered_solvers() -> dict[str, type[Solver]]:
    """Every registered solver whose class loads, by name (a broken one is ``list``'s to report)."""
    return {name: cls for name in registry.names() if (cls := solver_class(name)) is not None}


def limit_threads(solver: str, env: dict[str, str], cores: int) -> None:
    """Hook ``Solver.limit_threads(env, cores)`` (classmethod; default: nothing).

    Called by ``benchmark.executor`` before it starts the worker process of one run of
    ``solver`` while runs share the machine (``--jobs N``: ``cores`` is the machine's cores / N).
    The solver caps the processes and threads that one run starts itself by setting variables in
    ``env``, the worker's environment (with ``setdefault``: a user's own setting wins); BLAS and
    OpenMP are already capped at one thread. Returns nothing. A hook that raises is a warning and
    the run goes ahead uncapped."""
    cls = solver_class(solver)
    if cls is None:
        return
    try:
        cls.limit_threads(env, cores)
    except Exception as exc:  # noqa: BLE001 - a plugin's mistake must not stop the other runs
        warnings.warn(f"solver {solver!r}: limit_threads raised {type(exc).__name__}: {exc}", stacklevel=2)


def explain_defaults(problem: Problem) -> list[tuple[str, str]]:
    """Hook ``Solver.explain_defaults(problem) -> str`` (classmethod; default: "").

    Called by ``miocp-bench show SCENARIO`` (``miocp_bench.show``) on every registered solver,
    once the scenario's problem is built; the solver returns one line saying how its default
    options solve ``problem`` (what its automatic choices pick, and why), or "" to say nothing.
    Returns (solver name, its line) for each solver with something to say; a hook that raises
    says so in its line."""
    out = []
    for name, cls in registered_solvers().items():
        try:
            text = str(cls.explain_defaults(problem) or "")
        except Exception as exc:  # noqa: BLE001 - show never fails on what it only describes
            text = f"(could not tell: {type(exc).__name__}: {exc})"
        if text:
            out.append((name, text))
    return out


def is_baseline(solver: str) -> bool:
    """Hook ``Solver.baseline: bool`` (class attribute; default False).

    Read by the report (``reports.runs.baseline``) for each run of a section, and by ``show``
    (:func:`baselines`): a baseline is the reference the others are compared with, and a
    family's figures that pair each solver with it draw its runs beside every other solver's
    (``logic``, the problem's own rule supervisor, is one). Returns the solver's declaration;
    False for a solver that does not load here."""
    cls = solver_class(solver)
    return cls is not None and bool(cls.baseline)


def baselines() -> list[str]:
    """The registered solvers that declare ``baseline`` (:func:`is_baseline`), by name."""
    return [name for name, cls in registered_solvers().items() if cls.baseline]


def draws_trajectories(solver: str) -> bool:
    """Hook ``Solver.trajectory_figures: bool`` (class attribute; default True).

    Read by a family's report figures (``reports.runs.split_figureless``) for each run of a
    section: False leaves the solver's runs out of the trajectory figures drawn per solver when
    the section has other runs to draw (``fixed``, one run per mode, would multiply them); they
    stay in the tables and the solve-time figure. Returns the solver's declaration; True for a
    solver that does not load here."""
    cls = solver_class(solver)
    return cls is None or bool(cls.trajectory_figures)


# --------------------------------------------------------------------------- report figures
class SectionFigures(Protocol):
    """A problem family's report figures: the value of its :data:`FIGURES_GROUP` entry point."""

    def __call__(self, runs: list[Run], info: ScenarioInfo, mode: str) -> list[Block] | None:
        """Called by the report (:func:`reports.render`) for every section (problem, scenario,
        mode) of the family that has at least one stored trajectory, with the section's runs
        (:class:`reports.runs.Run`, trajectories loaded), what the scenario's definition says
        (:class:`reports.scenario.ScenarioInfo`) and ``mode`` (``open_loop`` or ``closed_loop``).
        Returns the section's figure blocks (:class:`reports.blocks.Block`, filled with
        :func:`reports.blocks.add_figure`, which turns a figure that fails into a note), or None
        for the report's generic figures."""


@lru_cache(maxsize=1)
def _figure_entry_points() -> dict[str, EntryPoint]:
    return registry.entry_points_by_name(FIGURES_GROUP, "figures of problem family")


def family_figures(family: str) -> SectionFigures | None:
    """The :class:`SectionFigures` registered for problem family ``family`` (the results' ``problem``
    column, ``Problem.name``), None when it has none; a PluginError when it fails to load or is
    not callable."""
    entry = _figure_entry_points().get(family)
    if entry is None:
        return None
    try:
        hook = entry.load()
    except Exception as exc:  # noqa: BLE001 - a broken plugin must not take the report down
        raise PluginError(
            f"figures of problem family {family!r} failed to load from {entry.value}: {type(exc).__name__}: {exc}"
        ) from None
    if not callable(hook):
        raise PluginError(f"figures of problem family {family!r} ({entry.value}) is not callable")
    return hook
