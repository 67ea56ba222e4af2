"""Solvers: the interface, the registry (entry points), the extension points every plugin and
built-in declares (:mod:`solvers.hooks`) and the built-in backends."""

from .base import Availability, Capabilities, Compiled, Solution, Solver, SolverError
from .registry import PluginError, availability, create, get, load_all, names, parse_spec
from .spec import SolverSpec
from .status import STATUSES

__all__ = [
    "STATUSES",
    "Availability",
    "Capabilities",
    "Compiled",
    "Solution",
    "Solver",
    "SolverError",
    "SolverSpec",
    "PluginError",
    "availability",
    "create",
    "get",
    "load_all",
    "names",
    "parse_spec",
]
