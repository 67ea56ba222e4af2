"""A seeded family of switched linear-quadratic problems whose optima can be certified.

``switched_lq`` draws, from its seed, a stable system whose modes switch a constant input on:

    x' = A x + sum_j w_j b_j,   sum_j w_j = 1,  w_j in {0, 1},   x(0) = x0,
    minimise  int_0^T |x|^2 dt + |x(T)|^2.

A is ``-a I + S`` with S skew-symmetric (decay rate ``a`` > 0, so every solution is bounded), the
input vectors b_j and x0 are drawn uniformly from [-1, 1]. The modes enter the dynamics only
through the affine term, so in outer convexification the dynamics stay linear in (x, w) and,
with explicit Euler or RK4 (w constant on an interval), the discretised problem is linear in its
constraints and convex quadratic in its objective: the relaxed NLP is a convex QP. Its optimum
is a global lower bound, so ``bnb`` proves optimality and SCIP solves it globally, and exact
methods can be ranked on instances with certified answers. On small grids the certificate is
independent: ``tests/test_switched_lq.py`` enumerates every mode sequence (M^N of them) with a
NumPy simulation of the same discretisation and finds the same optimum.

Size knobs for scaling studies: ``n_states``, ``n_modes``, ``n_intervals``; the same seed gives
the same instance on every machine (NumPy's PCG64 generator).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ProblemError
from ..problem import ModeGroup, Problem
from ..registry import builder
from ..settings import Discretisation, PlantSimulation, ScenarioSettings

__all__ = ["SwitchedLq", "draw", "switched_lq"]

DECAY_PER_S = 0.5
"""The decay rate a of A = -a I + S: every mode's solution stays bounded."""


@dataclass(frozen=True)
class SwitchedLq:
    """The numbers of one instance: A (n x n), the mode inputs b (M x n), x0 (n,)."""

    a: np.ndarray
    b: np.ndarray
    x0: np.ndarray


def draw(n_states: int, n_modes: int, seed: int) -> SwitchedLq:
    """The instance of ``seed``: skew part and inputs uniform in [-1, 1], x0 uniform in [-1, 1]^n."""
    for name, value, low in (("n_states", n_states, 1), ("n_modes", n_modes, 2)):
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 50:
            raise ProblemError(f"{name}: expected an integer in [{low}, 50], got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise ProblemError(f"seed: expected an integer in [0, 2**32), got {seed!r}")
    rng = np.random.default_rng(seed)
    skew = rng.uniform(-1.0, 1.0, (n_states, n_states))
    a = -DECAY_PER_S * np.eye(n_states) + (skew - skew.T) / 2
    b = rng.uniform(-1.0, 1.0, (n_modes, n_states))
    x0 = rng.uniform(-1.0, 1.0, n_states)
    return SwitchedLq(a, b, x0)


@builder("switched_lq", "seeded switched linear system, quadratic cost: a convex relaxation, certified optima")
def switched_lq(
    n_states: int = 2,
    n_modes: int = 3,
    n_intervals: int = 20,
    horizon_s: float = 2.0,
    integrator: str = "rk4",
    seed: int = 0,
) -> Problem:
    """One instance of the family (see the module docstring); options are the size knobs and the seed."""
    numbers = draw(n_states, n_modes, seed)
    x = ca.SX.sym("x", n_states)
    w = ca.SX.sym("w", n_modes)
    t = ca.SX.sym("t")
    drift = ca.mtimes(ca.DM(numbers.a), x)
    inputs = [ca.SX(ca.DM(numbers.b[j])) for j in range(n_modes)]
    return Problem(
        name="switched_lq",
        scenario="switched_lq",
        x=x,
        w=w,
        t=t,
        drift=drift,
        mode_dynamics=inputs,
        mode_groups=[ModeGroup("input", tuple(f"b{j + 1}" for j in range(n_modes)))],
        state_names=[f"x{i + 1}" for i in range(n_states)],
        x0=numbers.x0,
        horizon_s=horizon_s,
        n_intervals=n_intervals,
        stage_cost=ca.dot(x, x),
        terminal_cost=ca.dot(x, x),
        settings=ScenarioSettings(Discretisation(integrator, 1), PlantSimulation(integrator, 1), horizon_s),
        description=f"switched linear-quadratic, {n_states} states, {n_modes} modes (seed {seed})",
        metadata={"a": numbers.a, "b": numbers.b, "seed": seed},
    )
