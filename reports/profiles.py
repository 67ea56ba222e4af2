"""Dolan-Moré performance profiles as figures: one step line per configuration, for solve time
and for cost, written as standalone SVG and PDF files for papers (and as inline SVG for a page).

The profile rows come from :func:`benchmark.compare.profile` (columns ``metric, config, tau,
fraction``); this module only draws them.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from benchmark.store.folder_files import write_atomic

from .svg import STYLE, label, new_figure, to_svg

__all__ = ["METRIC_TITLES", "profile_figure", "write_profile_figures"]

METRIC_TITLES = {
    "time": "solve time: fraction of instances within a factor tau of the fastest",
    "cost": "cost: fraction of instances within 1 + (cost - best) / |best| <= tau",
}


def _draw(profiles: pd.DataFrame, metric: str) -> Figure:
    """The figure of one metric's profile (log2 tau axis; a line ends at the largest finite tau)."""
    rows = profiles[profiles["metric"] == metric]
    fig, axes = new_figure(height_in=3.6, width_in=7.0)
    ax = axes[0, 0]
    tau_max = float(rows["tau"].max()) if len(rows) else 2.0
    right = max(2.0, tau_max * 1.25)
    for config, line in rows.groupby("config", sort=True):
        tau = np.r_[line["tau"].to_numpy(float), right]
        fraction = np.r_[line["fraction"].to_numpy(float), line["fraction"].iloc[-1]]
        ax.step(tau, fraction, where="post", label=label(config))
    ax.set_xscale("log", base=2)
    ax.set_xlim(1.0, right)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("tau")
    ax.set_ylabel("fraction of instances")
    ax.set_title(METRIC_TITLES.get(metric, metric))
    if len(rows):
        ax.legend(loc="lower right")
    return fig


def profile_figure(profiles: pd.DataFrame, metric: str) -> str:
    """One metric's profile as an inline SVG fragment (ids unique in a page)."""
    return to_svg(_draw(profiles, metric))


def write_profile_figures(profiles: pd.DataFrame, directory: str | Path) -> list[Path]:
    """``profile_<metric>.svg`` and ``.pdf`` in ``directory`` for every metric of ``profiles``; the
    paths written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for metric in sorted(profiles["metric"].unique()) if len(profiles) else ():
        fig = _draw(profiles, metric)
        try:
            with plt.rc_context(STYLE):
                for suffix in ("svg", "pdf"):
                    path = directory / f"profile_{metric}.{suffix}"
                    save = partial(fig.savefig, format=suffix, metadata={"Creator": None}, bbox_inches="tight")
                    write_atomic(path, save)  # atomic: no link written through, no partial file left by a kill
                    written.append(path)
        finally:
            plt.close(fig)
    return written
