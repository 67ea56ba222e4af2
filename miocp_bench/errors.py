"""The command's name and its usage error, shared by the command modules."""

from __future__ import annotations

from formulations.errors import MiocpBenchError

PROG = "miocp-bench"


class UsageError(MiocpBenchError):
    """Bad command-line input: printed as one line, exit code 2."""
