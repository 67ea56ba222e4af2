"""A solver configuration read once: :class:`SolverSpec`.

``sur[nlp=ipopt]`` on the command line, ``{ name = "sur", options = { nlp = "ipopt" } }`` in a
suite, a case of a stored ``plan.json`` and a run's ``case.json`` each become one SolverSpec where
they enter; the plan, its cases, the worker and the results row take everything from it: the typed
options, the canonical options that make the run's identity, the ``options`` column and the label
that names the configuration in tables. The solver is constructed once for it, and a run in the
same process uses that instance (:meth:`SolverSpec.solver`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from formulations.spec import Spec, SpecError, canonical_text, options_json, parse_spec, spec_label

from .base import Solver, SolverError
from .registry import PluginError, construct, get


@dataclass(frozen=True)
class SolverSpec(Spec):
    """A solver's name with its options in every form a run needs, made by :meth:`of` or :meth:`parse`.

    ``options`` are the canonical options (those that differ from the defaults, presets expanded,
    each value as :func:`~formulations.spec.canonical_text` writes it): ``sur``, ``sur[preset=fast]``
    and ``sur[max_iter=3000]`` are one configuration, ``{}``. Options the solver refuses, and a
    solver that does not load or construct, keep the options as given and say why in ``error``
    (the run's row then says it too). Two specs are equal when their name and canonical options are.
    """

    given: Mapping[str, Any] = field(default_factory=dict, compare=False)
    """The options as they were written (strings from a spec, values from a table or a plan)."""
    typed: Any = field(default=None, compare=False)
    """The solver's ``Options`` (None when ``error`` says why there are none)."""
    column: str = field(default="{}", compare=False)
    """The ``options`` column: :meth:`~solvers.Solver.options_json` (the given options as JSON without one)."""
    error: SolverError | None = field(default=None, compare=False, repr=False)
    """Why the solver does not construct with these options: a PluginError for a broken plugin
    (its runs are error rows), another SolverError for an unknown name or a refused option."""
    solver_class: type[Solver] | None = field(default=None, compare=False, repr=False)
    _made: list[Solver] = field(default_factory=list, compare=False, repr=False)

    @classmethod
    def of(cls, name: str | type[Solver], options: Mapping[str, Any] | None = None) -> SolverSpec:
        """The spec of a solver (a registered name, a ``module:Class`` path or a Solver class)
        with ``options``; the solver is constructed once here. Never raises: see ``error``."""
        given = dict(options or {})
        label = name if isinstance(name, str) else getattr(name, "name", getattr(name, "__qualname__", str(name)))
        try:
            solver_class = get(name)
        except SolverError as exc:  # unknown, or a plugin that fails to load
            return cls(label, given, given, None, options_json(given), exc)
        try:
            solver = construct(solver_class, label, given)
        except SolverError as exc:  # a refused option, or a constructor that fails (PluginError)
            return cls(label, given, given, None, options_json(given), exc, solver_class)
        try:
            column = solver.options_json()
            canonical = _canonical(solver_class, solver.options, column)
        except Exception:  # noqa: BLE001 - the plugin's failure: its run's row says it (runner.run_case)
            column, canonical = options_json(given), None
        options = given if canonical is None else canonical
        return cls(label, options, given, solver.options, column, None, solver_class, [solver])

    @classmethod
    def parse(cls, text: str, kind: str = "solver") -> SolverSpec:
        """The spec of ``NAME`` or ``NAME[key=value,...]``; a malformed one is a SolverError."""
        try:
            name, options = parse_spec(text, kind)
        except SpecError as exc:
            raise SolverError(str(exc)) from None
        return cls.of(name, options)

    @property
    def label(self) -> str:
        """``solver[k=v,...]`` of the options that differ from the defaults, as the ``options``
        column holds them (keys sorted): the configuration's name in tables and comparisons."""
        try:
            changed = json.loads(self.column)
        except (TypeError, ValueError):
            changed = None
        return spec_label(self.name, changed if isinstance(changed, dict) else self.options)

    @property
    def options_json(self) -> str:
        """The results' ``options`` column of a run of this configuration."""
        return self.column

    @property
    def broken(self) -> bool:
        """The solver is a plugin that fails to load or construct (its runs are error rows)."""
        return isinstance(self.error, PluginError)

    def solver(self) -> Solver:
        """The Solver of one run: the instance constructed with the spec the first time (a worker
        runs one case: one construction), a new one after, so that runs never share one. The
        SolverError (or PluginError) of ``error`` is raised here."""
        if self.error is not None:
            raise self.error
        if self._made:
            return self._made.pop()
        assert self.solver_class is not None  # set whenever error is None
        return construct(self.solver_class, self.name, self.given)


def _canonical(solver_class: type[Solver], typed: Any, column: str) -> dict[str, str] | None:
    """The options of the ``options`` column, each value as a spec writes it, if they make the
    same typed options again (None if not: the options stay as given)."""
    try:
        canonical = {str(k): canonical_text(v) for k, v in json.loads(column).items()}
        if solver_class.__init__ is Solver.__init__:  # the typed options are all its constructor makes
            again = solver_class.typed_options(canonical)
        else:
            again = solver_class(**canonical).options
        return canonical if again == typed else None
    except Exception:  # noqa: BLE001 - a form that does not read back: identity falls back to the options as given
        return None
