"""An agent's NLP solved by the solvers of another agent of the same shape (:class:`SharedShapeNlp`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from formulations.problem import Problem

    from ..transcription.nlp import NlpResult, RelaxedNlp
    from .fast_mpc import WarmStartedNlp
    from .settings import NlpSettings


class _BaseUnlessSet:
    """An attribute of a :class:`SharedShapeNlp` that reads its base's value until one is set on
    the agent itself (the choices' texts: measured on the base, said otherwise for the others)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.own = name, f"_{name}"

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return obj.__dict__.get(self.own, getattr(obj.base, self.name))

    def __set__(self, obj: Any, value: str) -> None:
        obj.__dict__[self.own] = value


class SharedShapeNlp:
    """An agent's NLP solved by the solvers of another agent of its shape (:mod:`formulations.shapes`):
    their NLP functions are the same, so are their solvers; only the warm start is the agent's own.
    Built in microseconds instead of a second per agent (a fleet of 100 robots compiles two NLPs)."""

    def __init__(self, base: WarmStartedNlp, problem: Problem):
        self.base, self.problem = base, problem
        self._last: NlpResult | None = None

    @property
    def nlp(self) -> RelaxedNlp:
        return self.base.nlp

    @property
    def settings(self) -> NlpSettings:
        return self.base.settings

    @property
    def jit_compiled(self) -> bool:
        return self.base.jit_compiled

    choice = _BaseUnlessSet()
    """Why the NLP solver is the one it is: the base's, unless said otherwise."""
    warm_choice = _BaseUnlessSet()
    """Why the warm start is the one it is: the base's, unless said otherwise."""

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> NlpResult:
        """The base's solve from this agent's warm start (the base's own is put back afterwards)."""
        base = self.base
        own, base._last = base._last, self._last
        try:
            res = base.solve(x0, t0_s, p)
            self._last = base._last
        finally:
            base._last = own
        return res

    def reset(self) -> None:
        self._last = None

    def solve_fixed(self, x0: np.ndarray, t0_s: float, p: np.ndarray, w: np.ndarray, relaxed: NlpResult) -> NlpResult:
        """The base's :meth:`WarmStartedNlp.solve_fixed` (it keeps no state)."""
        return self.base.solve_fixed(x0, t0_s, p, w, relaxed)

    def warm_up(self) -> None:
        """Nothing: the base's solvers were warmed up."""

    def jit_sources(self) -> list[tuple[Any, str]]:
        return []  # the base's libraries serve this agent

    def use_libraries(self, libraries: list) -> None:
        """Nothing: the base loads the libraries."""
