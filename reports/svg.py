"""Matplotlib figures as inline SVG fragments that are safe to paste into one HTML page.

Why a module of its own: a report holds many SVGs in one document, so element ids must not
collide between them; text is drawn as glyph paths (the page looks the same in every browser,
with no font to fetch), and the comments matplotlib writes beside each glyph run (the label
text) are dropped so that no user string travels into the page outside Jinja2's escaping.

Most of a report figure's bytes are text machinery, not data: glyph outlines, one ``<use>`` per
character, style attributes and matplotlib's indentation. ``to_svg`` therefore also compacts
what matplotlib writes without changing the picture (see ``compact``).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import io
import itertools
import os
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

import matplotlib

matplotlib.use("Agg")  # noqa: E402 - no display, no GUI toolkit: the report renders headless
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .exports import write_export, write_export_text  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

STYLE: dict[RcKeyType, Any] = {
    "svg.fonttype": "path",
    "svg.hashsalt": "miocp-bench",  # deterministic ids (made unique per figure below)
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.4,
    "figure.dpi": 100,
}
"""Matplotlib settings of every report figure (sizes in points: readable at 100 % zoom)."""

FIGURE_WIDTH_IN = 11.0
"""Width of a full-width figure in inches; the page is laid out for about 1100 px."""

GLYPH_STEP = 16
"""Glyph outlines (matplotlib's 1/64 font units) are stored in steps of this many units: 1/4 of
the text run's unit, about 0.02 pt for 9-10 pt text; two digits a number instead of four."""

MAX_POINTS = 2000
"""A line drawn with more points than this is decimated (min/max per bucket) to keep SVGs small."""

P = ParamSpec("P")
R = TypeVar("R")
_COUNTER = itertools.count()
_ID = re.compile(r'\sid="([^"]+)"')
_COMMENT = re.compile(r"<!--.*?-->", re.S)
_LINK = re.compile(r'(?:xlink:)?href="#([^"]+)"|url\(#([^)]+)\)')
_METADATA = re.compile(r"<metadata>.*?</metadata>", re.S)
_BETWEEN_TAGS = re.compile(r">\s+<")
_PATH_DATA = re.compile(r'\bd="([^"]*)"')
_GLYPH = re.compile(r'd="([-\d\sMLQCz]*)" transform="scale\(0\.015625\)"')
_INTEGER = re.compile(r"-?\d+")
_PATH_COMMAND = re.compile(r"([MmLlHhVvCcSsQqTtAaZz])([^MmLlHhVvCcSsQqTtAaZz]*)")
_GROUP_TAG = re.compile(r"(<g>|<g [^>]*[^/]>|</g>)")
_TRANSLATE = re.compile(r"translate\(([^)]*)\)")
_POSITION = re.compile(r'\b([xy])="(-?\d+\.\d+)"')
_USE_MOVED = re.compile(r'<use (href="[^"]+") transform="translate\((\S+?)(?: (\S+?))?\)"/>')
_STYLE = re.compile(r'\bstyle="([^"]*)"')
_STYLE_SPACE = re.compile(r"\s*([:;,])\s*")
_DECIMAL = re.compile(r"-?\d+\.\d+")


def new_figure(
    n_rows: int = 1, n_cols: int = 1, height_in: float = 4.0, width_in: float = FIGURE_WIDTH_IN, **kwargs
) -> tuple[Figure, np.ndarray]:
    """A figure with a grid of axes (always a 2-D array), in the report's style."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(n_rows, n_cols, figsize=(width_in, height_in), squeeze=False, **kwargs)
    return fig, axes


_EXPORT: contextvars.ContextVar[Path | None] = contextvars.ContextVar("export", default=None)
"""Where :func:`to_svg` also writes each figure as a standalone SVG and PDF (None: nowhere)."""


@contextlib.contextmanager
def exported_as(path_stem: Path | None) -> Iterator[None]:
    """While active, the figures :func:`to_svg` makes are also written to ``<stem>.svg`` and
    ``<stem>.pdf`` (a second figure under the same stem gets ``-2``, ``-3``, ...), for papers."""
    token = _EXPORT.set(path_stem)
    try:
        yield
    finally:
        _EXPORT.reset(token)


def _export_pdf(fig: Figure) -> Path | None:
    """Write the figure as ``<stem>.pdf`` (a name free for both the PDF and the SVG) inside
    :func:`exported_as`, through the render's :class:`reports.exports.Exports`; the path, or None."""
    stem = _EXPORT.get()
    if stem is None:
        return None
    path, k = stem, 1
    while any(os.path.lexists(path.with_suffix(suffix)) for suffix in (".pdf", ".svg")):
        k += 1
        path = stem.with_name(f"{stem.name}-{k}")
    write_export(
        path.with_suffix(".pdf"),
        lambda tmp: fig.savefig(tmp, format="pdf", metadata={"Creator": None}, bbox_inches="tight"),
    )
    return path


def to_svg(fig: Figure) -> str:
    """The figure as an ``<svg>`` element whose ids are unique in the page; closes the figure (and
    writes it as standalone files first, inside :func:`exported_as`)."""
    buf = io.StringIO()
    try:
        with plt.rc_context(STYLE):
            exported = _export_pdf(fig)
            fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None}, bbox_inches="tight")
    finally:
        plt.close(fig)
    svg = buf.getvalue()
    svg = compact(_COMMENT.sub("", svg[svg.index("<svg") :]), f"f{next(_COUNTER)}-")
    if exported is not None:  # the same picture as a file of its own (the page's compact SVG)
        text = '<?xml version="1.0" encoding="utf-8"?>\n' + svg
        write_export_text(exported.with_suffix(".svg"), text)
    return svg


