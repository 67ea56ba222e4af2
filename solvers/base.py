"""The solver interface: compile a Problem once, then solve it per sample (or once, open loop).

A backend subclasses :class:`Solver` (typed ``Options`` dataclass, declared ``capabilities``,
``compile``) and returns a :class:`Compiled` whose ``solve`` is called with the current state,
time and parameters. The harness, not the solver, decides open or closed loop.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import os
import sys
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from formulations.errors import MiocpBenchError
from formulations.problem import Problem
from formulations.spec import convert, options_json
from formulations.spec import kinds as option_kinds

from .status import STATUSES as STATUSES  # re-exported: the one definition is solvers.status


class SolverError(MiocpBenchError, ValueError):
    """A solver was asked for something it cannot do (unknown option, bad value, missing package)."""


class Availability(enum.Enum):
    """Whether a solver can run here, and if not, why (in the spirit of Pyomo's new solver API)."""

    AVAILABLE = "available"
    MISSING_PACKAGE = "missing package"
    MISSING_LICENSE = "missing licence"
    BAD_VERSION = "wrong version"

    def __bool__(self) -> bool:
        return self is Availability.AVAILABLE


@dataclass(frozen=True)
class Capabilities:
    """What a solver can do, declared on the class (``Solver.capabilities``).

    The harness and the conformance suite read it instead of guessing: a solver that cannot run
    in closed loop is not asked to, ``switch_limits`` is checked against ``Problem.max_switches``,
    ``warm_start`` says that ``Compiled.reset`` has something to forget, and without
    ``continuous_controls`` the controls are held at ``Problem.u_init``. The default is a mode
    supervisor that runs open and closed loop and nothing more (:mod:`solvers.hooks` lists every
    extension point).
    """

    open_loop: bool = True
    """One solve from x0 at t = 0 gives a plan for the whole horizon that is applied as it is."""
    closed_loop: bool = True
    """Re-solved at every sample (MPC, Algorithm 1 of Chen et al. 2020); the first interval is applied."""
    continuous_controls: bool = False
    """Optimises the continuous controls u; without it every plan holds u at ``Problem.u_init``
    (or the solver refuses the problem), which the conformance suite checks."""
    switch_limits: bool = False
    """Honours ``Problem.max_switches`` (mode changes per group over the horizon) in every plan."""
    warm_start: bool = False
    """Reuses the previous solve (shifted) as a start; ``Compiled.reset`` forgets it (the
    conformance suite checks that the solver's Compiled has a ``reset`` of its own)."""
    free_end_time: bool = False
    """Optimises the horizon length T of a free-end-time problem (``Problem.free_end_time``) and
    reports it in ``Solution.end_time_s``; the harness refuses such problems for other solvers."""


@dataclass(frozen=True)
class NoOptions:
    """A solver without options."""


@dataclass
class Solution:
    """What one solve returns. Arrays are per interval (rows) of the problem's grid.

    ``w`` is the binary mode plan (N x n_w) the harness applies; ``w_rel`` the relaxed controls
    where the method has them; ``objective`` the solver's value of its plan and ``relaxed_objective``
    a lower bound where it has one (the relaxed NLP value, locally for nonconvex problems).
    """

    status: str
    w: np.ndarray
    u: np.ndarray
    w_rel: np.ndarray | None = None
    x: np.ndarray | None = None
    objective: float = float("nan")
    relaxed_objective: float = float("nan")
    eta: float = float("nan")
    iterations: int = 0
    message: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    end_time_s: float = float("nan")
    """The plan's horizon length T on a free-end-time problem (its intervals last T / N); NaN otherwise."""
    interval_s: np.ndarray | None = None
    """The durations of the plan's N intervals where the method chooses them (switching-time
    optimisation; they sum to the horizon, or to ``end_time_s``); None: N equal intervals."""


class Compiled(ABC):
    """A solver bound to one problem; holds everything built at compile time and the warm start."""

    def __init__(self, problem: Problem):
        self.problem = problem

    @abstractmethod
    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> Solution:
        """Solve from state x0 at absolute time t0_s with parameters p (warm-started if the solver can)."""

    def reset(self) -> None:  # noqa: B027 - optional: a solver without a warm start has nothing to forget
        """Forget the warm start (called before a new closed-loop run)."""


class Solver(ABC):
    """Base class of every backend. ``Solver(**options)`` validates the options into ``Options``."""

    name: ClassVar[str]
    """The registered name (entry-point name, ``--solver NAME``)."""
    Options: ClassVar[type] = NoOptions
    """A dataclass whose fields all have defaults; ``Solver(**options)`` fills it."""
    summary: ClassVar[str] = ""
    """One line for ``miocp-bench list``."""
    capabilities: ClassVar[Capabilities] = Capabilities()
    """What the solver can do (default: open and closed loop, nothing else)."""
    install_hint: ClassVar[str] = ""
    """What to install when ``available()`` says a package is missing (``show`` prints it)."""
    baseline: ClassVar[bool] = False
    """The reference the others are compared with: the report draws each other solver's runs
    beside this one's (hook, :func:`solvers.hooks.is_baseline`)."""
    trajectory_figures: ClassVar[bool] = True
    """False: the report leaves its runs out of the per-solver trajectory figures of a section that
    has other runs to draw; they stay in its tables (hook, :func:`solvers.hooks.draws_trajectories`)."""

    def __init__(self, **options: Any):
        self.options = self.typed_options(options)
        self.seed = 0
        """The run's seed (repetition), set by the harness before ``compile``: a randomized
        solver draws from ``numpy.random.default_rng(self.seed)``."""

    @classmethod
    def typed_options(cls, options: Mapping[str, Any]) -> Any:
        """``options`` (strings from a spec, or typed values) as this solver's ``Options``, checked:
        what ``Solver(**options)`` stores. A solver whose options fill one another (presets)
        overrides this, not ``__init__``; a SolverError names a bad option."""
        return parse_options(cls.Options, options, cls.name)

    @classmethod
    def available(cls) -> Availability:
        """Whether this solver can run on this machine."""
        return Availability.AVAILABLE

    @classmethod
    def expand_options(cls, problem: Problem, options: Mapping[str, Any]) -> list[dict[str, Any]]:
        """The runs one ``--solver`` entry stands for on ``problem`` (one, unless a solver says more)."""
        return [dict(options)]

    @classmethod
    def explain_defaults(cls, problem: Problem) -> str:
        """How the default options solve ``problem``, in one line; "" says nothing (hook,
        :func:`solvers.hooks.explain_defaults`)."""
        return ""

    @classmethod  # noqa: B027 - optional: most solvers start no processes or threads of their own
    def limit_threads(cls, env: dict[str, str], cores: int) -> None:
        """Cap the processes and threads one run starts itself at ``cores``, in the environment
        of its worker ``env``; nothing by default (hook, :func:`solvers.hooks.limit_threads`)."""

    @abstractmethod
    def compile(self, problem: Problem) -> Compiled:
        """Build everything that does not change between solves (NLPs, models, functions)."""

    def options_json(self) -> str:
        """The options that differ from the defaults, as canonical JSON (the ``options`` column)."""
        return options_json(changed_options(self.options, self.Options()))


def changed_options(options: Any, reference: Any) -> dict[str, Any]:
    """The fields of the dataclass ``options`` whose values differ from ``reference``'s."""
    return {
        f.name: getattr(options, f.name)
        for f in dataclasses.fields(options)
        if getattr(options, f.name) != getattr(reference, f.name)
    }


def convert_solver_option(value: Any, annotation: Any, key: str) -> Any:
    """One option value as its field's type; a ValueError says ``option KEY=VALUE is not a valid TYPE``."""
    try:
        return convert(value, annotation, key)
    except ValueError:
        kinds = " or ".join(k if isinstance(k, str) else k.__name__ for k in option_kinds(annotation))
        raise ValueError(f"option {key}={value!r} is not a valid {kinds}") from None


def parse_options(options_cls: type, options: Mapping[str, Any], solver: str) -> Any:
    """Typed options from keyword values (strings from the CLI are converted to the field types)."""
    fields = {f.name: f for f in dataclasses.fields(options_cls)}
    unknown = sorted(set(options) - set(fields))
    if unknown:
        known = ", ".join(fields) or "none"
        raise SolverError(f"{solver}: unknown option {unknown[0]!r} (known: {known})")
    try:
        values = {k: convert_solver_option(v, fields[k].type, k) for k, v in options.items()}
    except ValueError as exc:
        raise SolverError(f"{solver}: {exc}") from None
    try:
        return options_cls(**values)
    except (TypeError, ValueError) as exc:
        raise SolverError(f"{solver}: {exc}") from None


NOTICE_ENV = "MIOCP_BENCH_NOTICES"
"""Set by the harness in a worker process: the file :func:`notify` appends to, which the suite
process shows while the run goes on."""


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def notify(message: str) -> None:
    """Tell the user what a long compile step is doing (e.g. that NLP functions are compiled to
    C, and for how long), while it happens: in a worker of the harness, one line the suite
    process shows (and logs); elsewhere, a line on stderr."""
    path = os.environ.get(NOTICE_ENV)
    line = " ".join(str(message).split())
    if path:
        try:
            with open(path, "a", encoding="utf-8") as out:
                out.write(line + "\n")
            return
        except OSError:
            pass
    print(f"miocp-bench: {line}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def quiet_native_output() -> Iterator[None]:
    """Silence what native libraries (Bonmin, Cbc, SCIP) print on the process's stdout, at the
    file-descriptor level, so that ``--json`` output stays one JSON object per line."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                sys.stdout.flush()
                os.dup2(saved, 1)
    finally:
        os.close(saved)
