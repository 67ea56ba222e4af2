"""Generate ``docs/mintoc.md``: the mintOC problem library solved by the harness, one table per problem.

``python -m tools.mintoc_docs [--out DIR] [--bnb-time-limit-s S]`` runs, open loop through
:func:`benchmark.runner.run_case`, every mintOC scenario with ``sur``, ``cia`` (the problem's switch
limit), ``cia`` with at most four switches and ``bnb`` (time-limited), for F-8 also the known
three-switch control on the grid, then Fuller's problem with
``sur`` on several grids (its chattering: switches grow with N), and writes ``DIR/mintoc.md``.
Every number in that file comes from these runs or from the reference values in
:mod:`formulations.library.mintoc`; nothing is typed by hand. It takes a few minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import formulations
from benchmark.run.metrics import metrics
from benchmark.run.runner import Case, run_case
from benchmark.run.simulate import open_loop, worst_status
from benchmark.store.metadata import machine, now_iso, package_version, solver_versions
from benchmark.store.storage import atomic_write_text
from benchmark.tables import markdown_grid
from formulations.library.mintoc import SCENARIOS as MINTOC_SCENARIOS
from formulations.library.mintoc.f8_aircraft import F8_SWITCH_TIMES_S
from formulations.problem import Problem
from tools.mintoc_checks import CHECKS, TIE_RULE, KnownPlan
from tools.mintoc_notes import NOTES

SCENARIOS = MINTOC_SCENARIOS
"""The mintOC scenarios, in the order of the document."""
TIGHT_TOL = 1e-12
"""Ipopt tol for problems whose objective is ~1e-5 (Fuller): the default 1e-8 stops ~1 % above the optimum."""
CHATTERING_N = (25, 50, 100, 200, 400)
"""Grids on which Fuller's problem is rounded to show that the switch count grows with N."""
EXTRA_SWITCH_LIMIT = 4
SUR_OPTIONS = {"nlp": "ipopt"}
"""sur with Ipopt, as cia and bnb: one converged open-loop solve per problem, as the published values were
computed (sur's default preset picks fatrop, tuned for closed-loop MPC)."""
COMMAND = "python -m tools.mintoc_docs"
COLUMNS = ("method", "status", "cost", "relaxed_cost", "switches", "eta", "max_violation", "solve_s")


@dataclass(frozen=True)
class Method:
    """One row of a problem's table: a label and the solver spec it runs."""

    label: str
    solver: str
    options: dict = field(default_factory=dict, hash=False)


def needs_tight_tolerance(problem: Problem) -> bool:
    """Fuller's objectives (~1e-5) need the relaxed NLP solved to TIGHT_TOL."""
    return problem.name in ("fuller", "fuller_multimode")


def methods(problem: Problem, bnb_time_limit_s: float) -> list[Method]:
    """The rows of a problem's table: SUR (continuous controls re-solved with the modes fixed), CIA with the
    problem's limit, CIA with EXTRA_SWITCH_LIMIT, sto (without mode rules), bnb; the first row's relaxed
    value is the relaxed row."""
    nlp = {"tol": TIGHT_TOL} if needs_tight_tolerance(problem) else {}
    limit = "none" if problem.max_switches is None else ", ".join(map(str, problem.max_switches))
    out = [Method("sur", "sur", {**SUR_OPTIONS, **nlp})]
    out.append(Method(f"cia (max_switches = {limit})", "cia", nlp))
    if problem.max_switches is None or max(problem.max_switches) != EXTRA_SWITCH_LIMIT:
        extra = {**nlp, "max_switches": EXTRA_SWITCH_LIMIT}
        out.append(Method(f"cia (max_switches = {EXTRA_SWITCH_LIMIT})", "cia", extra))
    if problem.mode_rules is None:  # sto declines mode rules (stated on the grid it moves)
        out.append(Method("sto (switching times of cia's plan)", "sto", nlp))
    out.append(Method(f"bnb ({bnb_time_limit_s:g} s limit)", "bnb", {**nlp, "time_limit_s": bnb_time_limit_s}))
    return out


def run_method(problem: Problem, method: Method) -> dict:
    """One open-loop run of ``method`` on ``problem`` through the harness; its results row."""
    row, _ = run_case(Case(problem.scenario, method.solver, dict(method.options), "open_loop"), problem)
    return {**row, "method": method.label}


def cell(value: object) -> str:
    """A table cell: floats to 6 significant digits, NaN and missing as empty."""
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value).replace("|", "\\|")


