"""Figures for any problem: per-step solve times, state and mode trajectories (binary plan over
the relaxed solution), and cost / eta / gap of each backend.

Each function returns an inline SVG, or "" when no run holds what the figure needs.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
from matplotlib.artist import Artist
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .runs import Run, mode_groups, state_columns
from .svg import changes, decimate, label, new_figure, styled, to_svg

MAX_STATE_PANELS = 9
MAX_GROUP_PANELS = 4
"""Mode-trajectory figures show at most this many mode groups per run."""


def horizontal_boxes(ax) -> dict:
    """``boxplot`` keywords for horizontal boxes: matplotlib >= 3.10 spells it orientation=, older vert=False."""
    return (
        {"orientation": "horizontal"} if "orientation" in inspect.signature(ax.boxplot).parameters else {"vert": False}
    )


def _has_frame(runs: list[Run]) -> list[Run]:
    return [r for r in runs if r.frame is not None]


@styled
def step_time_figure(runs: list[Run]) -> str:
    """Distribution of the per-step solve time (ms, log scale) of every run with more than one
    step: box 25-75 %, whiskers 5-95 %, dots beyond, diamond the mean."""
    data, names, colors = [], [], []
    for run in _has_frame(runs):
        if "step_ms" not in run.trajectory:
            continue
        ms = run.trajectory["step_ms"].to_numpy(float)
        ms = ms[np.isfinite(ms) & (ms > 0)]
        if len(ms) > 1:
            data.append(ms)
            names.append(run.legend)
            colors.append(run.color)
    if not data:
        return ""
    fig, axes = new_figure(1, 1, height_in=0.45 * len(data) + 1.3)
    ax = axes[0, 0]
    positions = np.arange(len(data))[::-1]
    horizontal = horizontal_boxes(ax)
    box = ax.boxplot(
        data,
        positions=positions,
        **horizontal,
        whis=(5, 95),
        widths=0.6,
        patch_artist=True,
        showmeans=True,
        flierprops={"markersize": 2.5, "alpha": 0.5},
        meanprops={"marker": "D", "markerfacecolor": "white", "markeredgecolor": "k", "markersize": 5},
        medianprops={"color": "k"},
    )
    for patch, color in zip(box["boxes"], colors):
        patch.set_facecolor(color)
        patch.set_alpha(0.55)
    ax.set_yticks(positions, names)
    ax.set_xscale("log")
    ax.set_xlabel("solve time per step (ms, log scale)")
    for y, ms in zip(positions, data):
        ax.annotate(
            f"mean {ms.mean():.3g} ms, max {ms.max():.3g} ms",
            (ms.max(), y),
            xytext=(6, 0),
            textcoords="offset points",
            va="center",
            fontsize=8,
        )
    low, high = min(d.min() for d in data), max(d.max() for d in data)
    ax.set_xlim(low / 1.5, high * 12)
    ax.set_ylim(-0.6, len(data) - 0.4)
    fig.tight_layout()
    return to_svg(fig)


@styled
def states_figure(runs: list[Run]) -> str:
    """Each state over time, one panel per state and one line per run."""
    runs = [r for r in _has_frame(runs) if state_columns(r.trajectory)]
    if not runs:
        return ""
    states = state_columns(runs[0].trajectory)[:MAX_STATE_PANELS]
    n_cols = min(3, len(states))
    n_rows = math.ceil(len(states) / n_cols)
    fig, axes = new_figure(n_rows, n_cols, height_in=2.8 * n_rows + 0.5, sharex=True)
    styles = ("-", "--", ":", "-.")
    for ax, state in zip(axes.flat, states):
        for k, run in enumerate(runs):
            if state not in run.trajectory:
                continue
            t, y = run.trajectory["t_s"].to_numpy(float), run.trajectory[state].to_numpy(float)
            keep = decimate(y)
            ax.plot(t[keep], y[keep], styles[k % 4], color=run.color, label=run.legend)
        ax.set_title(label(state))
        ax.set_ylabel(label(_unit(state)))
    for ax in axes.flat[len(states) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    handles = [Line2D([], [], ls=styles[k % 4], color=r.color, label=r.legend) for k, r in enumerate(runs)]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 4), frameon=False)
    fig.tight_layout(rect=(0, 0.1 if n_rows == 1 else 0.05, 1, 1))
    return to_svg(fig)


def _unit(state: str) -> str:
    """A state's axis label from its name's unit suffix (``_m``, ``_mps``, ``_rad``, ``_s``)."""
    for suffix, unit in (("_mps", "m/s"), ("_m", "m"), ("_rad", "rad"), ("_s", "s")):
        if state.endswith(suffix):
            return f"{state[: -len(suffix)]} ({unit})"
    return state


@styled
def modes_over_relaxed_figure(runs: list[Run]) -> str:
    """The applied binary mode plan over the relaxed solution, per run and mode group: one lane
    per mode, shaded where the mode is active, the relaxed w (0..1 across the lane) as a black
    step line (closed loop: the first interval of each solve)."""
    panels = []
    for run in _has_frame(runs):
        for group in mode_groups(run.trajectory)[:MAX_GROUP_PANELS]:
            panels.append((run, group))
    if not panels:
        return ""
    heights = [0.42 * len(g.modes) + 0.9 for _, g in panels]
    fig, axes = new_figure(
        len(panels), 1, height_in=sum(heights) + 0.6, sharex=True, gridspec_kw={"height_ratios": heights}
    )
    relaxed_drawn = False
    for ax, (run, group) in zip(axes[:, 0], panels):
        t = run.trajectory["t_s"].to_numpy(float)
        for j, mode in enumerate(group.modes):
            if group.w(mode) in run.trajectory:
                spans = active_spans(t, run.trajectory[group.w(mode)].to_numpy(float))
                ax.broken_barh(spans, (j - 0.4, 0.8), color=run.color, alpha=0.45, lw=0)
            if group.w_rel(mode) in run.trajectory:
                w_rel = run.trajectory[group.w_rel(mode)].to_numpy(float)
                if np.isfinite(w_rel).any():
                    keep = changes(w_rel)
                    ax.step(t[keep], j - 0.4 + 0.8 * w_rel[keep], where="post", color="k", lw=1.0)
                    relaxed_drawn = True
        ax.set_yticks(range(len(group.modes)), [label(m) for m in group.modes])
        ax.set_ylim(-0.5, len(group.modes) - 0.5)
        ax.set_title(label(f"{run.name}: group {group.name}"), loc="left")
        ax.grid(axis="y", visible=False)
    axes[-1, 0].set_xlabel("t (s)")
    handles: list[Artist] = [Patch(color="0.5", alpha=0.45, label="binary mode active (applied plan)")]
    if relaxed_drawn:
        handles.append(Line2D([], [], color="k", lw=1.0, label="relaxed w of the mode (0 at lane bottom, 1 at top)"))
    fig.legend(handles=handles, loc="lower center", ncol=2, frameon=False)
    fig.tight_layout(rect=(0, 0.5 / (sum(heights) + 0.6), 1, 1))
    return to_svg(fig)


def active_spans(t_s: np.ndarray, w: np.ndarray) -> list[tuple[float, float]]:
    """(start, duration) of every maximal run of intervals where the binary w is 1; interval k
    is [t_k, t_k+1] (the last row of a trajectory holds no mode)."""
    on = np.nan_to_num(np.asarray(w, float)[: len(t_s) - 1]) > 0.5
    edges = np.flatnonzero(np.diff(np.concatenate([[False], on, [False]]).astype(int)))
    return [(float(t_s[a]), float(t_s[b] - t_s[a])) for a, b in zip(edges[::2], edges[1::2])]


def _finite(value) -> bool:
    return isinstance(value, (int, float, np.number)) and math.isfinite(float(value))


@styled
def objective_figure(runs: list[Run]) -> str:
    """Cost next to the relaxed cost (a lower bound where the solver has one), rounding error eta
    and gap of each run, as horizontal bars (panels without any value are left out)."""
    runs = [r for r in runs if r.status != "error"]
    panels = [
        (key, title)
        for key, title in (
            ("cost", "cost (bar) and relaxed cost (|)"),
            ("eta", "eta (rounding error)"),
            ("gap", "gap (cost - relaxed) / |cost|"),
        )
        if any(_finite(r.row.get(key)) for r in runs)
    ]
    if not panels:
        return ""
    fig, axes = new_figure(1, len(panels), height_in=0.42 * len(runs) + 1.4, sharey=True)
    y = np.arange(len(runs))[::-1]
    for ax, (key, title) in zip(axes[0], panels):
        values = np.array([float(r.row[key]) if _finite(r.row.get(key)) else np.nan for r in runs])
        ax.barh(y, np.nan_to_num(values), color=[r.color for r in runs], alpha=0.7, height=0.6)
        if key == "cost":
            relaxed = np.array(
                [float(r.row["relaxed_cost"]) if _finite(r.row.get("relaxed_cost")) else np.nan for r in runs]
            )
            ax.plot(relaxed, y, "|", color="k", ms=16, mew=2)
        span = np.nanmax(np.abs(values)) if np.isfinite(values).any() else 1.0
        for yk, v in zip(y, values):
            if np.isfinite(v):
                ax.annotate(
                    f"{v:.4g}", (max(v, 0.0), yk), xytext=(3, 0), textcoords="offset points", va="center", fontsize=8
                )
        ax.set_xlim(min(0.0, float(np.nanmin(values))) if np.isfinite(values).any() else 0.0, 1.25 * span or 1.0)
        ax.set_title(title)
        ax.grid(axis="y", visible=False)
    axes[0, 0].set_yticks(y, [r.legend for r in runs])
    fig.tight_layout()
    return to_svg(fig)
