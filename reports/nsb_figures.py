"""The paper's figures for NSB runs (Chen et al. 2020, Sec. IV.C), for any number of robots,
modes and obstacles.

- paths: robot trajectories with the references, obstacles and safe-distance circles (Figs. 4, 8),
- distance to the nearest obstacle over time with the safe distance (Figs. 5, 9),
- tracking error ||rho_d(t) - p(t)|| over time (Figs. 6, 10),
- active composite task over time (Figs. 7, 11),
- snapshots of the robot that meets a moving obstacle, at a few times (Fig. 12).

Every function takes the runs to compare (a solver and the logic baseline, usually) and returns
an inline SVG, or "" when the trajectories lack what the figure needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from .runs import Run, mode_groups, per_robot, positions, robots
from .scenario import ObstacleInfo, ScenarioInfo
from .svg import FIGURE_WIDTH_IN, changes, decimate, discard, label, new_figure, styled, to_svg

MAX_ROBOT_PANELS = 6
"""Per-robot figures show at most this many robots (the ones that come closest to an obstacle)."""
MAX_LEGEND_ROBOTS = 10
"""Beyond this many robots the path legend names no robot (one colour each)."""
N_SNAPSHOTS = 6
"""Snapshots of a moving-obstacle encounter, evenly spaced over it (Fig. 12 has six)."""
LINESTYLES = ("-", "--", ":", "-.")
ENCOUNTER_PAD_S = 0.75
"""Per-robot time axes are zoomed to the obstacle encounter, plus this much on either side."""


def _with_frames(runs: list[Run]) -> list[Run]:
    return [r for r in runs if r.frame is not None and robots(r.trajectory)]


def _xy(point: np.ndarray) -> tuple[float, float]:
    """A point (x, y) as matplotlib's patches take it."""
    return float(point[0]), float(point[1])


def _robot_color(i: int) -> str:
    return f"C{i % 10}"


def _distance(run: Run, index: int, names: list[str], info: ScenarioInfo) -> np.ndarray | None:
    """Distance of robot ``index`` to its nearest obstacle at each sample (m): the stored
    ``distance`` output, else computed from the scenario's obstacles."""
    frame = run.trajectory
    values = per_robot(frame, "distance", index, len(names))
    if values is None and info.obstacles:
        p, t = positions(frame, names[index]), frame["t_s"].to_numpy(float)
        values = np.min([np.linalg.norm(p - o.at(t), axis=1) for o in info.obstacles], axis=0)
    if values is None:
        return None
    return np.where(np.isfinite(values), values, np.nan)


def _tracking_error(run: Run, index: int, names: list[str], info: ScenarioInfo) -> np.ndarray | None:
    """||rho_d(t) - p(t)|| of robot ``index`` (m): the stored output, else from the references."""
    frame = run.trajectory
    values = per_robot(frame, "tracking_error", index, len(names))
    if values is None and info.reference is not None:
        t = frame["t_s"].to_numpy(float)
        try:
            reference = info.reference(t)[index]
        except (IndexError, TypeError, ValueError):
            return None
        values = np.linalg.norm(reference - positions(frame, names[index]), axis=1)
    return values


def shown_robots(runs: list[Run], info: ScenarioInfo, limit: int = MAX_ROBOT_PANELS) -> tuple[list[int], int]:
    """Indices of the robots the per-robot figures show, and how many robots there are: all of
    them up to ``limit``, else the ``limit`` that come closest to an obstacle in any run."""
    runs = _with_frames(runs)
    if not runs:
        return [], 0
    names = robots(runs[0].trajectory)
    if len(names) <= limit:
        return list(range(len(names))), len(names)
    closest = []
    for i in range(len(names)):
        d = [_distance(r, i, names, info) for r in runs]
        finite = [np.nanmin(x) for x in d if x is not None and np.isfinite(x).any()]
        closest.append(min(finite) if finite else math.inf)
    return sorted(np.argsort(closest, kind="stable")[:limit].tolist()), len(names)


def near_radius_m(info: ScenarioInfo) -> float:
    """How near an obstacle a robot counts as meeting it: the sensing radius, at least 3 d."""
    d = info.safe_distance_m or 1.0
    return max(3.0 * d, info.sensing_radius_m or 0.0)


