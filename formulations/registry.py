"""Scenario discovery through entry points (group ``miocp_bench.problems``), the built-in library included.

An entry point's name is a scenario name and its value a callable that returns a
:class:`~formulations.problem.Problem`; the callable's keyword parameters are the scenario's
options (``egerstedt[n_intervals=20]``), checked against its signature and converted to their
annotated types. A builder with a ``seed`` parameter is *seeded*: the harness builds it with the
run's seed (repetitions). A package registers its own scenarios the same way::

    [project.entry-points."miocp_bench.problems"]
    heater = "mypkg.problems:build_heater"

A name may be a *template* with placeholders for parameters, ``nsb_crossing_<n_robots>``: it stands
for every name with a value in the placeholder (an integer where the parameter is annotated
``int``), built with that value. Scenarios can also be named as ``module:function`` without
registering anything; a module in the working folder is found too.

A builder may describe itself with the :func:`builder` decorator (its problem family, a one-line
summary, the instances of a template that ``list`` shows); without it the family is the
scenario's name and the summary the first line of its docstring. With ``discretisation=`` and
``plant=`` the decorator gives the builder the common options ``integrator``, ``substeps``,
``plant_integrator`` and ``plant_substeps`` (those values their defaults) and puts them into the
returned problem's :class:`~formulations.settings.ScenarioSettings`: the builder writes only its OCP.

Broken plugins never take the others down: an entry point that fails to import or is not
callable, or a builder that raises something other than a ProblemError (or returns something
other than a Problem), is a :class:`ProblemPluginError`, a warning in :func:`load_all` and an
``error`` row in a run. A ProblemError (a malformed definition, a bad option value) and unknown
names or options are the user's: they stop a run before it starts.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import os
import re
import sys
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from importlib.metadata import entry_points
from typing import Any

from .errors import MiocpBenchError
from .limits import check_builder_options
from .problem import Problem, ProblemError
from .settings import Discretisation, PlantSimulation
from .spec import SpecError, convert, is_module_path, option_text, parse_spec, spec_label

GROUP = "miocp_bench.problems"
BUILTIN_SOURCE = "miocp-bench"
_PLACEHOLDER = re.compile(r"<([A-Za-z_][A-Za-z0-9_]*)>")


class ProblemPluginError(ProblemError):
    """A scenario that exists but is broken: its entry point or module fails to import, it is not
    callable, or its builder raises something other than a ProblemError or returns no Problem.
    A run records it as an ``error`` row; the other ProblemErrors stop a run upfront."""


def builder(
    problem: str | None = None,
    summary: str | None = None,
    instances: Iterable[Any] = (),
    discretisation: Discretisation | None = None,
    plant: PlantSimulation | None = None,
) -> Callable[[Callable[..., Problem]], Callable[..., Problem]]:
    """Describe a scenario builder: its problem family (``problems = [...]`` in suites selects
    every scenario of a family), a one-line summary (``list``), and for a template entry point
    (one placeholder) the values that ``list`` and ``problems = [...]`` expand it to.

    ``discretisation`` and ``plant`` (either or both) give the builder the options of
    :data:`DISCRETISATION_OPTIONS`, with their values as defaults (:func:`discretisation_options`)."""

    def mark(fn: Callable[..., Problem]) -> Callable[..., Problem]:
        if discretisation is not None or plant is not None:
            fn = discretisation_options(fn, discretisation or Discretisation(), plant or PlantSimulation())
        marked: Any = fn  # a function takes attributes; Callable declares none (mypy has no function attributes)
        marked.problem_family = problem
        marked.summary = summary
        marked.instances = tuple(instances)
        return fn

    return mark


DISCRETISATION_OPTIONS = ("integrator", "substeps", "plant_integrator", "plant_substeps")
"""The options of the NLP's and the plant's integration that :func:`discretisation_options` adds."""


def discretisation_options(
    fn: Callable[..., Problem], discretisation: Discretisation, plant: PlantSimulation
) -> Callable[..., Problem]:
    """``fn`` with the options ``integrator``, ``substeps`` (the NLP's, default ``discretisation``),
    ``plant_integrator`` and ``plant_substeps`` (default ``plant``) after ``n_intervals`` (or last), set
    into the settings of the problem it returns; its own settings keep their run length."""
    signature = inspect.signature(fn)
    clash = [name for name in DISCRETISATION_OPTIONS if name in signature.parameters]
    if clash:
        raise TypeError(f"{fn.__qualname__} takes {clash[0]!r} itself: the discretisation options are added")
    params = list(signature.parameters.values())
    at = len([p for p in params if p.kind is not inspect.Parameter.VAR_KEYWORD])  # last, before **kwargs
    if "n_intervals" in signature.parameters:
        at = list(signature.parameters).index("n_intervals") + 1
    after = params[at].kind if at < len(params) else None
    kind = after if after is inspect.Parameter.POSITIONAL_OR_KEYWORD else inspect.Parameter.KEYWORD_ONLY
    defaults = (discretisation.integrator, discretisation.substeps, plant.integrator, plant.substeps)
    added = [
        inspect.Parameter(n, kind, default=d, annotation=type(d)) for n, d in zip(DISCRETISATION_OPTIONS, defaults)
    ]
    full = signature.replace(parameters=[*params[:at], *added, *params[at:]])

    @functools.wraps(fn)
    def build(*args: Any, **kwargs: Any) -> Problem:
        arguments = full.bind(*args, **kwargs).arguments
        integrator, substeps, plant_integrator, plant_substeps = (
            arguments.pop(n, d) for n, d in zip(DISCRETISATION_OPTIONS, defaults)
        )
        nlp = Discretisation(integrator, substeps)  # checked before anything is built
        simulated = PlantSimulation(plant_integrator, plant_substeps)
        inner = inspect.BoundArguments(signature, arguments)
        problem = fn(*inner.args, **inner.kwargs)
        if not isinstance(problem, Problem):
            return problem  # the registry names the plugin that returned something else
        return problem.with_settings(dataclasses.replace(problem.settings, discretisation=nlp, plant=simulated))

    marked: Any = build
    marked.__signature__ = full
    return build


def keyword_options(
    params_cls: type, exclude: Iterable[str] = (), **defaults: Any
) -> Callable[[Callable[..., Problem]], Callable[..., Problem]]:
    """Give a ``**overrides`` builder the signature of a parameters dataclass: one keyword option
    per field (with its annotation, and its default or the one given here), so that options are
    checked and converted like any builder's. ``exclude`` drops fields the builder sets itself."""
    skipped = set(exclude)
    parameters = [
        inspect.Parameter(
            f.name, inspect.Parameter.KEYWORD_ONLY, annotation=f.type, default=defaults.get(f.name, _default(f))
        )
        for f in dataclasses.fields(params_cls)
        if f.name not in skipped and f.init
    ]

    def mark(fn: Callable[..., Problem]) -> Callable[..., Problem]:
        marked: Any = fn  # as in builder: attributes of a function object
        marked.__signature__ = inspect.Signature(parameters, return_annotation="Problem")
        marked.options_class = params_cls
        return fn

    return mark


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return inspect.Parameter.empty


@dataclass(frozen=True)
class Scenario:
    """A scenario: its name, the builder and what the name fixes (a template's placeholders).

    ``problem`` is the family, ``summary`` one line, ``source`` where it comes from (the
    distribution that registers it, or the ``module:function`` path).
    """

    name: str
    problem: str
    summary: str
    builder: Callable[..., Problem] = field(repr=False)
    source: str = BUILTIN_SOURCE
    fixed: Mapping[str, Any] = field(default_factory=dict)
    template: str = ""
    """The entry point's template (``nsb_crossing_<n_robots>``) this name instantiates, or ""."""

    @property
    def parameters(self) -> dict[str, inspect.Parameter]:
        """The options a user may give: the builder's keyword parameters, minus those the name fixes."""
        try:
            signature = inspect.signature(self.builder)
        except (TypeError, ValueError):
            return {}
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        return {name: p for name, p in signature.parameters.items() if p.kind in kinds and name not in self.fixed}

    @property
    def accepts_any_option(self) -> bool:
        """The builder takes ``**kwargs`` without a declared signature: options are passed unchecked."""
        try:
            signature = inspect.signature(self.builder)
        except (TypeError, ValueError):
            return True
        return any(p.kind is inspect.Parameter.VAR_KEYWORD for p in signature.parameters.values())

    @property
    def seeded(self) -> bool:
        """A generated scenario: built with ``seed=`` the run's seed (repetitions)."""
        return "seed" in self.parameters

    def check_options(self, options: Mapping[str, Any]) -> dict[str, Any]:
        """The options converted to the builder's parameter types; an unknown key, a missing
        required one, or a value that fits no annotated type is a ProblemError naming it."""
        known = self.parameters
        missing = [
            name
            for name, p in known.items()
            if p.default is inspect.Parameter.empty and name not in options and name != "seed"
        ]
        if missing:
            raise ProblemError(
                f"{missing[0]}: a required option of scenario {self.name} ({self.name}[{missing[0]}=...])"
            )
        out = {}
        for key, value in options.items():
            parameter = known.get(key)
            if parameter is None:
                if self.accepts_any_option:
                    out[key] = value
                    continue
                names = ", ".join(known) or "none"
                raise ProblemError(f"{key}: unknown option of scenario {self.name} (known: {names})")
            annotation = parameter.annotation
            if annotation is inspect.Parameter.empty:
                annotation = (
                    type(parameter.default) if parameter.default not in (None, inspect.Parameter.empty) else str
                )
            try:
                out[key] = convert(value, annotation, key)
            except ValueError as exc:
                raise ProblemError(f"{exc} (an option of scenario {self.name})") from None
        check_builder_options({**self.fixed, **out})  # sizes within the limits, before anything is built
        return out

    def build(self, options: Mapping[str, Any] | None = None, seed: int | None = None) -> Problem:
        """The scenario's Problem with ``options`` (checked) and, if it is seeded and no seed option
        is given, ``seed``. A ProblemError is the definition's or the options'; any other failure
        is the plugin's (ProblemPluginError naming it)."""
        kwargs = {**self.fixed, **self.check_options(options or {})}
        if seed is not None and self.seeded:
            kwargs.setdefault("seed", seed)
        label = spec_label(self.name, options)
        try:
            problem = self.builder(**kwargs)
        except ProblemError:
            raise
        except Exception as exc:  # noqa: BLE001 - the plugin's failure, whatever it is
            raise ProblemPluginError(
                f"scenario {label!r} ({self.source}) failed to build: {type(exc).__name__}: {exc}"
            ) from None
        if not isinstance(problem, Problem):
            raise ProblemPluginError(
                f"scenario {label!r} ({self.source}) returned {type(problem).__name__}, not a formulations.Problem"
            )
        return problem


# --------------------------------------------------------------------------- discovery
@dataclass(frozen=True)
class _Entry:
    name: str
    value: str
    source: str
    pattern: re.Pattern | None = None
    load: Callable[[], Any] = field(default=lambda: None, repr=False, compare=False)


def _template_pattern(name: str) -> re.Pattern | None:
    if not _PLACEHOLDER.search(name):
        return None
    parts, last = [], 0
    for match in _PLACEHOLDER.finditer(name):
        parts += [re.escape(name[last : match.start()]), f"(?P<{match[1]}>[A-Za-z0-9.+-]+)"]
        last = match.end()
    return re.compile("".join(parts) + re.escape(name[last:]) + "$")


@lru_cache(maxsize=1)
def _discover() -> tuple[dict[str, _Entry], tuple[_Entry, ...]]:
    """Entry points of the group: plain names, and templates (first registration wins)."""
    plain: dict[str, _Entry] = {}
    templates: dict[str, _Entry] = {}
    for ep in entry_points(group=GROUP):
        source = ep.dist.name if ep.dist is not None else "unknown distribution"
        entry = _Entry(ep.name, ep.value, source, _template_pattern(ep.name), ep.load)
        target = templates if entry.pattern is not None else plain
        if ep.name in target:
            warnings.warn(f"scenario {ep.name!r} registered twice; keeping {target[ep.name].value}", stacklevel=3)
            continue
        target[ep.name] = entry
    return plain, tuple(templates.values())


def _describe(
    name: str, fn: Callable[..., Problem], source: str, fixed: Mapping[str, Any] | None = None, template: str = ""
) -> Scenario:
    if not callable(fn):
        raise ProblemPluginError(
            f"scenario {name!r} ({source}) is {type(fn).__name__}, not a callable returning a Problem"
        )
    doc = (inspect.getdoc(fn) or "").strip().splitlines()
    summary = getattr(fn, "summary", None) or (doc[0] if doc else "")
    family = getattr(fn, "problem_family", None) or (template or name)
    return Scenario(name, family, summary, fn, source, dict(fixed or {}), template)


def _load(entry: _Entry) -> Callable[..., Problem]:
    try:
        return entry.load()
    except Exception as exc:  # noqa: BLE001 - a broken plugin must not take the others down
        raise ProblemPluginError(
            f"scenario {entry.name!r} failed to load from {entry.value} ({entry.source}): {type(exc).__name__}: {exc}"
        ) from None


def _instantiate(entry: _Entry, name: str) -> Scenario | None:
    """The scenario ``name`` of a template entry, or None if the name does not fit it."""
    assert entry.pattern is not None  # only template entries (with a pattern) are instantiated
    match = entry.pattern.match(name)
    if match is None:
        return None
    fn = _load(entry)
    scenario = _describe(name, fn, entry.source, template=entry.name)
    fixed = {}
    for key, text in match.groupdict().items():
        parameter = scenario.parameters.get(key)
        annotation = parameter.annotation if parameter is not None else str
        try:
            fixed[key] = convert(text, annotation, key)
        except ValueError:
            return None
        if not isinstance(fixed[key], str) and option_text(fixed[key]) != text:
            return None  # one name per instance: nsb_crossing_3, not nsb_crossing_03
    summary = scenario.summary
    try:
        summary = summary.format(**fixed)
    except (KeyError, IndexError, ValueError):
        pass
    return dataclasses.replace(scenario, fixed=fixed, summary=summary)


def import_user_module(module: str):
    """``importlib.import_module``, also finding modules in the working folder (appended to the
    search path, so the working folder never shadows an installed package)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        cwd = os.getcwd()
        if not exc.name or not (module == exc.name or module.startswith(exc.name + ".")) or cwd in sys.path:
            raise
        sys.path.append(cwd)
        importlib.invalidate_caches()
        return importlib.import_module(module)


class PathNotFound(MiocpBenchError, LookupError):
    """A ``module:attribute`` whose module or attribute does not exist (the user's mistake)."""


class PathBroken(MiocpBenchError, RuntimeError):
    """A ``module:attribute`` whose module exists but raises while it is imported (the plugin's)."""


def import_path(path: str):
    """The object named by ``module:attribute``, its module found in the working folder too
    (:func:`import_user_module`); PathNotFound or PathBroken saying why not. A path that is not
    absolute (``..x:y``) is PathNotFound, before anything is imported."""
    if not is_module_path(path):
        raise PathNotFound("is not an absolute module:attribute path (dotted names, no leading '.': pkg.mod:build)")
    module, _, attr = path.partition(":")
    try:
        loaded = import_user_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and (module == exc.name or module.startswith(exc.name + ".")):
            raise PathNotFound(f"could not be imported: {exc}") from None
        raise PathBroken(f"failed to import: {type(exc).__name__}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - the module's own failure, whatever it is
        raise PathBroken(f"failed to import: {type(exc).__name__}: {exc}") from None
    try:
        return getattr(loaded, attr)
    except AttributeError:
        raise PathNotFound(f"could not be imported: module {module!r} has no attribute {attr!r}") from None


def import_as(path: str, kind: str, not_found: type[Exception], broken: type[Exception]) -> Any:
    """:func:`import_path` with its two failures as the caller's exceptions (``kind 'path' ...``):
    ``not_found`` for a module or attribute that does not exist (the user's mistake), ``broken``
    for a module that raises while importing (a broken plugin)."""
    try:
        return import_path(path)
    except PathNotFound as exc:
        raise not_found(f"{kind} {path!r} {exc}") from None
    except PathBroken as exc:
        raise broken(f"{kind} {path!r} {exc}") from None


def _import_path(path: str) -> Scenario:
    """``module:function``: a module or attribute that does not exist is a usage error
    (ProblemError); a module that exists but raises while importing is a broken plugin."""
    fn = import_as(path, "scenario", ProblemError, ProblemPluginError)
    if not callable(fn):
        raise ProblemError(f"scenario {path!r} is {type(fn).__name__}, not a callable returning a Problem")
    return _describe(path, fn, path)


def placeholders(template: str) -> list[str]:
    """The parameter names in a template's placeholders (``nsb_crossing_<n_robots>``: ``n_robots``)."""
    return _PLACEHOLDER.findall(template)


def names() -> list[str]:
    """Registered scenario names and templates, sorted (broken ones included)."""
    plain, templates = _discover()
    return sorted([*plain, *(t.name for t in templates)])


def get(name: str) -> Scenario:
    """The scenario of a registered name, a template's instance (``nsb_crossing_30``) or a
    ``module:function`` path. An unknown name is a ProblemError listing the known ones; a
    registered plugin that fails to load is a ProblemPluginError."""
    if not isinstance(name, str) or not name.strip():
        raise ProblemError(f"scenario: expected a name, got {name!r}")
    plain, templates = _discover()
    if name in plain:
        return _describe(name, _load(plain[name]), plain[name].source)
    for entry in templates:
        scenario = _instantiate(entry, name)
        if scenario is not None:
            return scenario
    if ":" in name:
        return _import_path(name)
    raise ProblemError(f"scenario: unknown scenario {name!r} (known: {', '.join(names())}; or module:function)")


def parse(spec: str) -> tuple[str, dict[str, str]]:
    """``"egerstedt[n_intervals=20]"`` -> ``("egerstedt", {"n_intervals": "20"})`` (a ProblemError if malformed)."""
    try:
        return parse_spec(spec, "scenario")
    except SpecError as exc:
        raise ProblemError(str(exc)) from None


def build(name: str, options: Mapping[str, Any] | None = None, seed: int | None = None) -> Problem:
    """``get(name).build(options, seed)``."""
    return get(name).build(options, seed)


def load_all() -> tuple[dict[str, Scenario], dict[str, str]]:
    """Every registered scenario that loads, templates expanded to their declared instances, and
    the error of each one that does not (also issued as a warning)."""
    plain, templates = _discover()
    loaded: dict[str, Scenario] = {}
    errors: dict[str, str] = {}
    entries = sorted([*plain.values(), *templates], key=lambda e: (e.source != BUILTIN_SOURCE, e.name))
    for entry in entries:
        try:
            if entry.pattern is None:
                loaded[entry.name] = _describe(entry.name, _load(entry), entry.source)
                continue
            fn = _load(entry)
            for value in getattr(fn, "instances", ()):
                name = _PLACEHOLDER.sub(str(value), entry.name)
                loaded[name] = _instantiate(entry, name) or _describe(name, fn, entry.source, template=entry.name)
        except ProblemError as exc:
            errors[entry.name] = str(exc)
            warnings.warn(str(exc), stacklevel=2)
    return loaded, errors


def templates() -> dict[str, Scenario]:
    """The template entry points that load, by template name (``nsb_crossing_<n_robots>``)."""
    out = {}
    for entry in _discover()[1]:
        try:
            out[entry.name] = _describe(entry.name, _load(entry), entry.source, template=entry.name)
        except ProblemError:
            continue
    return out
