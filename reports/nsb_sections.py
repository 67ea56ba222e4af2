"""The nsb family's report figures: its :class:`solvers.hooks.SectionFigures`, registered under the
entry-point group ``miocp_bench.figures`` as ``nsb`` (this package's ``pyproject.toml``), as a
plugin family would register its own.

Closed loop: per solver, the paper's figures side by side with the baseline
(:func:`reports.runs.baseline`; with more than PAIRED_MAX_ROBOTS robots SOLVERS_PER_BLOCK solvers
share a block with it), then the solve times. Open loop: robot paths and distances in place of
the state trajectories, then the generic mode and cost figures. The figures themselves are in
:mod:`reports.nsb_figures`.
"""

from __future__ import annotations

import functools

from . import figures, nsb_figures
from .blocks import Block, add_figure, modes_caption, open_loop_blocks
from .runs import Run, baseline, robots, split_figureless
from .scenario import ScenarioInfo

PAIRED_MAX_ROBOTS = 3
"""Sections with at most this many robots (the paper's) show each solver beside the baseline in
a block of its own; bigger ones draw SOLVERS_PER_BLOCK solvers and the baseline in one set of
figures, so that the baseline's many robots are drawn once for them instead of once per solver."""
SOLVERS_PER_BLOCK = 2
"""Solvers in one block of a many-robot section: with the baseline, one row of three path panels."""


def section_figures(runs: list[Run], info: ScenarioInfo, mode: str) -> list[Block]:
    """The figure blocks of an nsb section (the family's figure hook)."""
    if mode == "open_loop":
        return open_loop_blocks(runs, info, _paths_and_distances)
    return closed_loop_blocks(runs, info)


def _paths_and_distances(block: Block, runs: list[Run], info: ScenarioInfo) -> None:
    """The open-loop trajectories of robots: their paths and their distance to the nearest obstacle."""
    add_figure(
        block,
        "Robot paths",
        "One panel per backend; obstacles with their safe-distance circles.",
        lambda: nsb_figures.paths_figure(runs, info),
    )
    add_figure(
        block,
        "Distance to the nearest obstacle",
        "Dashed line: the safe distance.",
        lambda: nsb_figures.per_robot_figure(runs, info, nsb_figures.DISTANCE),
    )


def comparisons(others: list[Run], base: Run | None) -> list[list[Run]]:
    """The runs of each figure block: each solver with the baseline (the paper's layout), or,
    for more than PAIRED_MAX_ROBOTS robots, SOLVERS_PER_BLOCK solvers with the baseline."""
    if not others:
        return [[base]] if base is not None else []
    many = max(len(robots(r.trajectory)) for r in others) > PAIRED_MAX_ROBOTS
    size = SOLVERS_PER_BLOCK if many else 1
    chunks = [others[k : k + size] for k in range(0, len(others), size)]
    return [chunk + [base] if base is not None else chunk for chunk in chunks]


def _heading(runs: list[Run], base: Run | None) -> str:
    """A block's heading: ``sur vs logic``, or ``sur, cia vs logic`` for several solvers."""
    solvers = [r.name for r in runs if r is not base]
    if base is None or not solvers:
        return " vs ".join(r.name for r in runs)
    return f"{', '.join(solvers)} vs {base.name}"


def _paper_figures(block: Block, pair: list[Run], info: ScenarioInfo) -> None:
    """Figs. 4-12 of Chen et al. 2020 for the runs of one block."""
    d = f"d = {info.safe_distance_m:g} m" if info.safe_distance_m else "the safe distance"
    modes = modes_caption(info)
    zoom = (
        f" Time axes are zoomed to each robot's obstacle encounter (within {nsb_figures.near_radius_m(info):g} m "
        f"of an obstacle, ±{nsb_figures.ENCOUNTER_PAD_S:g} s) when that is a short part of the run."
    )
    add_figure(
        block,
        "Robot paths",
        f"Paths of every robot (start: open circle), references dashed, obstacles with "
        f"their safe-distance circles ({d}); as Figs. 4 and 8 of Chen et al. 2020.",
        lambda: nsb_figures.paths_figure(pair, info),
    )
    add_figure(
        block,
        "Distance to the nearest obstacle",
        f"Dashed line: {d}; below it the safe distance is violated (Figs. 5 and 9)." + zoom,
        lambda: nsb_figures.per_robot_figure(pair, info, nsb_figures.DISTANCE),
    )
    add_figure(
        block,
        "Tracking error",
        "Distance between each robot and its reference position (Figs. 6 and 10)." + zoom,
        lambda: nsb_figures.per_robot_figure(pair, info, nsb_figures.TRACKING),
    )
    add_figure(
        block,
        "Active composite task",
        (f"{modes} (Figs. 7 and 11)." if modes else "Figs. 7 and 11.") + zoom,
        lambda: nsb_figures.modes_figure(pair, info),
    )
    try:
        found = nsb_figures.encounters(pair, info)
    except Exception as exc:  # noqa: BLE001 - as in add_figure: a visible note, not a lost report
        block.notes.append(f"Moving-obstacle snapshots: not drawn ({type(exc).__name__}: {exc})")
        found = []
    for encounter in found:
        add_figure(
            block,
            f"Moving obstacle at {encounter.t_start_s:.2f}-{encounter.t_end_s:.2f} s",
            "The robot that meets the moving obstacle, at evenly spaced times while it is within sensing range: "
            "its path so far, its position (dot), the obstacle with its safe-distance circle; the box gives "
            "each run's distance to the obstacle and active composite task (Fig. 12).",
            functools.partial(nsb_figures.snapshots_figure, pair, info, encounter),
        )


def closed_loop_blocks(runs: list[Run], info: ScenarioInfo) -> list[Block]:
    """Per solver, the paper's figures side by side with the baseline (all solvers in one block
    for many robots, see ``comparisons``); then solve times."""
    base = baseline(runs)
    others, left_out = split_figureless([r for r in runs if r.frame is not None and r is not base])
    blocks = []
    for pair in comparisons(others, base):
        block = Block(_heading(pair, base))
        _paper_figures(block, pair, info)
        blocks.append(block)
    if left_out:
        blocks[-1].notes.append(
            f"{', '.join(r.name for r in left_out)}: compared in the table and the solve-time figure; their "
            "trajectory figures are left out to keep the report small (their solver draws none beside others)."
        )
    timing = Block("Solve time per step, all runs")
    add_figure(
        timing,
        "Per-step solve time",
        "Wall-clock time of each sampling instant (all robots together).",
        lambda: figures.step_time_figure(runs),
    )
    return blocks + [timing]