def time_window(runs: list[Run], index: int, info: ScenarioInfo) -> tuple[float, float] | None:
    """The span in which robot ``index`` is within ``near_radius_m`` of an obstacle in any run,
    padded by ENCOUNTER_PAD_S; None when it never is or the span covers most of the run (then the
    whole run is shown)."""
    spans, t_min, t_max = [], math.inf, -math.inf
    for run in _with_frames(runs):
        names = robots(run.trajectory)
        if index >= len(names):
            continue
        t = run.trajectory["t_s"].to_numpy(float)
        t_min, t_max = min(t_min, t[0]), max(t_max, t[-1])
        d = _distance(run, index, names, info)
        if d is not None and (d <= near_radius_m(info)).any():
            near = t[d <= near_radius_m(info)]
            spans.append((near.min(), near.max()))
    if not spans:
        return None
    low = max(t_min, min(a for a, _ in spans) - ENCOUNTER_PAD_S)
    high = min(t_max, max(b for _, b in spans) + ENCOUNTER_PAD_S)
    if high - low > 0.6 * (t_max - t_min):
        return None
    return low, high


def _grid(n: int, n_cols: int = 3) -> tuple[int, int]:
    cols = min(n_cols, n)
    return math.ceil(n / cols), cols


def _closest_approach(obstacle: ObstacleInfo, run: Run) -> tuple[float, np.ndarray, np.ndarray]:
    """When and where a moving obstacle comes closest to any robot of the run, and where that robot is."""
    t = run.trajectory["t_s"].to_numpy(float)
    trace = obstacle.at(t)
    paths = [positions(run.trajectory, n) for n in robots(run.trajectory)]
    dist = np.array([np.linalg.norm(p - trace, axis=1) for p in paths])
    r, k = np.unravel_index(int(np.nanargmin(dist)), dist.shape)
    return float(t[k]), trace[k], paths[r][k]


def _draw_obstacles(ax, info: ScenarioInfo, t: np.ndarray, run: Run) -> None:
    """Static obstacles with their safe-distance circles; moving ones as their path over the run,
    with the circle where a robot came closest."""
    d = info.safe_distance_m
    for obstacle in info.obstacles:
        if obstacle.moving:
            trace = obstacle.at(t)
            ax.plot(trace[:, 0], trace[:, 1], ":", color="k", lw=1.2)
            t_close, centre, robot = _closest_approach(obstacle, run)
            away = centre - robot  # the label goes beyond the circle, on the side away from the robot's path
            away = away / np.linalg.norm(away) if np.linalg.norm(away) > 1e-9 else np.array([1.0, 0.0])
            ax.annotate(
                f"t = {t_close:.2f} s",
                centre + away * ((d or 0.0) + 0.15),
                ha="left" if away[0] >= 0 else "right",
                va="bottom" if away[1] >= 0 else "top",
                fontsize=8,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
            )
        else:
            centre = np.asarray(obstacle.position_m, float)
        ax.plot(*centre, "o", color="k", ms=5)
        if d is not None:
            ax.add_patch(Circle(_xy(centre), d, fill=False, ls="--", lw=1.0, color="k"))


