"""The result of one NLP solve (:class:`NlpResult`), also of one MPC sample assembled from its agents' solves."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["NlpResult"]


@dataclass
class NlpResult:
    """One NLP solve: trajectories per node/interval, objective, status and timing."""

    status: str
    return_status: str
    x: np.ndarray  # (N+1, nx)
    w: np.ndarray  # (N, nw) relaxed modes
    u: np.ndarray  # (N, nu)
    s: np.ndarray  # (N+1, n_soft)
    objective: float
    iterations: int
    solve_s: float
    primal: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    end_time_s: float = float("nan")  # the horizon length T (free-end-time problems), else NaN
    solver: str = ""
    """The nlpsol plugin that produced it (``ipopt``, ``fatrop``, ...; ``rti``: a real-time iteration's step)."""
    parts: list[NlpResult] = field(default_factory=list)
    """The agents' results a decomposed sample was assembled from (:meth:`assembled`); empty for one NLP."""

    @classmethod
    def assembled(
        cls,
        status: str,
        return_status: str,
        trajectories: tuple[np.ndarray, np.ndarray, np.ndarray],
        objective: float,
        iterations: int,
        parts: list[NlpResult],
    ) -> NlpResult:
        """The whole problem's result of one sample from its agents' ``parts`` and their joined
        trajectories (x, w, u): no primal vector or multipliers of its own (each part has its own),
        the parts' solve time summed, and ``solver`` the parts' NLP solvers in agent order, each
        once, joined by ``+`` (``fatrop+ipopt`` when the fallback solved some agents)."""
        x, w, u = trajectories
        empty = np.zeros(0)
        solver = "+".join(dict.fromkeys(part.solver for part in parts if part.solver))
        solve_s = float(sum(part.solve_s for part in parts))
        s = np.zeros((x.shape[0], 0))
        return cls(
            status,
            return_status,
            x,
            w,
            u,
            s,
            objective,
            iterations,
            solve_s,
            empty,
            empty,
            empty,
            solver=solver,
            parts=parts,
        )
