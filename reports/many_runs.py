"""Sections with many runs (repetitions over seeds, sweeps): a few representative runs get the
per-run figures, the rest are summarised.

A report of a thousand runs cannot draw a thousand sets of trajectory figures (a 200-run folder
gave 32 MB in 3.5 min that way). Where a section has more than :data:`FIGURE_RUNS` runs, each
configuration (solver with options) is drawn by its best and its worst run by cost among the
``ok`` ones (its first run if none is ok), and one figure shows every run: the distribution of
cost, switches, violation and step time per configuration over the seeds.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .figures import horizontal_boxes
from .runs import run_name
from .svg import label, new_figure, styled, to_svg

__all__ = ["FIGURE_RUNS", "distribution_figure", "representatives"]

FIGURE_RUNS = 8
"""A section with more runs than this draws per-run figures for representatives only."""
DISTRIBUTION_METRICS = (
    ("cost", "cost"),
    ("switches", "switches"),
    ("max_violation", "max_violation"),
    ("mean_step_ms", "mean step (ms)"),
)


def _config(rows: pd.DataFrame) -> pd.Series:
    return pd.Series([run_name(r) for r in rows.to_dict("records")], index=rows.index)


def representatives(rows: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """The rows whose runs get per-run figures (all when there are at most FIGURE_RUNS), in stored
    order, and a note saying what was left out ("" when nothing was)."""
    if len(rows) <= FIGURE_RUNS:
        return rows, ""
    chosen: list = []
    for _, runs in rows.groupby(_config(rows), sort=False):
        ok = runs[runs["status"].astype(str) == "ok"]
        cost = pd.to_numeric(ok["cost"], errors="coerce")
        if cost.notna().any():
            chosen += [cost.idxmin(), cost.idxmax()]
        else:
            chosen.append(runs.index[0])
    picked = rows[rows.index.isin(set(chosen))]  # in row order
    note = (
        f"{len(rows)} runs: the trajectory figures show each configuration's best and worst run by cost "
        f"({len(picked)} runs); every run is in the table and in the distribution figure."
    )
    return picked, note


@styled
def distribution_figure(rows: pd.DataFrame) -> str:
    """Per configuration, the distribution of each metric over its runs (box 25-75 %, whiskers
    5-95 %, every run a dot; cost, switches and violation over ok runs, step time over all)."""
    configs = _config(rows)
    names = list(dict.fromkeys(configs))
    panels = [
        (c, t) for c, t in DISTRIBUTION_METRICS if c in rows and pd.to_numeric(rows[c], errors="coerce").notna().any()
    ]
    if not panels or not names:
        return ""
    fig, axes = new_figure(1, len(panels), height_in=0.45 * len(names) + 1.4, sharey=True)
    y = np.arange(len(names))[::-1]
    ok = rows["status"].astype(str) == "ok"
    for ax, (column, title) in zip(axes[0], panels):
        values = pd.to_numeric(rows[column], errors="coerce")
        use = values.notna() & (ok if column != "mean_step_ms" else True)
        data = [values[use & (configs == name)].to_numpy(float) for name in names]
        filled = [k for k, d in enumerate(data) if len(d)]
        if filled:
            ax.boxplot(
                [data[k] for k in filled],
                positions=y[filled],
                **horizontal_boxes(ax),
                whis=(5, 95),
                widths=0.6,
                showfliers=False,
            )
        for k in filled:
            jitter = np.linspace(-0.15, 0.15, len(data[k])) if len(data[k]) > 1 else np.zeros(1)
            ax.plot(data[k], y[k] + jitter, ".", color=f"C{k % 10}", alpha=0.5, ms=3)
        ax.set_title(title)
        ax.grid(axis="y", visible=False)
    axes[0, 0].set_yticks(y, [label(n) for n in names])
    fig.tight_layout()
    return to_svg(fig)