@styled
def paths_figure(runs: list[Run], info: ScenarioInfo) -> str:
    """Robot paths of each run in its own panel, side by side, same axes (Figs. 4 and 8)."""
    runs = _with_frames(runs)
    if not runs:
        return ""
    n_cols = min(len(runs), 3)
    n_rows = math.ceil(len(runs) / n_cols)
    names = robots(runs[0].trajectory)
    many = len(names) > MAX_LEGEND_ROBOTS
    extent = [positions(r.trajectory, n) for r in runs for n in robots(r.trajectory)]
    extent += [np.asarray([o.position_m]) for o in info.obstacles if not o.moving]
    extent += [_closest_approach(o, r)[1][None, :] for o in info.obstacles if o.moving for r in runs]
    x_lim, y_lim = _limits(np.vstack(extent), info.safe_distance_m or 0.0)
    aspect = (y_lim[1] - y_lim[0]) / (x_lim[1] - x_lim[0])
    panel_in = (FIGURE_WIDTH_IN - 0.8) / n_cols
    fig, axes = new_figure(n_rows, n_cols, height_in=(panel_in * aspect + 0.5) * n_rows + 0.9, sharex=True, sharey=True)
    for ax, run in zip(axes.flat, runs):
        frame = run.trajectory
        t = frame["t_s"].to_numpy(float)
        run_names = robots(frame)
        reference = None
        if info.reference is not None:
            try:
                reference = info.reference(t)
            except (TypeError, ValueError):
                reference = None
        for i, robot in enumerate(run_names):
            p = positions(frame, robot)
            keep = np.union1d(decimate(p[:, 0]), decimate(p[:, 1]))
            ax.plot(p[keep, 0], p[keep, 1], "-", color=_robot_color(i), lw=1.4)
            ax.plot(*p[0], "o", color=_robot_color(i), ms=4, mfc="white")
            if reference is not None and i < len(reference):
                ax.plot(reference[i][:, 0], reference[i][:, 1], "--", color="0.55", lw=0.9)
        if info.obstacles:
            _draw_obstacles(ax, info, t, run)
        else:
            _draw_measured_obstacles(ax, frame)
        switches = run.row.get("switches")
        if isinstance(switches, (int, float, np.number)) and np.isfinite(switches):
            ax.set_title(label(f"{run.name}: {int(switches)} switches"))
        else:
            ax.set_title(run.legend)
        ax.set_aspect("equal", adjustable="box")
    for ax in axes.flat[len(runs) :]:
        ax.set_visible(False)
    axes[0, 0].set_xlim(*x_lim)
    axes[0, 0].set_ylim(*y_lim)
    for ax in axes[-1]:
        ax.set_xlabel("x (m)")
    for ax in axes[:, 0]:
        ax.set_ylabel("y (m)")
    handles = [] if many else [Line2D([], [], color=_robot_color(i), label=label(n)) for i, n in enumerate(names)]
    if many:
        handles.append(Line2D([], [], color="C0", label=f"{len(names)} robots, one colour each"))
    handles.append(Line2D([], [], marker="o", color="0.3", mfc="white", ls="", label="start"))
    if info.reference is not None:
        handles.append(Line2D([], [], ls="--", color="0.55", label="reference"))
    if info.obstacles:
        handles.append(Line2D([], [], marker="o", color="k", ls="", label="obstacle"))
        if info.safe_distance_m is not None:
            handles.append(
                Line2D([], [], ls="--", color="k", lw=1.0, label=f"safe distance d = {info.safe_distance_m:g} m")
            )
        if any(o.moving for o in info.obstacles):
            handles.append(Line2D([], [], ls=":", color="k", label="moving obstacle path (circle: closest approach)"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 5), bbox_to_anchor=(0.5, 0.0), frameon=False)
    legend_in = 0.35 * math.ceil(len(handles) / 5) + 0.15
    fig.tight_layout(rect=(0, legend_in / fig.get_figheight(), 1, 1))
    return to_svg(fig)