def markdown(rows: Sequence[dict], columns: Sequence[str]) -> str:
    return markdown_grid(columns, ([cell(r.get(c)) for c in columns] for r in rows))


def f8_three_switch_row(problem: Problem) -> dict:
    """F-8's control that reaches x(T) = 0 (F8_SWITCH_TIMES_S), sampled at the interval midpoints,
    evaluated open loop like any plan: what the nonconvex relaxation misses."""
    mid_s = (np.arange(problem.n_intervals) + 0.5) * problem.dt_s
    plus = np.searchsorted(F8_SWITCH_TIMES_S, mid_s) % 2 == 0  # +xi first, then alternating
    w = np.array([problem.modes_to_w([problem.mode_index("plus_xi" if on else "minus_xi")]) for on in plus])
    traj = open_loop(problem, KnownPlan(problem, w))
    return {
        **metrics(problem, traj),
        "status": worst_status(traj.step_status),
        "method": "three-switch control of F8_SWITCH_TIMES_S on the grid",
    }


def relaxed_row(first_row: dict) -> dict:
    """The relaxed NLP's value (the ``relaxed_cost`` of the first run: sur's, or cia's) as a row of its own."""
    return {"method": "relaxed NLP", "status": first_row.get("status"), "cost": first_row.get("relaxed_cost")}


def discretisation(problem: Problem) -> str:
    settings = problem.settings
    return (
        f"N = {problem.n_intervals} intervals on [0, {problem.horizon_s:g}] s, NLP {settings.discretisation} "
        f"per interval, plant {settings.plant}"
    )


def reference_lines(problem: Problem, measured: dict[str, dict] | None = None) -> list[str]:
    """One line per reference value, with the note of NOTES on where our value differs from it and why
    (its numbers from ``measured``, the results of the CHECKS it names)."""
    ref = problem.metadata.get("reference", {})
    notes = NOTES.get(problem.scenario, {})
    lines = []
    for key, value in ref.items():
        line = f"- `{key}`: {value:.10g}" if isinstance(value, float) else f"- `{key}`: {value}"
        if key in notes:
            line += " — " + notes[key].format(**(measured or {}))
        lines.append(line)
    return lines


def measured_checks(scenarios: Sequence[str]) -> dict[str, dict]:
    """The results of the CHECKS the notes of ``scenarios`` quote, by check name (runs them; a minute or two)."""
    names = [n for n in CHECKS if any("{" + n + "[" in note for s in scenarios for note in NOTES.get(s, {}).values())]
    out = {}
    for name in names:
        print(f"check {name} ...", file=sys.stderr, flush=True)
        out[name] = CHECKS[name]()
    return out


def first_line(text: str | None) -> str:
    return (text or "").strip().splitlines()[0] if text and text.strip() else ""


def problem_section(scenario: str, bnb_time_limit_s: float, measured: dict[str, dict] | None = None) -> str:
    """The heading, discretisation, table and reference values (with their notes) of one scenario."""
    problem = formulations.build(scenario)
    spec = formulations.scenarios()[scenario]
    rows = []
    for method in methods(problem, bnb_time_limit_s):
        rows.append(run_method(problem, method))
        print(
            f"  {scenario}: {method.label}: {rows[-1].get('status')} cost {cell(rows[-1].get('cost'))}",
            file=sys.stderr,
            flush=True,
        )
    if problem.name == "f8_aircraft":
        rows.append(f8_three_switch_row(problem))
    table = markdown([relaxed_row(rows[0]), *rows], COLUMNS)
    errors = [f"- {r['method']}: {r['error']}" for r in rows if r.get("error")]
    parts = [
        f"## {scenario}",
        "",
        f"{spec.summary}. Problem family `{problem.name}`; {discretisation(problem)}.",
        "",
        table,
        "",
    ]
    if errors:
        parts += ["Solver messages:", "", *errors, ""]
    refs = reference_lines(problem, measured if measured is not None else measured_checks([scenario]))
    if refs:
        parts += [
            f"Reference values (`{problem.scenario}` metadata, sources in its builder's docstring) and where "
            "our values differ from them: in the **plan** (other modes) or in its **evaluation** (the same "
            "modes, another integrator or solver tolerance):",
            "",
            *refs,
            "",
        ]
    return "\n".join(parts)


