"""Plain-text tables of results rows (Markdown, and LaTeX for papers), for the terminal, results.md and the README."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence

import pandas as pd

from formulations.spec import spec_label

from .contract import TABLE_COLUMNS


def _cell(value) -> str:
    if value is pd.NA:  # a nullable integer without a value
        return ""
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        return f"{value:.4g}"
    text = str(value)
    return "" if text == "{}" else text.replace("|", "\\|")


def scenario_labels(rows: pd.DataFrame) -> pd.Series:
    """``scenario[k=v,...]`` per row from its ``scenario`` and ``scenario_options`` columns."""
    if "scenario_options" not in rows.columns:
        return rows["scenario"].astype(str)

    def label(scenario, options) -> str:
        try:
            parsed = json.loads(options) if isinstance(options, str) and options else {}
        except ValueError:
            parsed = {}
        return spec_label(str(scenario), parsed if isinstance(parsed, dict) else {})

    return pd.Series([label(s, o) for s, o in zip(rows["scenario"], rows["scenario_options"])], index=rows.index)


def markdown_table(rows: pd.DataFrame, columns: Sequence[str] | None = None) -> str:
    """A Markdown table of the given columns (default TABLE_COLUMNS; absent ones are skipped). The
    scenario column shows the scenario's options (``egerstedt[n_intervals=20]``); ``seed`` is
    shown (after ``options``) when the rows hold several seeds, ``mode_violations`` when a run broke
    a mode rule of its problem."""
    columns = list(columns or TABLE_COLUMNS)
    if "scenario" in rows.columns and len(rows):
        rows = rows.assign(scenario=scenario_labels(rows))
    if "seed" in rows.columns and rows["seed"].nunique() > 1 and "seed" not in columns:
        columns.insert(columns.index("options") + 1 if "options" in columns else len(columns), "seed")
    broken = "mode_violations" in rows.columns and (pd.to_numeric(rows["mode_violations"], errors="coerce") > 0).any()
    if broken and "mode_violations" not in columns:  # a problem's mode rules broken by some run
        columns.insert(
            columns.index("max_violation") + 1 if "max_violation" in columns else len(columns), "mode_violations"
        )
    columns = [c for c in columns if c in rows.columns]
    return markdown_grid(columns, ([_cell(row[c]) for c in columns] for _, row in rows.iterrows()))


def markdown_grid(columns: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """The one Markdown table writer: a header of ``columns`` and one line per row of cells
    (already formatted and escaped by the caller), without a trailing newline."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    return "\n".join(lines)


LATEX_SPECIALS = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
}
"""Characters LaTeX reads as commands, and how a table cell writes them."""


def latex_escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped, for a table cell."""
    return "".join(LATEX_SPECIALS.get(char, char) for char in str(text))


def latex_grid(columns: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """The one LaTeX table writer: a booktabs ``tabular`` (``\\toprule``, ``\\midrule``,
    ``\\bottomrule``; needs ``\\usepackage{booktabs}``) of ``columns`` and rows of plain cells,
    which it escapes; first column left-aligned, the others right-aligned."""
    lines = [
        "\\begin{tabular}{l" + "r" * (len(columns) - 1) + "}",
        "\\toprule",
        " & ".join(latex_escape(c) for c in columns) + " \\\\",
        "\\midrule",
    ]
    lines += [" & ".join(latex_escape(c) for c in cells) + " \\\\" for cells in rows]
    lines += ["\\bottomrule", "\\end{tabular}"]
    return "\n".join(lines)
