"""What every mintOC builder sets the same way: the names, the run length and the reference values."""

from __future__ import annotations

from typing import Any

import casadi as ca

from ...problem import Problem
from ...settings import ScenarioSettings


def symbols(n_states: int, n_modes: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The state x, the mode indicators w and the time t of a problem."""
    return ca.SX.sym("x", n_states), ca.SX.sym("w", n_modes), ca.SX.sym("t")


def mintoc_problem(
    scenario: str, x: ca.SX, w: ca.SX, t: ca.SX, *, horizon_s: float, reference: dict, name: str = "", **fields: Any
) -> Problem:
    """A mintOC problem: named after its scenario (or ``name``, a family's), run open loop over its
    horizon (the run length is the horizon), its reference values in ``metadata["reference"]``."""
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
