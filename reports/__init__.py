"""Self-contained HTML reports: a results folder (``render``) or a pytest-benchmark JSON file
(``render_pytest_benchmark``), as one offline page.

The page has no script, no stylesheet link and no external resource: figures are inline SVG
drawn by matplotlib (Agg), the page is a Jinja2 template with autoescaping, so every string a
user chose (problem, scenario, solver names, options, error messages) reaches the page escaped.

A results folder's page opens with every configuration over all instances when it compares
several (``reports.overview``: the summary of ``miocp-bench compare`` and the performance
profiles), then has one section per problem / scenario / mode: the summary table
(``reports.summary``), then figures. A problem family may register figures of its own
(:func:`solvers.hooks.family_figures`: the paper's figures of the NSB family, each solver side
by side with the baseline, are registered so, ``reports.nsb_sections``); the others get state
and mode trajectories over the relaxed solution and cost / eta / gap bars (``reports.blocks``).
A section of many runs draws these for each configuration's best and worst run and shows all
runs in a distribution figure (``reports.many_runs``).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from benchmark.analysis import problem_changes
from benchmark.contract import SECTION_COLUMNS
from benchmark.store.folder_files import check_file
from benchmark.store.storage import atomic_write_text, load_results
from benchmark.tables import scenario_labels
from solvers import hooks
from solvers.registry import PluginError

from . import many_runs
from .blocks import Block, add_figure, closed_loop_blocks, exporting, open_loop_blocks, slug
from .exports import Exports, check_exports
from .metadata import run_metadata
from .overview import overview
from .pytest_benchmark import ReportError, render_pytest_benchmark
from .runs import Run, load_runs
from .scenario import ScenarioInfo, scenario_info
from .summary import Table, summary_table
from .tables import write_table
from .templating import environment

__all__ = ["ReportError", "check_render", "render", "render_pytest_benchmark"]


@dataclass
class Section:
    anchor: str
    problem: str
    scenario: str
    mode: str
    description: str
    table: Table
    blocks: list[Block]
    notes: list[str]


def _fill_problem(results: pd.DataFrame) -> pd.DataFrame:
    """Rows whose scenario failed to build have no problem name: take it from the scenario's other rows."""
    results = results.copy()
    for column in SECTION_COLUMNS:
        results[column] = results[column].astype(object).where(results[column].notna(), "").astype(str)
    results["scenario_label"] = scenario_labels(results)
    known = results[results["problem"] != ""].groupby("scenario")["problem"].first()
    missing = results["problem"] == ""
    results.loc[missing, "problem"] = results.loc[missing, "scenario"].map(known).fillna("")
    return results


def _figure_blocks(runs: list[Run], info: ScenarioInfo, family: str, mode: str, notes: list[str]) -> list[Block]:
    """The figures of a section with trajectories: those its problem family registers
    (:func:`solvers.hooks.family_figures`), else the generic ones. A family's figures that fail
    to load or raise are a note, and the section gets the generic figures."""
    try:
        hook = hooks.family_figures(family)
        blocks = hook(runs, info, mode) if hook is not None else None
    except PluginError as exc:
        notes.append(f"{exc}; the generic ones instead")
        blocks = None
    except Exception as exc:  # noqa: BLE001 - a family's broken figures must not cost the report
        notes.append(f"figures of problem family {family!r}: {type(exc).__name__}: {exc}; the generic ones instead")
        blocks = None
    if blocks is not None:
        return list(blocks)
    return open_loop_blocks(runs, info) if mode == "open_loop" else closed_loop_blocks(runs)


