"""One MPC sample's relaxed solution of the whole problem, assembled from its parts (agents)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..transcription.nlp import NlpResult

__all__ = ["MpcResult"]


@dataclass
class MpcResult:
    """One sample's relaxed solution of the whole problem, assembled from its parts (agents)."""

    status: str
    return_status: str
    x: np.ndarray  # (N+1, nx)
    w: np.ndarray  # (N, nw) relaxed modes
    u: np.ndarray  # (N, nu)
    objective: float
    iterations: int
    parts: list[NlpResult] = field(default_factory=list)
    end_time_s: float = float("nan")  # the horizon length T (free-end-time problems: one part), else NaN

    @property
    def solver(self) -> str:
        """The NLP solvers that produced the parts' results, in agent order, each once, joined by
        ``+`` (``fatrop``; ``fatrop+ipopt`` when the fallback solved some agents)."""
        return "+".join(dict.fromkeys(part.solver for part in self.parts if part.solver))