def _limits(
    points: np.ndarray, pad_m: float, aspect_range: tuple[float, float] = (0.35, 1.2)
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Axis limits around ``points`` (plus ``pad_m`` and 5 %) whose height / width lies in
    ``aspect_range``: with an equal aspect the panel takes the shape of the scene, neither a
    thin strip nor a tower."""
    low, high = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    half = 0.5 * (high - low) * 1.05 + pad_m + 0.1
    lo_aspect, hi_aspect = aspect_range
    half[1] = max(half[1], lo_aspect * half[0])  # not a thin strip: more height
    half[0] = max(half[0], half[1] / hi_aspect)  # not a tower: more width
    centre = 0.5 * (low + high)
    return (centre[0] - half[0], centre[0] + half[0]), (centre[1] - half[1], centre[1] + half[1])


def _draw_measured_obstacles(ax, frame) -> None:
    """Without obstacle metadata: the sensed obstacle positions (``measured_*obstacle_x_m``)."""
    for column in [c for c in frame.columns if c.startswith("measured_") and c.endswith("obstacle_x_m")]:
        seen = column.replace("_x_m", "_seen")
        y = column.replace("_x_m", "_y_m")
        if y not in frame:
            continue
        mask = frame[seen].to_numpy(float) > 0.5 if seen in frame else np.ones(len(frame), bool)
        ax.plot(frame[column].to_numpy(float)[mask], frame[y].to_numpy(float)[mask], ".", color="k", ms=2)


@dataclass(frozen=True)
class Series:
    """A per-robot time series of the NSB figures: the output's name and its axis label."""

    name: str
    ylabel: str


DISTANCE = Series("distance", "distance to nearest obstacle (m)")
TRACKING = Series("tracking_error", "tracking error (m)")


def _run_styles(runs: list[Run]) -> list[str]:
    return [LINESTYLES[k % len(LINESTYLES)] for k in range(len(runs))]


@styled
def per_robot_figure(runs: list[Run], info: ScenarioInfo, series: Series) -> str:
    """One panel per robot, one line per run: distance to obstacles (with the safe distance) or
    tracking error over time (Figs. 5/9 and 6/10)."""
    runs = _with_frames(runs)
    shown, n_robots = shown_robots(runs, info)
    if not shown:
        return ""
    getter = _distance if series is DISTANCE else _tracking_error
    n_rows, n_cols = _grid(len(shown))
    fig, axes = new_figure(n_rows, n_cols, height_in=2.9 * n_rows + 0.5, sharey=True)
    names = robots(runs[0].trajectory)
    drawn = False
    top = 0.0
    for ax, index in zip(axes.flat, shown):
        window = time_window(runs, index, info)
        if window is not None:
            ax.set_xlim(*window)
        for run, style in zip(runs, _run_styles(runs)):
            values = getter(run, index, robots(run.trajectory), info) if index < len(robots(run.trajectory)) else None
            if values is None or not np.isfinite(values).any():
                continue
            t = run.trajectory["t_s"].to_numpy(float)
            keep = decimate(values)
            ax.plot(t[keep], values[keep], style, color=run.color, label=run.legend)
            inside = (t >= window[0]) & (t <= window[1]) if window is not None else np.ones(len(t), bool)
            if np.isfinite(values[inside]).any():
                top = max(top, float(np.nanmax(values[inside])))
            drawn = True
        if series is DISTANCE and info.safe_distance_m is not None:
            ax.axhline(info.safe_distance_m, color="k", lw=0.9, ls="--")
        ax.set_title(label(names[index]))
    if not drawn:
        discard(fig)
        return ""
    for ax in axes.flat[len(shown) :]:
        ax.set_visible(False)
    if series is DISTANCE and info.safe_distance_m is not None:
        d = info.safe_distance_m
        axes[0, 0].set_ylim(0, min(max(top * 1.05, 2 * d), 5 * d))
    else:
        axes[0, 0].set_ylim(bottom=0)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel(series.ylabel)
    handles = [Line2D([], [], ls=s, color=r.color, label=r.legend) for r, s in zip(runs, _run_styles(runs))]
    if series is DISTANCE and info.safe_distance_m is not None:
        handles.append(
            Line2D([], [], ls="--", color="k", lw=0.9, label=f"safe distance d = {info.safe_distance_m:g} m")
        )
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 4), frameon=False)
    fig.tight_layout(rect=(0, 0.1 if n_rows == 1 else 0.06, 1, 1))
    if n_robots > len(shown):
        fig.suptitle(f"{len(shown)} of {n_robots} robots: those closest to an obstacle", y=1.02)
    return to_svg(fig)


