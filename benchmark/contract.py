"""The results contract: every column of a results row, in one place.

One row per run; the columns, their order, types, units and meanings are public API. They are
defined once, as the fields of :class:`ResultRow` (in on-disk order), and everything else is read
off it: :data:`COLUMNS` (one :class:`Column` per field), the dtype lists storage writes and checks
(:data:`RESULT_COLUMNS`, :data:`COLUMN_DTYPES`, ...), the named selections tables and comparisons
show (:data:`TABLE_COLUMNS`, :data:`KEY_COLUMNS`, ...; :func:`select` refuses a name outside the
contract), and the table of docs/concepts.md ("The results contract", written by
``python -m tools.contract_docs``). The status vocabulary is :mod:`solvers.status`, re-exported here.

Adding a column is adding its field here (``later=True``: folders written before it still read)
and the metric that computes it (:func:`benchmark.metrics.metrics`); then
``python -m tools.contract_docs`` rewrites the docs' table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from solvers.status import PLANNED, SEVERITY, STATUSES, VERDICTS, severity, worst_status

__all__ = [
    "Column",
    "ResultRow",
    "COLUMNS",
    "RESULT_COLUMNS",
    "EXTRA_COLUMNS",
    "LATER_COLUMNS",
    "INTEGER_COLUMNS",
    "FLOAT_COLUMNS",
    "TEXT_COLUMNS",
    "COLUMN_DTYPES",
    "TRAJECTORY",
    "TRAJECTORY_COLUMNS",
    "STATUSES",
    "SEVERITY",
    "PLANNED",
    "VERDICTS",
    "severity",
    "worst_status",
    "column",
    "select",
    "LOWER_IS_BETTER",
    "HIGHER_IS_BETTER",
    "TABLE_COLUMNS",
    "SOLVE_COLUMNS",
    "IDENTITY_COLUMNS",
    "KEY_COLUMNS",
    "RATIO_COLUMNS",
    "RESULT_METRICS",
    "SEED_METRICS",
    "SUMMARY_METRICS",
    "SUMMARY_STATUSES",
    "REPORT_COLUMNS",
    "REPORT_ALWAYS",
    "SECTION_COLUMNS",
    "BENCHMARK_COLUMNS",
]

INTEGER, FLOAT, TEXT = "Int64", "float64", "text"
"""The kinds of column: nullable integers (pandas ``Int64``), floats, strings."""
KINDS = {
    INTEGER: "a nullable integer (empty where there is none: a row without a value leaves the others integers)",
    FLOAT: "a float (NaN where there is none)",
    TEXT: "a string (empty where there is none)",
}
"""What each kind holds, as the docs' table says it."""
_MISSING = {INTEGER: None, FLOAT: math.nan, TEXT: ""}


def _entry(kind: str, meaning: str, unit: str, later: bool, extra: bool, brief: str, better: str) -> Any:
    """A field of :class:`ResultRow`: its missing value as default, the rest of its entry as metadata."""
    metadata = {"kind": kind, "unit": unit, "meaning": meaning, "later": later, "extra": extra}
    return field(default=_MISSING[kind], metadata={**metadata, "brief": brief, "better": better})


def _text(meaning: str, unit: str = "", *, later: bool = False, extra: bool = False, brief: str = "") -> Any:
    return _entry(TEXT, meaning, unit, later, extra, brief, "")


def _number(meaning: str, unit: str, *, later: bool = False, brief: str = "", better: str = "") -> Any:
    return _entry(FLOAT, meaning, unit, later, False, brief, better)


def _integer(meaning: str, unit: str = "", *, later: bool = False, brief: str = "", better: str = "") -> Any:
    return _entry(INTEGER, meaning, unit, later, False, brief, better)


_BY_SEVERITY = ", ".join(f"`{s}`" for s in sorted(STATUSES, key=severity)[:-1]) + f" or `{max(STATUSES, key=severity)}`"
_VERDICTS = ", ".join(f"`{s}`" for s in VERDICTS)
_STEP_TIME = "time of one solve (a sampling instant, all agents together), timed by the harness around `Compiled.solve`"


