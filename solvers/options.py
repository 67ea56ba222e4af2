"""Option fields that many backends share, written once with their checks.

A backend's ``Options`` dataclass inherits the groups it has (``@dataclass(frozen=True) class
MyOptions(DiscretisationOptions, TimeLimitOptions)``) and adds its own fields. ``None`` means
"the problem's own" (its integrator, its substeps); a field's help for ``miocp-bench show`` is the
docstring under it. Every group checks its fields in ``__post_init__`` and then calls
``super().__post_init__()``, so the checks of all inherited groups run; a subclass with a
``__post_init__`` of its own calls ``super().__post_init__()`` too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from formulations.problem import INTEGRATORS

__all__ = [
    "CheckedOptions",
    "DiscretisationOptions",
    "IpoptOptions",
    "mip_solve_arguments",
    "MipGapOptions",
    "TimeLimitOptions",
    "check_integrator_option",
]


def check_integrator_option(integrator: str | None) -> None:
    """An ``integrator`` option: None (the problem's own) or a known integrator; ValueError otherwise."""
    if integrator is not None and integrator not in INTEGRATORS:
        raise ValueError(
            f"integrator must be one of {', '.join(INTEGRATORS)} (or none: the problem's own), got {integrator!r}"
        )


@dataclass(frozen=True)
class CheckedOptions:
    """The end of the chain of ``__post_init__`` checks of the option groups."""

    def __post_init__(self) -> None:
        return None


@dataclass(frozen=True)
class DiscretisationOptions(CheckedOptions):
    """How the backend discretises the dynamics of its NLP or model. ``None`` is the problem's own;
    the spellings of earlier versions, ``integrator=""`` and ``substeps=0``, mean the same and are
    stored as ``None`` (so suites and results folders written with them keep working)."""

    integrator: str | None = None
    """euler or rk4 (none: the problem's own)"""
    substeps: int | None = None
    """integrator steps per interval (none: the problem's own)"""

    def __post_init__(self) -> None:
        if self.integrator == "":
            object.__setattr__(self, "integrator", None)
        if self.substeps == 0 and not isinstance(self.substeps, bool):
            object.__setattr__(self, "substeps", None)
        check_integrator_option(self.integrator)
        if self.substeps is not None and self.substeps < 1:
            raise ValueError(f"substeps must be >= 1 (or none: the problem's own), got {self.substeps!r}")
        super().__post_init__()


@dataclass(frozen=True)
class TimeLimitOptions(CheckedOptions):
    """A wall-clock limit on one solve; what reaching it means (status timeout or limit) is the backend's."""

    time_limit_s: float = 60.0
    """wall-clock limit of one solve (s)"""

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s must be > 0, got {self.time_limit_s!r}")
        super().__post_init__()


@dataclass(frozen=True)
class IpoptOptions(CheckedOptions):
    """The iteration limit and tolerance of a converged NLP solve."""

    max_iter: int = 3000
    """NLP iterations per solve"""
    tol: float = 1e-8
    """NLP convergence tolerance (problems with tiny objectives, e.g. Fuller's ~1e-5, need less)"""

    def __post_init__(self) -> None:
        if self.max_iter < 1:
            raise ValueError(f"max_iter must be >= 1, got {self.max_iter!r}")
        if not 0 < self.tol < 1:
            raise ValueError(f"tol must be in (0, 1), got {self.tol!r}")
        super().__post_init__()


@dataclass(frozen=True)
class MipGapOptions(CheckedOptions):
    """The optimality gaps at which a mixed-integer solver stops."""

    gap: float = 1e-6
    """relative optimality gap"""
    abs_gap: float = 0.0
    """absolute optimality gap"""

    def __post_init__(self) -> None:
        if not (self.gap >= 0 and self.abs_gap >= 0):  # NaN refused too
            raise ValueError(f"gap and abs_gap must be >= 0, got {self.gap!r} and {self.abs_gap!r}")
        super().__post_init__()


def mip_solve_arguments(gap: MipGapOptions, time_limit_s: float, solver_options: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of one ``pyomo.contrib.solver`` solve of a mixed-integer solver: its time
    limit and gaps, the solver's own ``solver_options``, and the results left unloaded and unraised
    (the backend reads the status and loads a solution itself)."""
    return dict(
        time_limit=time_limit_s,
        rel_gap=gap.gap,
        abs_gap=gap.abs_gap,
        load_solutions=False,
        raise_exception_on_nonoptimal_result=False,
        solver_options=solver_options,
    )