@styled
def modes_figure(runs: list[Run], info: ScenarioInfo) -> str:
    """Active composite task of each robot over time, one line per run (Figs. 7 and 11)."""
    runs = _with_frames(runs)
    shown, n_robots = shown_robots(runs, info)
    if not shown:
        return ""
    groups = mode_groups(runs[0].trajectory)
    by_name = {g.name: g for g in groups}
    names = robots(runs[0].trajectory)
    panel_robots: list[int | None]  # the robot index of each panel (None: a group, not a robot)
    if groups and all(g.name in names for g in groups):  # one group per robot (the paper's, per agent)
        found = [(i, names[i], by_name[names[i]]) for i in shown if names[i] in by_name]
        panel_robots = [i for i, _, _ in found]
        panels = [(n, g) for _, n, g in found]
    else:  # groups that are not robots (a centralised team): one panel per group, whole run
        panels = [(g.name, g) for g in groups[:MAX_ROBOT_PANELS]]
        panel_robots, n_robots = [None] * len(panels), len(panels)
    if not panels:
        return ""
    n_rows, n_cols = _grid(len(panels))
    n_modes = max(len(g.modes) for _, g in panels)
    fig, axes = new_figure(n_rows, n_cols, height_in=(0.45 * n_modes + 1.6) * n_rows + 0.5)
    offsets = np.linspace(-0.12, 0.12, len(runs)) if len(runs) > 1 else np.zeros(1)
    for ax, (robot, group), index in zip(axes.flat, panels, panel_robots):
        window = time_window(runs, index, info) if index is not None else None
        if window is not None:
            ax.set_xlim(*window)
        for run, style, offset in zip(runs, _run_styles(runs), offsets):
            if group.active not in run.trajectory:
                continue
            t = run.trajectory["t_s"].to_numpy(float)
            active = run.trajectory[group.active].to_numpy(float)
            active = np.where(np.isfinite(active), active, np.roll(active, 1))  # the last row holds no mode
            keep = changes(active)
            ax.step(t[keep], active[keep] + offset, style, where="post", color=run.color, label=run.legend)
        ax.set_yticks(range(len(group.modes)), [label(m) for m in group.modes])
        ax.set_ylim(-0.5, len(group.modes) - 0.5)
        ax.set_title(label(robot))
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel("composite task")
    handles = [Line2D([], [], ls=s, color=r.color, label=r.legend) for r, s in zip(runs, _run_styles(runs))]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 4), frameon=False)
    fig.tight_layout(rect=(0, 0.12 if n_rows == 1 else 0.06, 1, 1))
    if n_robots > len(panels):
        fig.suptitle(f"{len(panels)} of {n_robots} robots: those closest to an obstacle", y=1.02)
    return to_svg(fig)


@dataclass(frozen=True)
class Encounter:
    """A robot meeting a moving obstacle: the time window it is within the sensing radius."""

    obstacle: ObstacleInfo
    robot: int
    t_start_s: float
    t_end_s: float


def encounters(runs: list[Run], info: ScenarioInfo, limit: int = 2) -> list[Encounter]:
    """Per moving obstacle (at most ``limit``), the robot that first comes within the sensing
    radius of it in any run, and the window from then until the last run leaves that radius."""
    runs = _with_frames(runs)
    radius = info.sensing_radius_m or 1.5 * (info.safe_distance_m or 1.0)
    out = []
    for obstacle in [o for o in info.obstacles if o.moving][:limit]:
        best: tuple[float, int] | None = None
        for run in runs:
            t = run.trajectory["t_s"].to_numpy(float)
            for i, robot in enumerate(robots(run.trajectory)):
                inside = np.linalg.norm(positions(run.trajectory, robot) - obstacle.at(t), axis=1) <= radius
                if inside.any() and (best is None or t[inside.argmax()] < best[0]):
                    best = (float(t[inside.argmax()]), i)
        if best is None:
            continue
        t_start, robot_index = best
        t_end = t_start
        for run in runs:
            t = run.trajectory["t_s"].to_numpy(float)
            names = robots(run.trajectory)
            if robot_index >= len(names):
                continue
            inside = np.linalg.norm(positions(run.trajectory, names[robot_index]) - obstacle.at(t), axis=1) <= radius
            after = (t >= t_start) & inside
            if after.any():
                k = int(np.flatnonzero(after)[0])
                while k + 1 < len(t) and inside[k + 1]:
                    k += 1
                t_end = max(t_end, float(t[k]))
        out.append(Encounter(obstacle, robot_index, t_start, max(t_end, t_start + 0.5)))
    return out


def _mode_at(run: Run, robot: str, index: int, k: int) -> str:
    groups = mode_groups(run.trajectory)
    group = next((g for g in groups if g.name == robot), groups[index] if index < len(groups) else None)
    if group is None or group.active not in run.trajectory:
        return ""
    value = run.trajectory[group.active].to_numpy(float)[min(k, len(run.trajectory) - 2)]
    return group.modes[int(value)] if np.isfinite(value) and 0 <= int(value) < len(group.modes) else ""


