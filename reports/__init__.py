"""Self-contained HTML reports: a results folder (``render``) or a pytest-benchmark JSON file
(``render_pytest_benchmark``), as one offline page.

The page has no script, no stylesheet link and no external resource: figures are inline SVG
drawn by matplotlib (Agg), the page is a Jinja2 template with autoescaping, so every string a
user chose (problem, scenario, solver names, options, error messages) reaches the page escaped.

A results folder's page opens with every configuration over all instances when it compares
several (``reports.overview``: the summary of ``miocp-bench compare`` and the performance
profiles), then has one section per problem / scenario / mode: the summary table
(``reports.summary``), then figures. NSB closed-loop runs get the paper's figures, each solver
side by side with the logic baseline (``reports.nsb_figures``; with more than three robots two
solvers share a block with it, see ``PAIRED_MAX_ROBOTS``); open-loop runs get state and mode
trajectories over the relaxed solution and cost / eta / gap bars (``reports.figures``). A
section of many runs draws these for each configuration's best and worst run and shows all runs
in a distribution figure (``reports.many_runs``).
"""

from __future__ import annotations

import contextvars
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import jinja2
import pandas as pd

from benchmark import problem_changes
from benchmark.contract import SECTION_COLUMNS
from benchmark.folder_files import check_file
from benchmark.storage import atomic_write_text, load_results
from benchmark.tables import scenario_labels

from . import figures, many_runs, nsb_figures
from .exports import Exports, check_exports
from .metadata import run_metadata
from .overview import overview
from .pytest_benchmark import ReportError, render_pytest_benchmark
from .runs import Run, baseline, load_runs, robots
from .scenario import ScenarioInfo, scenario_info
from .summary import Table, summary_table
from .svg import exported_as
from .tables import write_table

__all__ = ["ReportError", "check_render", "render", "render_pytest_benchmark"]

NSB_PROBLEM = "nsb"


@dataclass
class Figure:
    title: str
    caption: str
    svg: str


