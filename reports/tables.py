"""The report's tables as files for papers: CSV and booktabs LaTeX, beside the page.

A :class:`reports.summary.Table` holds the formatted cells the page shows; the files hold the
same text, so a paper quotes the numbers the report shows.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from benchmark.tables import latex_grid

from .exports import write_export_text
from .summary import Table

__all__ = ["write_table"]


def write_table(table: Table, stem: Path) -> list[Path]:
    """``<stem>.csv`` and ``<stem>.tex`` of ``table`` (its columns, cells as the page shows them),
    each written through :func:`reports.exports.write_export_text` (atomically, in the render's journal)."""
    cells = [[cell.text for cell in row.cells] for row in table.rows]
    csv = stem.with_suffix(".csv")
    tex = stem.with_suffix(".tex")
    csv_text = pd.DataFrame(cells, columns=table.columns).to_csv(index=False)
    tex_text = latex_grid(table.columns, cells) + "\n"
    for path, text in ((csv, csv_text), (tex, tex_text)):
        write_export_text(path, text)
    return [csv, tex]
