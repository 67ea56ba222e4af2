"""Solver discovery through entry points (group ``miocp_bench.solvers``), built-ins included.

A plugin that fails to import, is not a :class:`Solver`, fails to construct, or whose
``available()`` raises is *broken*: a :class:`PluginError`. :func:`load_all` turns it into a
warning and a recorded error (``miocp-bench list``), and a run that asks for it gets an ``error``
row naming the failure, never a crash of the rest (as xarray's backend plugins do). Unknown
names and bad options stay plain :class:`SolverError` (usage errors). ``module:Class`` paths and
Solver classes are accepted too.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from functools import lru_cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from formulations.registry import import_as
from formulations.spec import SpecError
from formulations.spec import parse_spec as spec_parser

from .base import Availability, Solver, SolverError

GROUP = "miocp_bench.solvers"


class PluginError(SolverError):
    """A solver that exists but is broken: it fails to import, is not a Solver subclass, its
    ``available()`` raises or answers something other than an :class:`Availability`, or its
    constructor raises something other than a SolverError. A run records it as an ``error`` row;
    the other SolverErrors (unknown name, bad option) are the user's and stop a run upfront."""


def entry_points_by_name(group: str, kind: str) -> dict[str, EntryPoint]:
    """Entry points of ``group`` by name; the first one wins on duplicates, with a warning that
    names the ``kind`` of plugin."""
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=group):
        if ep.name in found:
            warnings.warn(f"{kind} {ep.name!r} registered twice; keeping {found[ep.name].value}", stacklevel=4)
            continue
        found[ep.name] = ep
    return found


@lru_cache(maxsize=1)
def _discover() -> dict[str, EntryPoint]:
    """Entry points of the solver group by name (the first one wins on duplicates)."""
    return entry_points_by_name(GROUP, "solver")


def _load(name: str, ep) -> type[Solver]:
    try:
        cls = ep.load()
    except Exception as exc:  # noqa: BLE001 - a broken plugin must not take the others down
        raise PluginError(f"solver {name!r} failed to load from {ep.value}: {type(exc).__name__}: {exc}") from None
    if not (isinstance(cls, type) and issubclass(cls, Solver)):
        raise PluginError(f"solver {name!r} ({ep.value}) is not a subclass of solvers.Solver")
    return cls


def _import_path(path: str) -> type[Solver]:
    """``module:Class``: a module or attribute that does not exist is a usage error (SolverError);
    a module that exists but raises while importing is a broken plugin (PluginError)."""
    cls = import_as(path, "solver", SolverError, PluginError)
    if not (isinstance(cls, type) and issubclass(cls, Solver)):
        raise SolverError(f"solver {path!r} is not a subclass of solvers.Solver")
    return cls


def names() -> list[str]:
    """Registered solver names, sorted (broken ones included: asking for them gives the error)."""
    return sorted(_discover())


def get(name: str | type[Solver]) -> type[Solver]:
    """The Solver class registered as ``name``, or loaded from a ``module:Class`` path.

    Raises SolverError for an unknown name and PluginError for a registered plugin that fails to load.
    """
    if isinstance(name, type) and issubclass(name, Solver):
        return name
    if not isinstance(name, str):
        raise SolverError(f"solver: expected a name or a Solver class, got {name!r}")
    found = _discover()
    if name in found:
        return _load(name, found[name])
    if ":" in name:
        return _import_path(name)
    raise SolverError(f"unknown solver {name!r} (known: {', '.join(names())})")


def _label(name: str | type[Solver], cls: type[Solver]) -> str:
    return name if isinstance(name, str) else getattr(cls, "name", cls.__qualname__)


def _available(cls: type[Solver], label: str) -> Availability:
    try:
        status = cls.available()
    except Exception as exc:  # noqa: BLE001 - the plugin's failure, reported by name
        raise PluginError(f"solver {label!r}: available() raised {type(exc).__name__}: {exc}") from None
    if not isinstance(status, Availability):
        raise PluginError(f"solver {label!r}: available() returned {status!r}, not a solvers.Availability")
    return status


def availability(name: str | type[Solver]) -> Availability:
    """``get(name).available()``; a plugin whose ``available()`` raises, or does not answer an
    :class:`Availability`, is a PluginError naming what it did."""
    cls = get(name)
    return _available(cls, _label(name, cls))


def create(name: str | type[Solver], /, **options: Any) -> Solver:
    """``get(name)(**options)``, with the plugin's own failures as PluginError naming them.

    A SolverError from the constructor (unknown option, bad value) stays a SolverError: the
    user's mistake. Anything else raised by ``available()`` or ``__init__`` is the plugin's.
    """
    cls = get(name)
    label = _label(name, cls)
    _available(cls, label)
    return construct(cls, label, options)


def construct(cls: type[Solver], label: str, options: Mapping[str, Any]) -> Solver:
    """``cls(**options)``: a SolverError from the constructor stays one (the user's), anything else
    it raises is a PluginError naming ``label`` (the plugin's)."""
    try:
        return cls(**options)
    except SolverError:
        raise
    except Exception as exc:  # noqa: BLE001 - the plugin's failure, reported by name
        raise PluginError(f"solver {label!r} failed to construct: {type(exc).__name__}: {exc}") from None


def load_all() -> tuple[dict[str, type[Solver]], dict[str, str]]:
    """Every registered solver that loads and constructs with its default options, and the
    error of each one that does not (also issued as a warning)."""
    loaded, errors = {}, {}
    for name, ep in _discover().items():
        try:
            loaded[name] = _load(name, ep)
            create(name)
        except SolverError as exc:  # PluginError, or default options its own Options reject
            loaded.pop(name, None)
            errors[name] = str(exc)
            warnings.warn(str(exc), stacklevel=2)
    return loaded, errors


def parse_spec(spec: str) -> tuple[str, dict[str, str]]:
    """``"sur[integrator=rk4,substeps=2]"`` -> ``("sur", {"integrator": "rk4", "substeps": "2"})``
    (the spec syntax of :mod:`formulations.spec`; a malformed spec is a SolverError)."""
    try:
        return spec_parser(spec, "solver")
    except SpecError as exc:
        raise SolverError(str(exc)) from None