@dataclass
class ResultRow:
    """One results row, every column of the contract in on-disk order (the fields' metadata: kind,
    unit, meaning; ``later``: added after folders could have been written without it; ``extra``:
    beyond the contract; ``brief``: a report table's header help; ``better``: ``lower`` or ``higher``
    where a smaller or a larger value is the better one). A field not set holds its kind's missing
    value (``""``, NaN, None)."""

    problem: str = _text("the problem family (`Problem.name` of the built problem)")
    scenario: str = _text(
        "the scenario as asked for: a registered name, a template's instance (`nsb_crossing_30`) or `module:function`"
    )
    scenario_options: str = _text(
        "the options given to the scenario's builder, JSON with sorted keys (`{}` for none)", "JSON"
    )
    problem_fingerprint: str = _text(
        "which problem the run solved, `<structure>-<numbers>` (12 hexadecimal digits each, "
        "`formulations.fingerprint.problem_fingerprint`): *structure* hashes the CasADi operations of every "
        "expression (each use of a number a placeholder), the dimensions, the names of states, controls, "
        "parameters, modes and constraints, the grid N and the integrators; *numbers* hashes every number: the "
        "expressions' constants, x0, bounds, default parameters, horizon, final time, slack weights, switch "
        "limits, mode rules, and those of the environment and rule supervisor. The same scenario with the same "
        "options has the same fingerprint in every process; another seed of a seeded scenario changes the "
        "numbers part, another N the structure part. Empty when the problem failed to build, and in folders "
        "written before the column existed. `compare` uses it to tell when two folders ran different problems "
        "under one name",
        later=True,
    )
    solver: str = _text("the solver name (or `module:Class`)")
    options: str = _text(
        "the solver's options that differ from its defaults (or its preset's), JSON: the same for every spelling "
        "of one configuration (`sur[max_iter=3000]` is `{}`) and in every row of it, a timeout's too",
        "JSON",
    )
    mode: str = _text(
        "`open_loop` (one solve from x0, the plan applied) or `closed_loop` (MPC: solve at every sample, apply "
        "the first interval)"
    )
    status: str = _text(
        f"{_BY_SEVERITY}; in closed loop the worst over the steps (`error` then says how many steps were not ok, "
        "and the first reason). A step that gave no plan has the solver's own verdict "
        f"({_VERDICTS}), else `error`, open and closed loop alike. A run whose plant state turned NaN or inf "
        "stopped there: `error`, its `error` naming the states and the time, its metrics those of the steps before"
    )
    cost: float = _number(
        "the objective evaluated on the plant trajectory with the ground-truth parameters: integral of "
        "L + Σ w_j L_j, plus dt·P·max(0, −g)² of the soft constraints at every sample; open loop adds the "
        "terminal cost and the last node's penalty, as the OCP does",
        "objective",
        brief="eq. (10) over the run (closed loop) or the OCP objective of the applied plan (open loop)",
        better="lower",
    )
    relaxed_cost: float = _number(
        "open loop: the relaxed NLP value (a lower bound, local for nonconvex problems)",
        "objective",
        brief="objective of the relaxed problem: a lower bound where the solver has one",
    )
    gap: float = _number(
        "open loop: (cost − relaxed_cost) / max(|cost|, 1e-12)",
        "relative",
        brief="(cost - relaxed_cost) / |cost|",
        better="lower",
    )
    switches: int | None = _integer(
        "changes of the applied mode, in all groups",
        "count",
        brief="changes of the applied mode, all groups",
        better="lower",
    )
    switches_per_agent: str = _text(
        "changes of the applied mode per group", "JSON list of counts", brief="switches per mode group"
    )
    max_violation: float = _number(
        "the largest violation of any constraint, in its own unit: max(0, −g) of hard and soft path constraints "
        "and max(0, x_lb − x, x − x_ub) of the state bounds at every sample time, the control bounds per "
        "interval, and in open loop the terminal constraints on the final state (a closed loop's horizons end "
        "beyond the run)",
        "the constraint's unit",
        brief="largest path-constraint violation (NSB: metres inside the safe distance)",
        better="lower",
    )
    worst_constraint: str = _text(
        "where `max_violation` is: `safe_distance[1]` (row 1 of a path constraint), `x_ub[velocity_mps]`, "
        "`u_lb[heat]`, `terminal:reach`; empty when nothing is violated"
    )
    mode_violations: int | None = _integer(
        "how many times the applied plan breaks the problem's mode rules (`Problem.mode_rules`: minimum up and "
        "down times, maximum and total up times, allowed transitions, forbidden times; definitions in "
        "`formulations/mode_rules.py`), 0 without rules; empty in folders written before 0.3.0. Tables show it "
        "when a run breaks one",
        "count",
        later=True,
        brief="times the applied plan breaks the problem's mode rules (dwell times, transitions, ...)",
        better="lower",
    )
    integral_violation: float = _number(
        "the same violations (terminal ones excluded) summed over constraint rows and intervals, times dt",
        "the constraint's unit × s",
        brief="integral of the violation over time (NSB: metre-seconds)",
        better="lower",
    )
    min_distance: float = _number(
        "the smallest value of the problem's `distance` output (NSB: metres to the nearest obstacle)",
        "m",
        brief="smallest distance to an obstacle (m); best = largest",
        better="higher",
    )
    eta: float = _number(
        "the largest rounding error (SUR's or CIA's integral error) of the run's solves",
        "s",
        brief="largest rounding error of the run (integral approximation)",
        better="lower",
    )
    mean_step_ms: float = _number(
        f"{_STEP_TIME}: the mean over a closed loop's solves (open loop: its one solve)",
        "ms",
        brief="mean wall-clock time of one sampling instant (ms)",
        better="lower",
    )
    median_step_ms: float = _number(
        "the median of the same times; empty in folders written before it was added", "ms", later=True, better="lower"
    )
    max_step_ms: float = _number(
        "the largest of the same times",
        "ms",
        brief="largest wall-clock time of one sampling instant (ms)",
        better="lower",
    )
    solve_s: float = _number("the sum of the step times", "s", better="lower")
    compile_s: float = _number(
        "the time of `Solver.compile` (everything built once)",
        "s",
        brief="time to build the solver's model once (s)",
        better="lower",
    )
    n_steps: int | None = _integer(
        "solves of the run (1 in open loop; in a closed loop stopped by a NaN plant state, the steps before)",
        "count",
        brief="number of solves",
    )
    seed: int | None = _integer(
        "the repetition's seed: seeded scenarios are built with it, and `Solver.seed` and Python's and NumPy's "
        "global generators get it"
    )
    version: str = _text("the package version")
    started_at: str = _text("the start time", "UTC, ISO 8601")
    error: str = _text("what went wrong (empty when nothing did)", brief="why the run or some of its steps failed")
    run_id: str = _text(
        "the case's identity (scenario, its options, solver, its options in canonical form, mode, seed): the "
        "trajectory's file name and what `--resume` skips",
        extra=True,
    )

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ResultRow:
        """A row of the columns in ``values`` (the others missing); ValueError naming a key outside the contract."""
        row = cls()
        row.update(values)
        return row

    def update(self, values: Mapping[str, Any]) -> None:
        """Set the columns in ``values``; ValueError naming a key outside the contract, nothing set."""
        unknown = [key for key in values if key not in BY_NAME]
        if unknown:
            raise ValueError(f"not columns of the results contract: {', '.join(map(str, unknown))}")
        for key, value in values.items():
            setattr(self, key, value)

    def to_dict(self) -> dict[str, Any]:
        """Every column, in contract order (the row a store appends, a worker sends, ``--json`` prints)."""
        return {c.name: getattr(self, c.name) for c in COLUMNS}


