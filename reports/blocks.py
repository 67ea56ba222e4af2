"""The figure blocks of a report section, and the figures a section gets when its problem family
registers none of its own.

A :class:`Block` is a heading with figures and notes; :func:`add_figure` draws one figure into
it, so that a figure that cannot be drawn is a visible note, never a lost report, and writes it
as standalone SVG and PDF files while a report is rendered (:func:`exporting`). A family's own
figures (:class:`solvers.hooks.SectionFigures`) build their blocks with these;
:func:`open_loop_blocks` and :func:`closed_loop_blocks` are the generic ones.
"""

from __future__ import annotations

import contextlib
import contextvars
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from . import figures
from .runs import Run
from .scenario import ScenarioInfo
from .svg import exported_as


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


_SECTION: contextvars.ContextVar[tuple[Path, str] | None] = contextvars.ContextVar("section", default=None)
"""The folder standalone figures go to and the anchor of the section being drawn (see ``exporting``)."""


@contextlib.contextmanager
def exporting(folder: Path | None, anchor: str) -> Iterator[None]:
    """While a section is drawn: its figures also as standalone files in ``folder`` (none: not
    written), named by the section's ``anchor``, block and title."""
    token = _SECTION.set(None if folder is None else (folder, anchor))
    try:
        yield
    finally:
        _SECTION.reset(token)


def slug(text: str, limit: int = 60) -> str:
    """``text`` as a file-name part: lower case, runs of other characters as one ``-``."""
    return re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-")[:limit] or "figure"


def add_figure(block: Block, title: str, caption: str, draw: Callable[[], str]) -> None:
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


def modes_caption(info: ScenarioInfo) -> str:
    """What each mode means, for a caption (e.g. ``A: obstacle avoidance > motion``)."""
    return "; ".join(f"{mode}: {text}" for mode, text in info.mode_descriptions)


def _states(block: Block, runs: list[Run], info: ScenarioInfo) -> None:
    add_figure(
        block,
        "State trajectories",
        "Each state under each backend's applied plan.",
        lambda: figures.states_figure(runs),
    )


def open_loop_blocks(
    runs: list[Run],
    info: ScenarioInfo,
    trajectories: Callable[[Block, list[Run], ScenarioInfo], None] = _states,
) -> list[Block]:
    """All backends together: trajectories (by default, every state; a family may draw its own
    with ``trajectories``), modes over the relaxed solution, cost / eta / gap."""
    block = Block("All backends")
    trajectories(block, runs, info)
    modes = modes_caption(info)
    add_figure(
        block,
        "Mode trajectories over the relaxed solution",
        "Shaded: the binary mode the backend applies; black: the relaxed solution it started from."
        + (f" {modes}." if modes else ""),
        lambda: figures.modes_over_relaxed_figure(runs),
    )
    add_figure(
        block,
        "Cost, rounding error and gap",
        "Bars: cost of the applied plan, eta and gap; ticks: relaxed cost (a lower bound where the backend has one).",
        lambda: figures.objective_figure(runs),
    )
    return [block]


def closed_loop_blocks(runs: list[Run]) -> list[Block]:
    """A closed-loop section: states, modes, timing, cost."""
    block = Block("All backends")
    add_figure(block, "State trajectories", "Each state along each run.", lambda: figures.states_figure(runs))
    add_figure(
        block,
        "Applied modes",
        "Shaded: the applied mode; black: the first interval of each relaxed solve.",
        lambda: figures.modes_over_relaxed_figure(runs),
    )
    add_figure(
        block,
        "Per-step solve time",
        "Wall-clock time of each sampling instant.",
        lambda: figures.step_time_figure(runs),
    )
    add_figure(
        block, "Cost and rounding error", "Bars: cost and eta of each run.", lambda: figures.objective_figure(runs)
    )
    return [block]
