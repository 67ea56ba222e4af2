"""Fixed-step integrators of a problem's dynamics, as CasADi Functions built once.

``phi(x, w, u, p, t, h) -> (x(t + h), q)`` with the modes ``w`` and controls ``u`` held constant on
the step, where q is the stage-cost integral over the step (L + sum_j w_j L_j), integrated by the
same scheme as the states (a quadrature state): with one Euler step q = h L(x, t), the left
Riemann sum; with sub-steps or RK4 the cost is as accurate as the trajectory. Explicit Euler is the
paper's choice (Chen et al. 2020, text after eq. 12); RK4 is the
accurate one used for the plant of the closed loop and for mintOC reference values.
"""

from __future__ import annotations

from typing import Any, cast

import casadi as ca

from .problem import Problem, ProblemError
from .settings import INTEGRATORS


def step_function(problem: Problem, method: str = "euler", substeps: int = 1) -> ca.Function:
    """One step of length h, split into ``substeps`` equal sub-steps of ``method``."""
    if method not in INTEGRATORS:
        raise ProblemError(f"integrator: unknown integrator {method!r} (known: {', '.join(INTEGRATORS)})")
    if substeps < 1:
        raise ProblemError(f"substeps: must be >= 1, got {substeps}")
    f = problem.xdot_function
    stage = problem.stage_cost_function
    modes = problem.mode_cost_function

    def rhs(xk, tk):
        return f(xk, w, u, p, tk), stage(xk, u, p, tk) + ca.dot(modes(xk, u, p, tk), w)

    x = ca.SX.sym("x", problem.nx)
    w = ca.SX.sym("w", problem.nw)
    u = ca.SX.sym("u", problem.nu)
    p = ca.SX.sym("p", problem.np_)
    t = ca.SX.sym("t")
    h = ca.SX.sym("h")
    dh = h / substeps
    xk, tk, q = x, t, 0
    for _ in range(substeps):
        if method == "euler":
            k1, l1 = rhs(xk, tk)
            xk, q = xk + dh * k1, q + dh * l1
        else:
            k1, l1 = rhs(xk, tk)
            k2, l2 = rhs(xk + dh / 2 * k1, tk + dh / 2)
            k3, l3 = rhs(xk + dh / 2 * k2, tk + dh / 2)
            k4, l4 = rhs(xk + dh * k3, tk + dh)
            xk = xk + dh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q = q + dh / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
        tk = tk + dh
    return ca.Function(
        f"phi_{method}{substeps}", [x, w, u, p, t, h], [xk, q], ["x", "w", "u", "p", "t", "h"], ["xf", "qf"]
    )


def plant_step_function(problem: Problem) -> ca.Function:
    """The closed loop's plant step: :func:`step_function` with the problem's plant simulation settings."""
    return step_function(problem, problem.settings.plant.integrator, problem.settings.plant.substeps)


class NumericCall:
    """A CasADi Function evaluated on NumPy arrays through its FunctionBuffer: inputs copied into
    arrays it reads in place, outputs into arrays it owns, no DM conversion (a plant step of a
    closed loop costs microseconds instead of ~50 us). The same numbers as ``f(*args)``; one
    caller at a time."""

    def __init__(self, function: ca.Function):
        import numpy as np

        self.function = function
        buffer, self._trigger = function.buffer()
        self._buffer = cast(Any, buffer)  # casadi's stubs ask set_arg(i, buffer, size); it takes a memoryview
        self._inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, array in enumerate(self._inputs):
            self._buffer.set_arg(i, array.data)
        for i, array in enumerate(self._outputs):
            self._buffer.set_res(i, array.data)

    def __call__(self, *args):
        """The outputs (flat arrays, copies) for dense inputs ``args`` (arrays or numbers; None: zeros)."""
        import numpy as np

        for array, value in zip(self._inputs, args):
            if value is None:
                array.fill(0.0)
            else:
                array[:] = np.ravel(value)
        self._trigger()
        if self._buffer.ret() != 0:
            raise RuntimeError(f"{self.function.name()}: evaluation failed (return code {self._buffer.ret()})")
        return [out.copy() for out in self._outputs]
