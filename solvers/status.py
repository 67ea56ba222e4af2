"""The status vocabulary: what a solve, a step and a run can end in, and how bad each is.

A solver returns one of :data:`STATUSES` in ``Solution.status``; the harness gives a run the
worst of its steps' (:func:`worst_status`, by :data:`SEVERITY`), and the results contract
(:mod:`benchmark.contract`) stores it in the ``status`` column. This module is the one
definition; ``solvers.STATUSES`` and ``benchmark.contract`` re-export it.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["STATUSES", "SEVERITY", "PLANNED", "VERDICTS", "severity", "worst_status"]

STATUSES = ("ok", "infeasible", "timeout", "error", "limit")
"""Allowed values of ``status`` (results contract)."""
SEVERITY = {"ok": 0, "limit": 1, "infeasible": 2, "timeout": 3, "error": 4}
"""How bad each status is (ok < limit < infeasible < timeout < error): the worst of a run's steps
is the run's status, and of two solves of one problem the less severe is the better."""
PLANNED = ("ok", "limit")
"""Statuses that come with a plan (``limit``: stopped by a limit with an incumbent in hand)."""
VERDICTS = ("infeasible", "timeout", "limit")
"""A solver's statuses for a solve without a plan that are its verdict, not a failure: a step
without a plan has this status (e.g. ``bnb`` stopped by a limit before any incumbent: ``limit``;
its search proved there is none: ``infeasible``), open loop and closed loop alike."""


def severity(status: str) -> int:
    """The rank of ``status`` in :data:`SEVERITY`; anything outside the vocabulary ranks as ``error``."""
    return SEVERITY.get(status, SEVERITY["error"])


def worst_status(statuses: Iterable[str]) -> str:
    """The most severe status of a run's steps (ok < limit < infeasible < timeout < error); ``ok`` for none."""
    return max(statuses, key=severity, default="ok")