@dataclass(frozen=True)
class Column:
    """One column of the contract, as :class:`ResultRow` declares it."""

    name: str
    kind: str
    unit: str
    meaning: str
    later: bool = False
    extra: bool = False
    brief: str = ""
    better: str = ""

    @property
    def dtype(self) -> str:
        """The pandas dtype it is stored as (``object`` for text)."""
        return "object" if self.kind == TEXT else self.kind


COLUMNS: tuple[Column, ...] = tuple(Column(f.name, **f.metadata) for f in fields(ResultRow))
"""Every column, in on-disk order."""
BY_NAME = {c.name: c for c in COLUMNS}


def column(name: str) -> Column:
    """The contract's entry of ``name``; ValueError for a name outside it."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise ValueError(f"{name!r} is not a column of the results contract") from None


def select(*names: str) -> tuple[str, ...]:
    """A named selection of columns, each checked to be one (a renamed column fails here, on import)."""
    return tuple(column(name).name for name in names)


def _of(kind: str) -> tuple[str, ...]:
    return tuple(c.name for c in COLUMNS if c.kind == kind)


RESULT_COLUMNS = [c.name for c in COLUMNS if not c.extra]
"""The results contract: these names are public API (docs/concepts.md, "The results contract"); readers rely on them."""
EXTRA_COLUMNS = [c.name for c in COLUMNS if c.extra]
"""Columns beyond the contract that the harness writes (``run_id`` identifies a case for --resume)."""
LATER_COLUMNS = tuple(c.name for c in COLUMNS if c.later)
"""Contract columns added after a folder's first rows could have been written (``mode_violations``
in 0.3.0, then ``median_step_ms`` and ``problem_fingerprint``): a folder written before has none,
and reads (and resumes) with them missing, i.e. empty in its old rows."""
INTEGER_COLUMNS = _of(INTEGER)
"""Nullable integers (pandas ``Int64``): a row without a value (a timeout) leaves the others integers."""
FLOAT_COLUMNS = _of(FLOAT)
TEXT_COLUMNS = _of(TEXT)
"""Strings, ``""`` where there is none."""
COLUMN_DTYPES = {name: BY_NAME[name].dtype for name in INTEGER_COLUMNS + FLOAT_COLUMNS + TEXT_COLUMNS}
"""The dtype of every column, fixed across appends."""
LOWER_IS_BETTER = tuple(c.name for c in COLUMNS if c.better == "lower")
"""Columns where the smaller value is the better one (a report marks the best of its ok runs)."""
HIGHER_IS_BETTER = tuple(c.name for c in COLUMNS if c.better == "higher")
"""Columns where the larger value is the better one (``min_distance``: more clearance)."""

TRAJECTORY = (
    Column("t_s", FLOAT, "s", "the sample time"),
    Column("step_ms", FLOAT, "ms", "the time of the solve at that sample (the run's step times)"),
    Column("step_status", TEXT, "", "the status of that solve (a step whose solver failed is marked here)"),
)
"""Columns every stored trajectory has (besides one per state, mode, control and output)."""
TRAJECTORY_COLUMNS = tuple(c.name for c in TRAJECTORY)

# --------------------------------------------------------------------------- named selections
TABLE_COLUMNS = select(
    "scenario", "solver", "options", "status", "cost", "switches", "switches_per_agent", "max_violation",
    "worst_constraint", "integral_violation", "min_distance", "mean_step_ms", "median_step_ms", "max_step_ms",
)  # fmt: skip
"""The columns of a Markdown table of rows (the terminal, results.md, the README)."""
SOLVE_COLUMNS = select(
    "problem", "scenario", "solver", "options", "status", "cost", "relaxed_cost", "gap", "switches",
    "max_violation", "eta", "solve_s", "compile_s", "error",
)  # fmt: skip
"""The columns ``miocp-bench solve`` prints."""
IDENTITY_COLUMNS = select("run_id", "scenario", "solver", "mode", "seed")
"""The columns of a row that say which case it is a run of; they must be its case's."""
KEY_COLUMNS = select("problem", "scenario", "solver", "options", "mode", "seed")
"""What a comparison keys runs on (an instance and a configuration)."""
RATIO_COLUMNS = {"time": column("solve_s").name, "cost": column("cost").name}
"""The column behind each performance-ratio metric."""
RESULT_METRICS = select(
    "cost", "switches", "max_violation", "integral_violation", "mean_step_ms", "max_step_ms", "solve_s", "compile_s",
    "eta",
)  # fmt: skip
"""Columns a results threshold (``--fail-on``) may name: larger is worse for each."""
SEED_METRICS = select("cost", "switches", "max_violation", "mean_step_ms")
"""What a comparison's statistics over seeds summarise; all but ``mean_step_ms`` over ok runs only."""
SUMMARY_METRICS = select("cost", "switches", "max_violation")
"""The medians and IQRs of a comparison's summary (over ok runs)."""
SUMMARY_STATUSES = ("ok", "limit", "timeout", "infeasible", "error")
"""The statuses (:data:`STATUSES`) in the order a comparison's summary counts them."""
REPORT_COLUMNS = select(
    "solver", "options", "seed", "status", "cost", "relaxed_cost", "gap", "eta", "switches", "switches_per_agent",
    "max_violation", "mode_violations", "integral_violation", "min_distance", "mean_step_ms", "max_step_ms",
    "compile_s", "n_steps", "error",
)  # fmt: skip
"""The columns of a report section's table, in its order."""
REPORT_ALWAYS = select(
    "solver", "options", "status", "cost", "switches", "switches_per_agent", "max_violation", "integral_violation",
    "min_distance", "mean_step_ms", "max_step_ms",
)  # fmt: skip
"""Columns of every report table; the other :data:`REPORT_COLUMNS` appear when a run has a value."""
SECTION_COLUMNS = select("problem", "scenario", "mode")
"""What a report's sections are keyed by (the scenario with its options)."""
BENCHMARK_COLUMNS = select("status", "cost", "switches", "max_violation")
"""The results columns a pytest-benchmark page shows first, when a benchmark's ``extra_info`` holds them."""