@dataclass
class Block:
    """A group of figures under one heading (one solver against the baseline, or all runs)."""

    heading: str
    figures: list[Figure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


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


def environment() -> jinja2.Environment:
    """The templates, with autoescaping on for every template (.j2 files are HTML here)."""
    return jinja2.Environment(
        loader=jinja2.PackageLoader("reports", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


_SECTION: contextvars.ContextVar[tuple[Path, str] | None] = contextvars.ContextVar("section", default=None)
"""The folder standalone figures go to and the anchor of the section being drawn (see ``render``)."""


def slug(text: str, limit: int = 60) -> str:
    """``text`` as a file-name part: lower case, runs of other characters as one ``-``."""
    return re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-")[:limit] or "figure"


def _add(block: Block, title: str, caption: str, draw: Callable[[], str]) -> None:
    """Draw one figure into ``block`` (and, while a report is rendered, as standalone SVG and PDF
    files named by section, block and title); a figure that cannot be drawn becomes a visible note."""
    where = _SECTION.get()
    stem = None if where is None else where[0] / f"{where[1]}-{slug(block.heading)}-{slug(title)}"
    try:
        with exported_as(stem):
            svg = draw()
    except Exception as exc:  # noqa: BLE001 - one broken figure must not cost the whole report
        block.notes.append(f"{title}: not drawn ({type(exc).__name__}: {exc})")
        return
    if svg:
        block.figures.append(Figure(title, caption, svg))


FIGURELESS_SOLVERS = ("fixed",)
"""Runs drawn in the tables and the solve-time figure only, when a section has MPC supervisors too:
a fixed priority order per mode would multiply the figures (six for h = 3) and the report's size."""


PAIRED_MAX_ROBOTS = 3
"""Sections with at most this many robots (the paper's) show each solver beside the baseline in
a block of its own; bigger ones draw SOLVERS_PER_BLOCK solvers and the baseline in one set of
figures, so that the baseline's many robots are drawn once for them instead of once per solver."""
SOLVERS_PER_BLOCK = 2
"""Solvers in one block of a many-robot section: with the baseline, one row of three path panels."""


def _comparisons(others: list[Run], base: Run | None) -> list[list[Run]]:
    """The runs of each figure block: each solver with the baseline (the paper's layout), or,
    for more than PAIRED_MAX_ROBOTS robots, SOLVERS_PER_BLOCK solvers with the baseline."""
    if not others:
        return [[base]] if base is not None else []
    many = max(len(robots(r.frame)) for r in others) > PAIRED_MAX_ROBOTS
    size = SOLVERS_PER_BLOCK if many else 1
    chunks = [others[k : k + size] for k in range(0, len(others), size)]
    return [chunk + [base] if base is not None else chunk for chunk in chunks]


def _heading(runs: list[Run], base: Run | None) -> str:
    """A block's heading: ``sur vs logic``, or ``sur, cia vs logic`` for several solvers."""
    solvers = [r.name for r in runs if r is not base]
    if base is None or not solvers:
        return " vs ".join(r.name for r in runs)
    return f"{', '.join(solvers)} vs {base.name}"


def _modes_caption(info: ScenarioInfo) -> str:
    return "; ".join(f"{mode}: {text}" for mode, text in info.mode_descriptions)


def _nsb_closed_loop(runs: list[Run], info: ScenarioInfo) -> list[Block]:
    """Per solver, the paper's figures side by side with the logic baseline (all solvers in one
    block for many robots, see ``_comparisons``); then solve times."""
    base = baseline(runs)
    others = [r for r in runs if r.frame is not None and r is not base]
    supervisors = [r for r in others if r.solver not in FIGURELESS_SOLVERS]
    left_out = [r for r in others if r.solver in FIGURELESS_SOLVERS] if supervisors else []
    others = supervisors or others  # fixed priority orders get figures only when nothing else is there
    comparisons = _comparisons(others, base)
    d = f"d = {info.safe_distance_m:g} m" if info.safe_distance_m else "the safe distance"
    modes = _modes_caption(info)
    zoom = (
        f" Time axes are zoomed to each robot's obstacle encounter (within {nsb_figures.near_radius_m(info):g} m "
        f"of an obstacle, ±{nsb_figures.ENCOUNTER_PAD_S:g} s) when that is a short part of the run."
    )
    blocks = []
    for pair in comparisons:
        block = Block(_heading(pair, base))
        _add(
            block,
            "Robot paths",
            f"Paths of every robot (start: open circle), references dashed, obstacles with "
            f"their safe-distance circles ({d}); as Figs. 4 and 8 of Chen et al. 2020.",
            lambda pair=pair: nsb_figures.paths_figure(pair, info),
        )
        _add(
            block,
            "Distance to the nearest obstacle",
            f"Dashed line: {d}; below it the safe distance is violated (Figs. 5 and 9)." + zoom,
            lambda pair=pair: nsb_figures.per_robot_figure(pair, info, nsb_figures.DISTANCE),
        )
        _add(
            block,
            "Tracking error",
            "Distance between each robot and its reference position (Figs. 6 and 10)." + zoom,
            lambda pair=pair: nsb_figures.per_robot_figure(pair, info, nsb_figures.TRACKING),
        )
        _add(
            block,
            "Active composite task",
            (f"{modes} (Figs. 7 and 11)." if modes else "Figs. 7 and 11.") + zoom,
            lambda pair=pair: nsb_figures.modes_figure(pair, info),
        )
        try:
            found = nsb_figures.encounters(pair, info)
        except Exception as exc:  # noqa: BLE001 - as in _add: a visible note, not a lost report
            block.notes.append(f"Moving-obstacle snapshots: not drawn ({type(exc).__name__}: {exc})")
            found = []
        for encounter in found:
            _add(
                block,
                f"Moving obstacle at {encounter.t_start_s:.2f}-{encounter.t_end_s:.2f} s",
                "The robot that meets the moving obstacle, at evenly spaced times while it is within sensing range: "
                "its path so far, its position (dot), the obstacle with its safe-distance circle; the box gives "
                "each run's distance to the obstacle and active composite task (Fig. 12).",
                lambda pair=pair, enc=encounter: nsb_figures.snapshots_figure(pair, info, enc),
            )
        blocks.append(block)
    if left_out:
        blocks[-1].notes.append(
            f"{', '.join(r.name for r in left_out)}: fixed priority orders, compared in the table and the solve-time "
            "figure; their trajectory figures are left out to keep the report small."
        )
    timing = Block("Solve time per step, all runs")
    _add(
        timing,
        "Per-step solve time",
        "Wall-clock time of each sampling instant (all robots together).",
        lambda: figures.step_time_figure(runs),
    )
    return blocks + [timing]


def _open_loop(runs: list[Run], info: ScenarioInfo, nsb: bool) -> list[Block]:
    """All backends together: trajectories, modes over the relaxed solution, cost / eta / gap."""
    block = Block("All backends")
    if nsb:
        _add(
            block,
            "Robot paths",
            "One panel per backend; obstacles with their safe-distance circles.",
            lambda: nsb_figures.paths_figure(runs, info),
        )
        _add(
            block,
            "Distance to the nearest obstacle",
            "Dashed line: the safe distance.",
            lambda: nsb_figures.per_robot_figure(runs, info, nsb_figures.DISTANCE),
        )
    else:
        _add(
            block,
            "State trajectories",
            "Each state under each backend's applied plan.",
            lambda: figures.states_figure(runs),
        )
    modes = _modes_caption(info)
    _add(
        block,
        "Mode trajectories over the relaxed solution",
        "Shaded: the binary mode the backend applies; black: the relaxed solution it started from."
        + (f" {modes}." if modes else ""),
        lambda: figures.modes_over_relaxed_figure(runs),
    )
    _add(
        block,
        "Cost, rounding error and gap",
        "Bars: cost of the applied plan, eta and gap; ticks: relaxed cost (a lower bound where the backend has one).",
        lambda: figures.objective_figure(runs),
    )
    return [block]


def _closed_loop(runs: list[Run]) -> list[Block]:
    """A closed-loop section of a problem without robots: states, modes, timing, cost."""
    block = Block("All backends")
    _add(block, "State trajectories", "Each state along each run.", lambda: figures.states_figure(runs))
    _add(
        block,
        "Applied modes",
        "Shaded: the applied mode; black: the first interval of each relaxed solve.",
        lambda: figures.modes_over_relaxed_figure(runs),
    )
    _add(
        block,
        "Per-step solve time",
        "Wall-clock time of each sampling instant.",
        lambda: figures.step_time_figure(runs),
    )
    _add(block, "Cost and rounding error", "Bars: cost and eta of each run.", lambda: figures.objective_figure(runs))
    return [block]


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


def _section_blocks(
    rows: pd.DataFrame, directory: Path, problem: str, mode: str, record: dict | None = None
) -> tuple[list[Block], list[str], ScenarioInfo]:
    """The figure blocks and notes of one section's rows (a few representatives' figures for many
    runs); ``record`` is what the runs stored of the scenario (None: the problem is built here)."""
    chosen, many = many_runs.representatives(rows)  # many runs: figures of a few, the rest summarised
    runs = load_runs(chosen, directory)
    info = scenario_info(str(rows["scenario"].iloc[0]), str(rows["scenario_options"].iloc[0]), record)
    if not any(r.frame is not None for r in runs):
        blocks = []
    elif mode == "open_loop":
        blocks = _open_loop(runs, info, problem == NSB_PROBLEM)
    elif problem == NSB_PROBLEM:
        blocks = _nsb_closed_loop(runs, info)
    else:
        blocks = _closed_loop(runs)
    notes = [f"{r.name}: no trajectory (status {r.status})" for r in runs if r.frame is None]
    notes += problem_changes.mixed_lines(rows, "this folder")  # a folder resumed after its scenario changed
    if many:
        notes.append(many)
        spread = Block("All runs")
        _add(
            spread,
            "Distribution over the runs",
            "Per configuration: box 25-75 %, whiskers 5-95 %, one dot per run (cost, switches and violation "
            "of ok runs, step time of all).",
            lambda rows=rows: many_runs.distribution_figure(rows),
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
    for k, ((problem, scenario, mode), rows) in enumerate(
        results.groupby(["problem", "scenario_label", "mode"], sort=False, dropna=False)
    ):
        anchor = f"section-{k + 1}"
        token = _SECTION.set(None if export is None else (export / "figures", anchor))
        try:
            blocks, notes, info = _section_blocks(rows, directory, str(problem), str(mode), scenarios.get(scenario))
        finally:
            _SECTION.reset(token)
        table = summary_table(rows)
        if export is not None:
            write_table(table, export / "tables" / f"{anchor}-{slug(problem)}-{slug(scenario)}-{slug(mode)}")
        out.append(
            Section(
                anchor,
                str(problem),
                str(scenario),
                str(mode),
                info.description,
                table,
                blocks,
                notes,
            )
        )
    return out


FOLDER_FILES = ("results.parquet", "results.csv", "results.md", "metadata.json", "plan.json", ".lock")
"""The results folder's own files (benchmark.storage, benchmark.lock), which a page must not replace;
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
