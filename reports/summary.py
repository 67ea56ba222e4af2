"""The summary table of one report section: one row per run, best values marked.

A value is "best" when it is the lowest of its column among the runs with status ``ok`` (the
highest for ``min_distance``: more clearance), and at least two ok runs have a value; runs that
are not ok are shown with their status and error but never compete.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from benchmark import contract
from benchmark.contract import HIGHER_IS_BETTER, LOWER_IS_BETTER

from .runs import options_text

ORDER = contract.REPORT_COLUMNS
"""The columns a section's table can show, in its order."""
ALWAYS = contract.REPORT_ALWAYS
"""Columns of every summary table; the others appear when a run has a value."""
OPTIONAL = tuple(c for c in ORDER if c not in ALWAYS)
INTEGER = tuple(c for c in ORDER if contract.column(c).kind == contract.INTEGER)
TEXT = tuple(c for c in ORDER if contract.column(c).kind == contract.TEXT)
HELP = {c: contract.column(c).brief for c in ORDER if contract.column(c).brief}
"""A column's help in the table header (the contract's ``brief``)."""


@dataclass(frozen=True)
class Cell:
    text: str
    kind: str = "num"  # "num" | "text"
    best: bool = False


@dataclass(frozen=True)
class TableRow:
    cells: list[Cell]
    status: str

    @property
    def failed(self) -> bool:
        return self.status != "ok"


@dataclass(frozen=True)
class Table:
    columns: list[str]
    help: list[str]
    rows: list[TableRow]


def _number(value) -> float | None:
    if isinstance(value, bool) or value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _present(rows: pd.DataFrame, column: str) -> bool:
    if column not in rows:
        return False
    if column == "seed":
        return rows[column].nunique(dropna=True) > 1
    if column == "mode_violations":  # only where the problem has mode rules that a run breaks
        return bool((pd.to_numeric(rows[column], errors="coerce") > 0).any())
    if column in TEXT:
        return any(isinstance(v, str) and v.strip() for v in rows[column])
    return bool(rows[column].map(lambda v: _number(v) is not None).any())


def columns_of(rows: pd.DataFrame) -> list[str]:
    """The columns a section's table shows, in ORDER."""
    return [c for c in ORDER if (c in ALWAYS and c in rows) or (c in OPTIONAL and _present(rows, c))]


def best_values(rows: pd.DataFrame, columns: list[str]) -> dict[str, float]:
    """Per comparable column, the best value among ok runs (when at least two ok runs have one)."""
    ok = rows[rows["status"] == "ok"]
    best = {}
    for column in columns:
        if column not in LOWER_IS_BETTER + HIGHER_IS_BETTER:
            continue
        values = [v for v in (_number(x) for x in ok[column]) if v is not None]
        if len(values) >= 2:
            best[column] = max(values) if column in HIGHER_IS_BETTER else min(values)
    return best


def _format(column: str, value) -> str:
    if column == "options":
        return options_text(value)
    if column in TEXT:
        return "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)
    number = _number(value)
    if number is None:
        return ""
    if column in INTEGER and number == int(number):
        return str(int(number))
    return f"{number:.4g}"


def summary_table(rows: pd.DataFrame) -> Table:
    """The table of one section's runs (rows in stored order)."""
    columns = columns_of(rows)
    best = best_values(rows, columns)
    out = []
    for _, row in rows.iterrows():
        status = str(row.get("status", ""))
        cells = []
        for column in columns:
            value = row[column]
            number = _number(value)
            is_best = (
                status == "ok"
                and column in best
                and number is not None
                and bool(np.isclose(number, best[column], rtol=1e-9, atol=1e-12))
            )
            cells.append(Cell(_format(column, value), "text" if column in TEXT else "num", is_best))
        out.append(TableRow(cells, status))
    return Table(columns, [HELP.get(c, "") for c in columns], out)
