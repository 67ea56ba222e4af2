"""How a scenario is simulated around its optimal control problem: the settings beside a :class:`Problem`.

A :class:`~formulations.problem.Problem` is the optimal control problem (OCP) itself; what is not
part of the OCP but of how a scenario is run sits here, in three small records held by one
:class:`ScenarioSettings` (``problem.settings``):

- :class:`Discretisation`: how the NLP integrates the dynamics over a control interval (the
  transcription's default; a solver's ``integrator`` and ``substeps`` options override it);
- :class:`PlantSimulation`: how the closed loop's plant integrates the dynamics between samples;
- the run length ``t_final_s`` of a closed-loop run.

Each validates itself when it is built and raises :class:`~formulations.errors.ProblemError`
naming the field (``plant_substeps`` for the plant's sub-steps, as the Problem keyword is called).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .errors import ProblemError

__all__ = ["INTEGRATORS", "Discretisation", "PlantSimulation", "ScenarioSettings"]

INTEGRATORS = ("euler", "rk4")
"""The fixed-step integrators (:func:`formulations.integrators.step_function`)."""


@dataclass(frozen=True)
class _Integration:
    """A fixed-step integrator and its steps per interval, checked when built."""

    integrator: str
    substeps: int
    _prefix: ClassVar[str] = ""
    """Prefix of the field names in error messages (the Problem keyword's name)."""

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise ProblemError(
                f"{self._prefix}integrator: unknown integrator {self.integrator!r} (known: {', '.join(INTEGRATORS)})"
            )
        steps = self.substeps
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise ProblemError(f"{self._prefix}substeps: must be an integer >= 1, got {steps!r}")
        object.__setattr__(self, "substeps", int(steps))

    def __str__(self) -> str:
        """``rk4 x 4``: the integrator and its steps."""
        return f"{self.integrator} x {self.substeps}"


@dataclass(frozen=True)
class Discretisation(_Integration):
    """How the NLP integrates the dynamics over one control interval (multiple shooting)."""

    integrator: str = "euler"
    """``euler`` (the paper's explicit Euler) or ``rk4``."""
    substeps: int = 1
    """Integrator steps per control interval."""


@dataclass(frozen=True)
class PlantSimulation(_Integration):
    """How the closed loop's plant integrates the dynamics over one sample."""

    integrator: str = "rk4"
    """``euler`` or ``rk4`` (the accurate default)."""
    substeps: int = 4
    """Integrator steps per sample."""
    _prefix: ClassVar[str] = "plant_"


@dataclass(frozen=True)
class ScenarioSettings:
    """What a scenario adds to its OCP: the NLP's discretisation, the plant simulation, the run length."""

    discretisation: Discretisation = field(default_factory=Discretisation)
    """The transcription's integrator and sub-steps (solvers may override them by their options)."""
    plant: PlantSimulation = field(default_factory=PlantSimulation)
    """The closed-loop plant's integrator and sub-steps."""
    t_final_s: float | None = None
    """Length of a closed-loop run in s; None: one horizon. The Problem checks it is at least one sample."""

    def __post_init__(self) -> None:
        for name, kind in (("discretisation", Discretisation), ("plant", PlantSimulation)):
            if not isinstance(getattr(self, name), kind):
                raise ProblemError(f"{name}: expected a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        t_final_s = self.t_final_s
        if t_final_s is not None:
            if isinstance(t_final_s, bool) or not isinstance(t_final_s, (int, float, np.integer, np.floating)):
                raise ProblemError(f"t_final_s: expected a number of seconds or None, got {t_final_s!r}")
            object.__setattr__(self, "t_final_s", float(t_final_s))

    def run_length_s(self, horizon_s: float) -> float:
        """The closed-loop run length: ``t_final_s``, or one horizon where it is not set."""
        return self.t_final_s or horizon_s

    def override(
        self,
        integrator: str | None = None,
        substeps: int | None = None,
        plant_integrator: str | None = None,
        plant_substeps: int | None = None,
        t_final_s: float | None = None,
    ) -> ScenarioSettings:
        """A copy with the values given (not None) in place of this one's, by the Problem keywords' names."""
        nlp, plant = self.discretisation, self.plant
        return ScenarioSettings(
            Discretisation(
                nlp.integrator if integrator is None else integrator, nlp.substeps if substeps is None else substeps
            ),
            PlantSimulation(
                plant.integrator if plant_integrator is None else plant_integrator,
                plant.substeps if plant_substeps is None else plant_substeps,
            ),
            self.t_final_s if t_final_s is None else t_final_s,
        )


def check_t_final(t_final_s: float | None, dt_s: float) -> None:
    """A ProblemError unless the run length is at least one sample of ``dt_s`` (or None)."""
    if t_final_s is not None and (not math.isfinite(t_final_s) or t_final_s < dt_s):
        raise ProblemError(f"t_final_s: must be at least one sample ({dt_s} s), got {t_final_s!r}")
