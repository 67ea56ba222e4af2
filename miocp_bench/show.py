"""``miocp-bench show NAME``: what a scenario or a solver is, as plain text.

A scenario: where it comes from, its options (the builder's parameters with type and default),
and the problem it builds: horizon and grid, integrators, states with initial values and bounds,
modes per group, controls, parameters, every constraint, agents and separability, reference
values, and how each solver's defaults solve it where the solver can say
(:func:`solvers.hooks.explain_defaults`). A solver: its summary, availability (with the reason
and what to install), capabilities, and its options with type, default and one line of help.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Sequence

import numpy as np

import formulations
import solvers
from formulations.problem import Problem, ProblemError
from formulations.registry import ProblemPluginError
from formulations.spec import field_help, option_text
from solvers import hooks

INDENT = "  "


def _table(rows: Sequence[Sequence[str]], indent: str = INDENT) -> list[str]:
    """Rows of cells as aligned text columns (the last column unpadded)."""
    if not rows:
        return [f"{indent}(none)"]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    return [indent + "  ".join([*(c.ljust(w) for c, w in zip(r, widths)), r[-1]]).rstrip() for r in rows]


def _type_name(annotation) -> str:
    if annotation is inspect.Parameter.empty:
        return "any"
    return annotation.__name__ if isinstance(annotation, type) else str(annotation)


def _value(value) -> str:
    if value is inspect.Parameter.empty:
        return "(required)"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return type(value).__name__ + "(...)"
    text = option_text(value) if value != "" else '""'
    return text if len(text) <= 40 else text[:37] + "..."


def _bounds(lo: float, hi: float) -> str:
    if not np.isfinite(lo) and not np.isfinite(hi):
        return "free"
    return f"[{lo:g}, {hi:g}]"


# --------------------------------------------------------------------------- scenarios
def _scenario_options(scenario: formulations.Scenario) -> list[str]:
    options_cls = getattr(scenario.builder, "options_class", None)
    helps = field_help(options_cls) if options_cls is not None else {}
    rows = [
        (name, _type_name(p.annotation), _value(p.default), helps.get(name, ""))
        for name, p in scenario.parameters.items()
    ]
    lines = [f"options ({scenario.name}[key=value,...]):"]
    lines += _table(rows) if rows or not scenario.accepts_any_option else [f"{INDENT}(any keyword, unchecked)"]
    if scenario.fixed:
        lines.append(
            f"{INDENT}set by the name: " + ", ".join(f"{k}={option_text(v)}" for k, v in scenario.fixed.items())
        )
    if scenario.seeded:
        lines.append(f"{INDENT}seeded: runs build it with seed = the run's seed (repetitions) unless seed is given")
    return lines


def _states(problem: Problem) -> list[str]:
    rows = [
        (name, f"x0 = {x0:g}", _bounds(lo, hi))
        for name, x0, lo, hi in zip(problem.state_names, problem.x0, problem.x_lb, problem.x_ub)
    ]
    return [f"states ({problem.nx}):", *_table(rows)]


def _modes(problem: Problem) -> list[str]:
    lines = [
        f"modes ({problem.nw} in {problem.n_groups} SOS1 group{'s' if problem.n_groups > 1 else ''}; "
        "exactly one active per group):"
    ]
    limits = problem.max_switches or [None] * problem.n_groups
    honoured = ""  # the solvers that keep to a switch limit, where the problem has one
    if problem.max_switches:
        honouring = [name for name, cls in hooks.registered_solvers().items() if cls.capabilities.switch_limits]
        honoured = f" ({', '.join(honouring)})" if honouring else ""
    for group, limit in zip(problem.mode_groups, limits):
        described = [
            f"{m} ({d})" if d else m for m, d in zip(group.modes, (*group.descriptions, *[""] * len(group.modes)))
        ]
        note = f"; at most {limit} switches{honoured}" if limit is not None else ""
        lines.append(f"{INDENT}{group.name}: {', '.join(described)}{note}")
    return lines


def _controls_and_parameters(problem: Problem) -> list[str]:
    lines = [f"controls ({problem.nu}):"]
    lines += _table(
        [
            (name, f"init {u0:g}", _bounds(lo, hi))
            for name, u0, lo, hi in zip(problem.control_names, problem.u_init, problem.u_lb, problem.u_ub)
        ]
    )
    lines.append(
        f"parameters ({problem.np_}, held over a horizon"
        f"{'; measured by its environment' if problem.environment else ''}):"
    )
    names = list(problem.parameter_names)
    shown = [(name, f"default {value:g}") for name, value in zip(names[:12], problem.p_default[:12])]
    lines += _table(shown)
    if len(names) > 12:
        lines.append(f"{INDENT}... and {len(names) - 12} more")
    return lines


def _constraints(problem: Problem) -> list[str]:
    rows = []
    for c in problem.path_constraints:
        weights = tuple(np.atleast_1d(np.asarray(c.slack_weight, float)))
        kind = (
            f"soft path, slack weight {_value(weights[0] if len(set(weights)) == 1 else weights)}"
            if c.soft
            else "hard path"
        )
        holds = "g(x, u, p, t) >= 0"
        if c.mode is not None:  # a vanishing constraint: it belongs to one mode
            kind += f", mode {c.mode}"
            holds += f" while {c.mode} is on"
        rows.append((c.name, kind, f"{c.expr.numel()} row{'s' if c.expr.numel() != 1 else ''}", holds))
    for c in problem.terminal_constraints:
        rows.append(
            (c.name, "terminal", f"{c.expr.numel()} row{'s' if c.expr.numel() != 1 else ''}", "g(x(T), p) >= 0")
        )
    bounded_x = int((np.isfinite(problem.x_lb) | np.isfinite(problem.x_ub)).sum())
    bounded_u = int((np.isfinite(problem.u_lb) | np.isfinite(problem.u_ub)).sum())
    if bounded_x:
        rows.append(("state bounds", "bounds", f"{bounded_x} state{'s' if bounded_x > 1 else ''}", "x_lb <= x <= x_ub"))
    if bounded_u:
        rows.append(
            ("control bounds", "bounds", f"{bounded_u} control{'s' if bounded_u > 1 else ''}", "u_lb <= u <= u_ub")
        )
    vanishing = any(c.mode is not None for c in problem.path_constraints)
    counts = "every one counts in max_violation" + ("; a mode's only while it is on" if vanishing else "")
    return [f"constraints ({counts}):", *_table(rows)]


def _structure(problem: Problem) -> list[str]:
    lines = []
    if problem.agents:
        reason = problem.separability()
        split = "separable: one NLP per agent" if not reason else f"not separable ({reason})"
        lines.append(f"agents ({len(problem.agents)}): {', '.join(a.name for a in problem.agents)}; {split}")
    run_by = ", ".join(hooks.baselines())
    rule = f"rule supervisor ({run_by})" if run_by else "rule supervisor"
    lines.append(f"{rule}: {'yes' if problem.rule is not None else 'none'}")
    reference = problem.metadata.get("reference") if isinstance(problem.metadata, dict) else None
    if reference:
        lines.append("reference values: " + ", ".join(f"{k} = {_value(v)}" for k, v in dict(reference).items()))
    return lines


def _grid(problem: Problem) -> list[str]:
    settings = problem.settings
    t_final = settings.run_length_s(problem.horizon_s)
    return [
        f"horizon: T = {problem.horizon_s:g} s on N = {problem.n_intervals} intervals (dt = {problem.dt_s:g} s); "
        f"a closed-loop run lasts {t_final:g} s ({int(round(t_final / problem.dt_s))} samples)",
        f"integrators: the NLP's {settings.discretisation} per interval, the plant's {settings.plant}",
    ]


def describe_problem(problem: Problem) -> list[str]:
    """The problem's structure, as lines of text."""
    head = [f"problem {problem.name}: {problem.description}".rstrip(": ")] if problem.description else []
    return [
        *head,
        *_grid(problem),
        *_states(problem),
        *_modes(problem),
        *_controls_and_parameters(problem),
        *_constraints(problem),
        *_structure(problem),
    ]