def _section_blocks(
    rows: pd.DataFrame, directory: Path, problem: str, mode: str, record: dict | None = None
) -> tuple[list[Block], list[str], ScenarioInfo]:
    """The figure blocks and notes of one section's rows (a few representatives' figures for many
    runs); ``record`` is what the runs stored of the scenario (None: the problem is built here)."""
    chosen, many = many_runs.representatives(rows)  # many runs: figures of a few, the rest summarised
    runs = load_runs(chosen, directory)
    info = scenario_info(str(rows["scenario"].iloc[0]), str(rows["scenario_options"].iloc[0]), record)
    notes = [f"{r.name}: no trajectory (status {r.status})" for r in runs if r.frame is None]
    blocks = _figure_blocks(runs, info, problem, mode, notes) if any(r.frame is not None for r in runs) else []
    notes += problem_changes.mixed_lines(rows, "this folder")  # a folder resumed after its scenario changed
    if many:
        notes.append(many)
        spread = Block("All runs")
        add_figure(
            spread,
            "Distribution over the runs",
            "Per configuration: box 25-75 %, whiskers 5-95 %, one dot per run (cost, switches and violation "
            "of ok runs, step time of all).",
            functools.partial(many_runs.distribution_figure, rows),
        )
        blocks = [spread, *blocks]
    return blocks, notes, info


def sections(
    results: pd.DataFrame, directory: Path, export: Path | None = None, scenarios: dict | None = None
) -> list[Section]:
    """One section per (problem, scenario with its options, mode), in the order the rows were stored;
    with ``export``, each figure also as SVG and PDF in ``export/figures`` and each table as CSV and
    LaTeX in ``export/tables`` (named by section anchor). ``scenarios``: what the runs recorded of
    each scenario, by label (default: read from the folder's metadata.json)."""
    out = []
    if scenarios is None:
        scenarios = run_metadata(directory, results).scenarios
    results = _fill_problem(results)
    for k, (key, rows) in enumerate(results.groupby(["problem", "scenario_label", "mode"], sort=False, dropna=False)):
        problem, scenario, mode = (str(part) for part in key)
        anchor = f"section-{k + 1}"
        with exporting(None if export is None else export / "figures", anchor):
            blocks, notes, info = _section_blocks(rows, directory, problem, mode, scenarios.get(scenario))
        table = summary_table(rows)
        if export is not None:
            write_table(table, export / "tables" / f"{anchor}-{slug(problem)}-{slug(scenario)}-{slug(mode)}")
        out.append(
            Section(
                anchor,
                problem,
                scenario,
                mode,
                info.description,
                table,
                blocks,
                notes,
            )
        )
    return out


FOLDER_FILES = ("results.parquet", "results.csv", "results.md", "metadata.json", "plan.json", ".lock")
"""The results folder's own files (benchmark.storage, benchmark.store.lock), which a page must not replace;
so must not its logs (``*.log``), hidden files (the manifest, temporary files) and trajectories."""


def check_render(directory: str | os.PathLike, output: str | os.PathLike | None = None) -> Path:
    """The page a render of ``directory`` writes (default DIR/report.html), after the checks it makes
    before writing anything: ReportError if the page would replace one of the folder's own files
    (:data:`FOLDER_FILES`, a log, a hidden file, a trajectory) or the folder; CorruptResults if the
    page or a file beside it is a link or not a regular file (``reports.exports.check_exports``)."""
    directory = Path(directory)
    path = Path(output) if output else directory / "report.html"
    folder, page = directory.resolve(), path.resolve()
    own = page.parent == folder and (page.name in FOLDER_FILES or page.suffix == ".log" or page.name.startswith("."))
    if own or page == folder or folder / "trajectories" in (page, *page.parents):
        raise ReportError(f"{path}: one of the results folder's own files, not a page; write the report elsewhere")
    check_file(path, what="report page")
    check_exports(path.parent)
    return path


def render(directory: str | os.PathLike, output: str | os.PathLike | None = None) -> Path:
    """Write the report of a results folder; returns its path (default DIR/report.html). Every
    figure is also written as SVG and PDF to ``figures/`` and every table as CSV and LaTeX to
    ``tables/`` beside the page (what an earlier render wrote or started there, and only that, is
    replaced: see :mod:`reports.exports`). Nothing is written before :func:`check_render` passed."""
    directory = Path(directory)
    path = check_render(directory, output)
    results = load_results(directory)
    export = path.parent  # figures/ and tables/ beside the page
    with Exports(export):
        meta = run_metadata(directory, results)
        html = (
            environment()
            .get_template("report.html.j2")
            .render(
                meta=meta,
                overview=overview(results, export, directory) if len(results) else None,
                sections=sections(results, directory, export, meta.scenarios),
            )
        )
        atomic_write_text(path, html)
    return path
