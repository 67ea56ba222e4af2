"""What every mintOC builder sets the same way: the names, the run length and the reference values."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from ...problem import Problem
from ...registry import builder
from ...settings import Discretisation, PlantSimulation, ScenarioSettings


def symbols(n_states: int, n_modes: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The state x, the mode indicators w and the time t of a problem."""
    return ca.SX.sym("x", n_states), ca.SX.sym("w", n_modes), ca.SX.sym("t")


def rk4_builder(
    scenario: str, summary: str, substeps: int, plant_substeps: int
) -> Callable[[Callable[..., Problem]], Callable[..., Problem]]:
    """:func:`~formulations.registry.builder` of a mintOC scenario integrated with RK4: ``substeps``
    steps per control interval in the NLP and ``plant_substeps`` in the plant (the defaults of the
    options of those names)."""
    return builder(
        scenario, summary, discretisation=Discretisation("rk4", substeps), plant=PlantSimulation("rk4", plant_substeps)
    )


def mintoc_problem(
    scenario: str,
    xwt: tuple[ca.SX, ca.SX, ca.SX],
    *,
    horizon_s: float,
    reference: dict,
    name: str = "",
    **fields: Any,
) -> Problem:
    """A mintOC problem in the symbols ``xwt`` (from :func:`symbols`): named after its scenario (or
    ``name``, a family's), run open loop over its horizon (the run length is the horizon), its
    reference values in ``metadata["reference"]``."""
    x, w, t = xwt
    return Problem(
        name=name or scenario,
        scenario=scenario,
        x=x,
        w=w,
        t=t,
        horizon_s=horizon_s,
        settings=ScenarioSettings(t_final_s=horizon_s),
        metadata={"reference": reference},
        **fields,
    )
