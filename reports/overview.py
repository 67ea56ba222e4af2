"""The report's first section: every configuration over all instances of the folder.

Where a folder compares at least two configurations, the page opens with what ``miocp-bench
compare`` computes (:mod:`benchmark.compare`): the summary per configuration (status counts,
shifted geometric mean of solve_s, medians, wins, the virtual best) and the Dolan-Moré
performance profiles of solve time and cost. The per-scenario sections follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from benchmark.analysis import statistics as compare
from benchmark.analysis.folders import anytime_traces, with_anytime

from .anytime import gap_figure
from .profiles import profile_figure
from .summary import Cell, Table, TableRow
from .svg import exported_as
from .tables import write_table

__all__ = ["Overview", "overview"]

COLUMNS = tuple(c for c in compare.SUMMARY_COLUMNS if not c.endswith("_iqr"))
"""The summary's columns the page shows (its medians without their IQRs)."""
HELP = {
    "config": "solver with the options that differ from its defaults",
    "instances": "distinct (problem, scenario, mode, seed) it ran",
    "sgm_solve_s": "shifted geometric mean of solve_s (shift 1 s)",
    "cost_median": "median cost of its ok runs",
    "switches_median": "median switch count of its ok runs",
    "max_violation_median": "median max_violation of its ok runs",
    "wins": "instances where its cost is the best of the ok runs (ties count for each)",
    "first_incumbent_s": "median time to the search's first incumbent (solvers that record their search)",
    "gap_1pct_s": "median time until the search's gap is at most 1 %",
}


@dataclass
class Overview:
    table: Table
    figures: list[tuple[str, str]] = field(default_factory=list)  # (title, svg)
    notes: list[str] = field(default_factory=list)


def _cell(column: str, value: object) -> Cell:
    if column == "config":
        return Cell(str(value), "text")
    if isinstance(value, float) and math.isnan(value):
        return Cell("", "num")
    if isinstance(value, float) and value == int(value) and column in ("instances", "wins"):
        return Cell(str(int(value)))
    return Cell(f"{value:.4g}" if isinstance(value, float) else str(value))


def _gap_figure(keyed: pd.DataFrame, traces: dict[str, list]) -> str:
    by_config: dict[str, list] = {}
    for run_id, config in zip(keyed["run_id"].astype(str), keyed["config"]):
        if run_id in traces:
            by_config.setdefault(config, []).append(traces[run_id])
    return gap_figure(by_config) if by_config else ""


def overview(results: pd.DataFrame, export: Path | None = None, directory: Path | None = None) -> Overview | None:
    """The overview of a folder's rows, or None where it holds one configuration only (its sections
    say all there is) or rows that cannot be compared (a note then says why); with ``export``, its
    table also in ``export/tables/overview.csv|tex`` and its profiles in ``export/figures``. With the
    results folder ``directory``, its runs' anytime traces add the median times to a first incumbent
    and to a 1 % gap, and a figure of the gap over time."""
    try:
        keyed = compare.with_keys(results)
        if keyed["config"].nunique() < 2:
            return None
        summary = compare.summary(results)
        traces = anytime_traces(directory, results) if directory is not None else {}
        if traces:
            summary = with_anytime(summary, results, traces)
        profiles = pd.concat(
            [compare.profile(compare.performance_ratios(results, m), m) for m in ("time", "cost")], ignore_index=True
        )
    except ValueError as exc:  # e.g. one case stored twice: say so instead of a wrong comparison
        return Overview(Table([], [], []), notes=[f"No comparison over all runs: {exc}"])
    columns = [c for c in COLUMNS if c in summary.columns]
    rows = [TableRow([_cell(c, record[c]) for c in columns], "ok") for record in summary.to_dict("records")]
    table = Table(columns, [HELP.get(c, "") for c in columns], rows)
    figures = []
    for metric, title in (("time", "Performance profile: solve time"), ("cost", "Performance profile: cost")):
        with exported_as(None if export is None else export / "figures" / f"overview-profile-{metric}"):
            figures.append((title, profile_figure(profiles, metric)))
    gap_svg = ""
    if traces:
        with exported_as(None if export is None else export / "figures" / "overview-anytime-gap"):
            gap_svg = _gap_figure(keyed, traces)
    if gap_svg:
        figures.append(("Anytime behaviour: gap over time", gap_svg))
    if export is not None:
        write_table(table, export / "tables" / "overview")
    return Overview(table, figures)