def chattering_section(scenarios: Sequence[str] = ("fuller", "fuller_soft"), grid: Sequence[int] = CHATTERING_N) -> str:
    """SUR on Fuller's problem on several grids: the switch count grows with N (chattering)."""
    rows = []
    for scenario in scenarios:
        for n in grid:
            problem = formulations.build(scenario, n_intervals=n)
            row = run_method(problem, Method("sur", "sur", {**SUR_OPTIONS, "tol": TIGHT_TOL}))
            rows.append({**row, "N": n})
    columns = ("scenario", "N", "status", "cost", "relaxed_cost", "switches", "eta", "max_violation")
    return "\n".join(
        [
            "## Fuller's problem: chattering",
            "",
            "The optimal control of Fuller's problem switches infinitely often; the rounded plans show it "
            "as a switch count that grows with the grid (`sur`, relaxed NLP to tol = "
            f"{TIGHT_TOL:g}; `max_violation` of `fuller` is the miss of the end state).",
            "",
            markdown(rows, columns),
            "",
        ]
    )


def header(started_at: str, elapsed_s: float, command: str = COMMAND) -> str:
    info = machine()
    versions = ", ".join(f"{k} {v}" for k, v in solver_versions().items())
    return "\n".join(
        [
            "# The mintOC problem library",
            "",
            f"Generated by `{command}` (miocp-bench {package_version()}, {started_at}, {elapsed_s:.0f} s) on "
            f"{info['cpu']}, {info['cores']} cores, Python {info['python']}; {versions}. Do not edit by hand: "
            "run the command again.",
            "",
            "Every run is open loop: one solve from x0, the plan applied to the plant, the metrics of the results "
            "contract; `sur` runs with Ipopt (`nlp = ipopt`) like `cia` and `bnb`. `relaxed NLP` is the relaxed "
            "optimum found by Ipopt (a lower bound only where the relaxation "
            "is convex or Ipopt found its global optimum); `cost` is the plan's cost on the plant (with the terminal "
            "cost); `eta` the rounding error; `max_violation` the worst violation of any constraint (path "
            "constraints, state and control bounds, terminal constraints; the results contract's definition); "
            "`solve_s` the solve time. bnb's `relaxed_cost` is its lower bound "
            "(local for nonconvex relaxations). Fuller's objective is ~1.5e-5, so its relaxed NLPs (bnb's nodes "
            f"included) are solved to tol = {TIGHT_TOL:g}: Ipopt's default 1e-8 is ~1 % of that objective. "
            "Problem definitions, equations, sources and how each reference "
            "value was obtained: the docstrings of the modules of `formulations/library/mintoc/` "
            "(one per problem kind); the independent checks (SciPy re-simulation, published values, "
            "convergence): `tests/test_mintoc.py` and `tests/test_mintoc_more.py`.",
            "",
        ]
    )


def generate(
    bnb_time_limit_s: float = 30.0,
    scenarios: Sequence[str] = SCENARIOS,
    chattering_grid: Sequence[int] = CHATTERING_N,
    command: str = COMMAND,
) -> str:
    """The whole document (runs every solve; minutes)."""
    started_at, start = now_iso(), time.perf_counter()
    measured = measured_checks(scenarios)
    sections = []
    for scenario in scenarios:
        print(f"{scenario} ...", file=sys.stderr, flush=True)
        sections.append(problem_section(scenario, bnb_time_limit_s, measured))
    if chattering_grid:
        print("fuller chattering ...", file=sys.stderr, flush=True)
        sections.append(chattering_section(grid=chattering_grid))
    sections.append(ties_section())
    return header(started_at, time.perf_counter() - start, command) + "\n" + "\n".join(sections)


def ties_section() -> str:
    """How CIA chooses among plans of equal integral error (TIE_RULE)."""
    return "\n".join(["## Ties in CIA", "", TIE_RULE.strip(), ""])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=COMMAND, description=first_line(__doc__))
    parser.add_argument("--out", default="docs", help="folder to write mintoc.md into (default: docs)")
    parser.add_argument("--bnb-time-limit-s", type=float, default=30.0, help="bnb's time limit per problem (s)")
    args = parser.parse_args(argv)
    if not args.bnb_time_limit_s > 0:
        parser.error("--bnb-time-limit-s: must be > 0")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"--out: cannot create {out}: {exc}")
    command = f"{COMMAND} --out {args.out} --bnb-time-limit-s {args.bnb_time_limit_s:g}"
    text = generate(args.bnb_time_limit_s, command=command)
    atomic_write_text(out / "mintoc.md", text)
    print(f"wrote {out / 'mintoc.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