def describe_scenario(spec: str) -> str:
    """``show SCENARIO[k=v,...]``: the scenario, its options and the problem they build."""
    name, options = formulations.registry.parse(spec)
    scenario = formulations.get(name)
    problem = scenario.build(options)
    where = scenario.source if scenario.source == name else f"from {scenario.source}"
    lines = [f"scenario {scenario.name} (problem family {scenario.problem}, {where})"]
    if scenario.summary:
        lines.append(f"{INDENT}{scenario.summary}")
    lines += _scenario_options(scenario)
    lines += describe_problem(problem)
    lines += [f"{name}'s defaults on it: {text}" for name, text in hooks.explain_defaults(problem)]
    return "\n".join(lines)


# --------------------------------------------------------------------------- solvers
def _capabilities(cls: type[solvers.Solver]) -> str:
    caps = dataclasses.asdict(cls.capabilities)
    has = [k for k, v in caps.items() if v]
    lacks = [k for k, v in caps.items() if not v]
    return ", ".join(has) + (f" (not: {', '.join(lacks)})" if lacks else "")


def _solver_options(cls: type[solvers.Solver]) -> list[str]:
    fields = dataclasses.fields(cls.Options)
    helps = field_help(cls.Options)
    defaults = cls.Options()
    rows = [(f.name, _type_name(f.type), _value(getattr(defaults, f.name)), helps.get(f.name, "")) for f in fields]
    return [f"options ({getattr(cls, 'name', '?')}[key=value,...]):", *_table(rows)]


def describe_solver(name: str) -> str:
    """``show SOLVER``: summary, availability, capabilities and options."""
    cls = solvers.get(name)
    lines = [f"solver {getattr(cls, 'name', name)} ({cls.__module__}:{cls.__qualname__})"]
    if cls.summary:
        lines.append(f"{INDENT}{cls.summary}")
    try:
        status = solvers.availability(name)
        available = "yes" if status else f"no: {status.value}"
        if not status and cls.install_hint:
            available += f" (install: {cls.install_hint})"
    except solvers.PluginError as exc:
        available = f"no: {exc}"
    lines += [f"available here: {available}", f"capabilities: {_capabilities(cls)}", *_solver_options(cls)]
    return "\n".join(lines)


def describe(name: str) -> str:
    """A solver, a scenario, or both when a name is both; ProblemError if it is neither."""
    parts: list[str] = []
    errors: list[str] = []
    base = name.split("[", 1)[0].strip()
    for kind, render in (("solver", describe_solver), ("scenario", describe_scenario)):
        if kind == "solver" and "[" in name:
            continue  # options belong to a scenario spec
        try:
            parts.append(render(name if kind == "scenario" else base))
        except (solvers.PluginError, ProblemPluginError) as exc:
            parts.append(f"{kind} {base}: [failed to load] {exc}")
        except (solvers.SolverError, ProblemError) as exc:
            errors.append(str(exc))
    if not parts:
        raise ProblemError(f"show: {name!r} is neither a solver nor a scenario ({'; '.join(errors)})")
    return "\n\n".join(parts)