def compact(svg: str, prefix: str) -> str:
    """matplotlib's SVG made small and safe to paste: ids that something links to renamed to
    ``prefix`` plus a short counter (unique in the page), all other ids dropped; no metadata,
    no indentation, no ``<g>`` without attributes, ``href`` for ``xlink:href`` (SVG 2), glyphs
    placed by x / y, glyph outlines in steps of GLYPH_STEP; path data (each command letter once
    per run), positions and translations to 0.1 of their unit (0.1 pt, or finer inside a scaled
    glyph run: invisible on screen); style attributes without spaces. Under half the bytes of
    matplotlib's output for the same picture."""
    linked = {a or b for a, b in _LINK.findall(svg)}
    short = {name: f"{prefix}{np.base_repr(k, 36)}" for k, name in enumerate(sorted(linked))}

    def rename(match: re.Match) -> str:
        name = match.group(1)
        return f' id="{short[name]}"' if name in short else ""

    def relink(match: re.Match) -> str:
        href, url = match.groups()
        return f'href="#{short[href]}"' if href else f"url(#{short[url]})"

    svg = _METADATA.sub("", svg).replace(' xmlns:xlink="http://www.w3.org/1999/xlink"', "")
    svg = _BETWEEN_TAGS.sub("><", svg)
    svg = _ID.sub(rename, svg)
    svg = _LINK.sub(relink, svg)
    svg = _GLYPH.sub(_coarse_glyph, svg)
    svg = _PATH_DATA.sub(lambda m: f'd="{_path_data(m.group(1))}"', svg)
    svg = _TRANSLATE.sub(lambda m: f"translate({_rounded(m.group(1))})", svg)
    svg = _POSITION.sub(lambda m: f'{m.group(1)}="{_rounded(m.group(2))}"', svg)
    svg = _USE_MOVED.sub(_use_at, svg)
    svg = _STYLE.sub(lambda m: 'style="' + _STYLE_SPACE.sub(r"\1", m.group(1).strip()) + '"', svg)
    return _without_bare_groups(svg)


def _coarse_glyph(match: re.Match) -> str:
    """A glyph outline in steps of GLYPH_STEP font units, its scale grown to match."""
    data = _INTEGER.sub(lambda m: str(round(int(m.group(0)) / GLYPH_STEP)), match.group(1))
    return f'd="{data}" transform="scale({GLYPH_STEP / 64:g})"'


