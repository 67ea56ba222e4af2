"""The named pieces a :class:`~formulations.problem.Problem` is built from: mode groups, path
constraints, agents, and the protocols of the environment and the rule supervisor.

They are plain frozen records; the Problem validates them when it is built (and
:mod:`formulations.problem` re-exports them, so ``from formulations.problem import ModeGroup``
keeps working).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np

__all__ = ["Agent", "Environment", "ModeGroup", "PathConstraint", "RuleSupervisor"]


@dataclass(frozen=True)
class ModeGroup:
    """An SOS1 group of modes: exactly one of them is active on every interval.

    In the NSB problems a group is one robot and its modes are the composite tasks.
    """

    name: str
    modes: tuple[str, ...]
    descriptions: tuple[str, ...] = ()


@dataclass(frozen=True)
class PathConstraint:
    """g(x, u, p, t) >= 0 on every grid node; soft constraints get a slack s >= 0 with g + s >= 0.

    ``slack_weight`` (one per component, or a scalar) is P of the paper's eq. (10): the stage cost
    gains ``slack_weight * s**2``.

    ``mode`` makes it mode-dependent (a vanishing constraint): it holds only while that mode is on
    (``"name"``, or ``"group.name"`` where names repeat across groups), at the first node of every
    interval in that mode, the first interval's included (at the measured state: whether the mode
    may run there is the solver's decision), and not at the horizon's last node, where no interval
    starts. The
    transcription writes it in outer convexification form, ``w_j g >= 0`` (soft:
    ``w_j g + s >= 0``) with w_j the mode of the interval that starts at the node; the metrics
    count it where the applied plan has the mode on.
    """

    name: str
    expr: ca.SX
    soft: bool = False
    slack_weight: float | Sequence[float] = 0.0
    mode: str | None = None


@dataclass(frozen=True)
class Agent:
    """Which states, mode group, controls and parameters belong to one agent (paper Remark 2)."""

    name: str
    states: tuple[int, ...]
    mode_group: int
    parameters: tuple[int, ...] = ()
    controls: tuple[int, ...] = ()


class Environment(Protocol):
    """What the closed loop measures: parameters seen by the controller, and the ground truth.

    ``measure`` is called once per sample with a memory dict that lives for one closed-loop run
    (finite-difference predictors keep their history there). ``truth`` gives the parameters the
    metrics are evaluated with (e.g. the true nearest obstacle, not only the sensed one).
    """

    def measure(self, t_s: float, x: np.ndarray, memory: dict) -> np.ndarray: ...

    def truth(self, t_s: float, x: np.ndarray) -> np.ndarray: ...


RuleSupervisor = Callable[..., np.ndarray]
"""rule(problem, x, p, t_s) -> index of the active mode within each mode group (ints).

A rule that keeps state between samples (a finite-state supervisor with hysteresis) declares a
keyword parameter ``memory``: rule(problem, x, p, t_s, memory=dict), the dict living for one
closed-loop run (the ``logic`` backend clears it on reset). Rules without it are stateless, like
the paper's.
"""
