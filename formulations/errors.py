"""The one exception base of miocp-bench.

Every error the project raises on purpose (a malformed problem, an unknown solver option, a
broken plugin, a corrupt results folder, a busy folder, a bad suite file, ...) derives from
:class:`MiocpBenchError`, so a caller can tell "miocp-bench refused this, with a message" from
a bug with one ``except``.  The concrete classes keep their built-in bases as well
(``ProblemError`` is a ``ValueError``, ``FolderBusy`` a ``RuntimeError``), so code that caught
those keeps working.
"""

from __future__ import annotations

__all__ = ["LimitError", "MiocpBenchError", "ProblemError"]


class MiocpBenchError(Exception):
    """Base of the errors miocp-bench raises on purpose; the message names the field or file."""


class ProblemError(MiocpBenchError, ValueError):
    """A problem definition is malformed; the message names the field (re-exported by
    :mod:`formulations.problem` and :mod:`formulations`)."""


class LimitError(ProblemError):
    """A size asked for exceeds one of :mod:`formulations.limits` (robots, obstacles, intervals,
    memory): the user's input, refused before a run starts, not a problem that failed to build."""