def _path_data(data: str) -> str:
    """Path data rounded (``_rounded``), each command letter written once per run of it (the
    numbers after a command repeat it, those after M / m are line-tos), no space beside a
    letter: a polyline costs its coordinates and little more."""
    out, implicit = [], ""
    for command, numbers in _PATH_COMMAND.findall(_rounded(data)):
        numbers = " ".join(numbers.split())
        if command == implicit and numbers:
            out.append(" " + numbers)
        else:
            out.append(command + numbers)
        implicit = {"M": "L", "m": "l", "Z": "", "z": ""}.get(command, command)
    return "".join(out)


def _without_bare_groups(svg: str) -> str:
    """The SVG without its ``<g>`` elements that have no attribute (they change nothing; they
    were matplotlib's id holders), their content kept in place."""
    parts, bare = _GROUP_TAG.split(svg), list[bool]()
    for k in range(1, len(parts), 2):
        tag = parts[k]
        if tag == "</g>":
            if bare.pop():
                parts[k] = ""
        else:
            bare.append(tag == "<g>")
            if tag == "<g>":
                parts[k] = ""
    return "".join(parts)


def _use_at(match: re.Match) -> str:
    """A ``<use>`` moved by a translation alone (a glyph of a text run) placed by x / y instead:
    the same position (SVG adds x, y after the transform), a third of the bytes."""
    href, x, y = match.groups()
    return f'<use {href} x="{x}"' + (f' y="{y}"' if y not in (None, "0") else "") + "/>"


def _rounded(text: str) -> str:
    """Every decimal number in ``text`` to one decimal, without trailing zeros."""
    return _DECIMAL.sub(lambda m: f"{float(m.group(0)):.1f}".rstrip("0").rstrip("."), text)


def discard(fig: Figure) -> None:
    """Close a figure that will not be shown (nothing to draw after all)."""
    plt.close(fig)


def label(text: object) -> str:
    """A user string as a matplotlib label drawn as it is: every ``$`` escaped (no mathtext,
    which would also fail on a malformed formula; matplotlib shows ``\\$`` as ``$``), and not
    hidden from the legend (as a leading ``_`` would be)."""
    text = str(text).replace("$", r"\$")
    return f" {text}" if text.startswith("_") else text


def styled(draw: Callable[P, R]) -> Callable[P, R]:
    """Run a figure function under STYLE: every artist it creates (titles, legends, ticks)
    gets the report's fonts, without touching the process-wide matplotlib settings."""

    @functools.wraps(draw)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with plt.rc_context(STYLE):
            return draw(*args, **kwargs)

    return wrapper


def decimate(y: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of ``y`` to draw: all of them for short series, else first, min, max and last of
    each of ``max_points / 4`` buckets, so that a long line keeps its envelope (peaks, minima)."""
    n = len(y)
    if n <= max_points:
        return np.arange(n)
    values = np.where(np.isfinite(y), y, np.nan)
    keep = [0, n - 1]
    for bucket in np.array_split(np.arange(n), max(1, max_points // 4)):
        chunk = values[bucket]
        keep += [bucket[0], bucket[-1]]
        if np.isfinite(chunk).any():
            keep += [bucket[int(np.nanargmin(chunk))], bucket[int(np.nanargmax(chunk))]]
    return np.unique(keep)


def changes(y: np.ndarray) -> np.ndarray:
    """Indices where a piecewise-constant series changes (plus both ends): a step plot drawn only
    through these is exact, however long the run."""
    n = len(y)
    if n <= 2:
        return np.arange(n)
    y = np.asarray(y, float)
    diff = np.flatnonzero(~((y[1:] == y[:-1]) | (np.isnan(y[1:]) & np.isnan(y[:-1])))) + 1
    return np.unique(np.concatenate([[0], diff - 1, diff, [n - 1]]))