@styled
def snapshots_figure(runs: list[Run], info: ScenarioInfo, encounter: Encounter) -> str:
    """The encounter at N_SNAPSHOTS times (Fig. 12): each run's path so far and position, the
    obstacle with its safe-distance circle, and each run's distance and active composite task."""
    runs = [r for r in _with_frames(runs) if encounter.robot < len(robots(r.trajectory))]
    if not runs:
        return ""
    t_grid = runs[0].trajectory["t_s"].to_numpy(float)
    wanted = np.linspace(encounter.t_start_s, encounter.t_end_s, N_SNAPSHOTS)
    times = sorted({float(t_grid[int(np.argmin(abs(t_grid - w)))]) for w in wanted})
    lead_in_s = 1.0
    box = []
    for run in runs:
        t = run.trajectory["t_s"].to_numpy(float)
        mask = (t >= encounter.t_start_s - lead_in_s) & (t <= encounter.t_end_s)
        box.append(positions(run.trajectory, robots(run.trajectory)[encounter.robot])[mask])
    box.append(encounter.obstacle.at(np.asarray(times)))
    points = np.vstack(box)
    d = info.safe_distance_m or 0.0
    low, high = points.min(axis=0) - d - 0.2, points.max(axis=0) + d + 0.2
    n_rows, n_cols = _grid(len(times))
    aspect = (high[1] - low[1]) / max(high[0] - low[0], 1e-9)
    panel_w = (FIGURE_WIDTH_IN - 0.8) / n_cols
    fig, axes = new_figure(
        n_rows,
        n_cols,
        height_in=n_rows * (min(panel_w * aspect, 6.0) + 0.6) + 1.0,
        sharex=True,
        sharey=True,
        layout="compressed",  # equal-aspect panels packed together: no empty band under the title
    )
    robot_name = robots(runs[0].trajectory)[encounter.robot]
    for ax, t_now in zip(axes.flat, times):
        centre = encounter.obstacle.at(t_now)
        trace = encounter.obstacle.at(np.linspace(encounter.t_start_s - lead_in_s, t_now, 50))
        ax.plot(trace[:, 0], trace[:, 1], ":", color="0.4", lw=1.0)
        ax.plot(*centre, "o", color="k", ms=6)
        if d:
            ax.add_patch(Circle(_xy(centre), d, fill=False, ls="--", lw=1.0, color="k"))
        lines = []
        for run, style in zip(runs, _run_styles(runs)):
            t = run.trajectory["t_s"].to_numpy(float)
            k = int(np.argmin(abs(t - t_now)))
            p = positions(run.trajectory, robots(run.trajectory)[encounter.robot])
            start = int(np.searchsorted(t, encounter.t_start_s - lead_in_s))
            ax.plot(p[start : k + 1, 0], p[start : k + 1, 1], style, color=run.color)
            order = runs.index(run)  # each later dot smaller and on top: coinciding runs stay visible
            ax.plot(*p[k], "o", color=run.color, ms=max(8 - 2.5 * order, 3), zorder=3 + order)
            distance = float(np.linalg.norm(p[k] - centre))
            mode = _mode_at(run, robot_name, encounter.robot, k)
            lines.append(label(f"{run.name}: {distance:.2f} m" + (f", {mode}" if mode else "")))
        ax.text(
            0.02,
            0.02,
            "\n".join(lines),
            transform=ax.transAxes,
            fontsize=8,
            va="bottom",
            bbox={"boxstyle": "round", "fc": "white", "ec": "0.7", "alpha": 0.9},
        )
        ax.set_title(f"t = {t_now:.2f} s")
        ax.set_aspect("equal", adjustable="box")
    for ax in axes.flat[len(times) :]:
        ax.set_visible(False)
    axes[0, 0].set_xlim(low[0], high[0])
    axes[0, 0].set_ylim(low[1], high[1])
    for ax in axes[-1]:
        ax.set_xlabel("x (m)")
    for ax in axes[:, 0]:
        ax.set_ylabel("y (m)")
    handles = [Line2D([], [], ls=s, marker="o", color=r.color, label=r.legend) for r, s in zip(runs, _run_styles(runs))]
    handles += [Line2D([], [], marker="o", color="k", ls="", label="moving obstacle (dotted: its path)")]
    if d:
        handles.append(Line2D([], [], ls="--", color="k", lw=1.0, label=f"safe distance d = {d:g} m"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), frameon=False)
    fig.suptitle(label(f"{robot_name} and the moving obstacle; box: distance and active composite task"))
    return to_svg(fig)
