"""Solvers: the interface, the registry (entry points) and the built-in backends."""

from .base import Availability, Capabilities, Compiled, Solution, Solver, SolverError
from .registry import PluginError, availability, create, get, load_all, names, parse_spec
from .status import STATUSES

__all__ = [
    "STATUSES",
    "Availability",
    "Capabilities",
    "Compiled",
    "Solution",
    "Solver",
    "SolverError",
    "PluginError",
    "availability",
    "create",
    "get",
    "load_all",
    "names",
    "parse_spec",
]
