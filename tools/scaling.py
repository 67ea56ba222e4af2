"""Step time of the MPC supervisor against the number of robots and the horizon.

``python -m tools.scaling --out docs/`` runs closed loops of ``nsb_crossing_<n>`` (n robots
crossing a field through static and moving obstacles, :mod:`formulations.library.nsb.extended`) for
n = 3, 10, 30, 100 at N = 60 intervals of 50 ms (T = 3 s, the paper's), and for N = 20, 60, 120
at n = 3 (same 50 ms intervals: T = 1, 3, 6 s), each with several ``sur`` configurations:

- ``default``: the default ``sur``: one NLP per robot (Remark 2), fatrop, shifted warm start
  with its states simulated from the measured state (``warm_start=auto``), NLP functions
  compiled to C (``jit=auto``: one library per robot shape, so at any fleet size), the robots'
  NLPs of a sample on all cores from 3 robots on (``workers=auto``);
- ``serial``: the same on one core (``sur[workers=1]``);
- ``interpreted``: the same on one core with CasADi's interpreter (``sur[jit=off,workers=1]``):
  the reference every other configuration's plan is compared with (``same_as_interpreted``);
- ``centralized``: one NLP for all robots (``sur[decompose=false,jit=off]``; by default only up
  to 10 robots: at 30 one step takes seconds);
- ``paper``: the paper-faithful baseline (``sur[preset=paper]``: one NLP, Ipopt defaults,
  unshifted warm start; by default up to 30 robots).

It writes ``fast_mpc_scaling.csv`` (one row per run: mean/max/p95 step ms, per robot, compile_s,
cost, switches, max_violation, status, same_as_interpreted), ``fast_mpc_scaling.md`` (the same as
a Markdown table) and the figure ``fast_mpc_scaling.svg`` / ``.png`` (mean step ms against robots
and against N, log-log, with a linear reference). Timings are wall-clock per sampling instant,
all robots together, as the benchmark's ``mean_step_ms``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import closed_loop, worst_status
from benchmark.tables import markdown_grid

CONFIGS = {
    "default": "sur",
    "serial": "sur[workers=1]",
    "interpreted": "sur[jit=off,workers=1]",
    "centralized": "sur[decompose=false,jit=off]",
    "paper": "sur[preset=paper]",
}
LIMITED = {"centralized": "centralized_up_to", "paper": "paper_up_to"}
"""Configurations run only up to a number of robots (they take seconds per step beyond it)."""
DT_S = 0.05
"""Interval length of every run (20 Hz, the paper's): the horizon grows with N."""


def crossing(n_robots: int, n_intervals: int, t_final_s: float):
    """The crossing scenario with n robots and N intervals of DT_S (the registered builder when the
    library has it, any n)."""
    overrides = {"n_intervals": n_intervals, "horizon_s": n_intervals * DT_S, "t_final_s": t_final_s}
    name = f"nsb_crossing_{n_robots}"
    if name in formulations.scenarios():
        return formulations.build(name, **overrides)
    from formulations.library.nsb.crossing import build_crossing

    return build_crossing(n_robots, scenario=name, **overrides)


def run_one(problem, spec: str) -> tuple[dict, np.ndarray]:
    """One closed loop of ``spec`` on ``problem``: the row of the scaling table, and the applied plan."""
    name, options = solvers.parse_spec(spec)
    start = time.perf_counter()
    compiled = solvers.create(name, **options).compile(problem)
    compile_s = time.perf_counter() - start
    traj = closed_loop(problem, compiled)
    row = metrics(problem, traj)
    n_robots = len(problem.agents) or problem.n_groups
    iterations = sum(step.get("nlp_iterations", 0) for step in traj.extra["steps"])
    return {
        "scenario": problem.scenario,
        "robots": n_robots,
        "N": problem.n_intervals,
        "solver": spec,
        "status": worst_status(traj.step_status),
        "mean_step_ms": row["mean_step_ms"],
        "max_step_ms": row["max_step_ms"],
        "p95_step_ms": float(np.percentile(traj.step_ms, 95)),
        "mean_step_ms_per_robot": row["mean_step_ms"] / n_robots,
        "iterations_per_robot_step": iterations / (n_robots * traj.n_steps),
        "compile_s": compile_s,
        "cost": row["cost"],
        "switches": row["switches"],
        "max_violation": row["max_violation"],
        "n_steps": row["n_steps"],
    }, np.asarray(traj.w)


def sweep(
    robots: list[int],
    horizons: list[int],
    configs: dict[str, str],
    t_final_s: float,
    horizon_robots: int = 3,
    centralized_up_to: int = 10,
    paper_up_to: int = 30,
    progress=print,
) -> pd.DataFrame:
    """All runs: robots at N = 60, then horizons at ``horizon_robots`` robots. ``centralized`` and
    ``paper`` run only up to their number of robots. ``same_as_interpreted``: the run applied the
    interpreted serial run's plan at every sample (NaN when that run is not in the sweep)."""
    limits = {"centralized_up_to": centralized_up_to, "paper_up_to": paper_up_to}
    cases = [(n, 60) for n in robots] + [
        (horizon_robots, n) for n in horizons if (horizon_robots, n) not in [(r, 60) for r in robots]
    ]
    rows = []
    for n_robots, n_intervals in cases:
        problem = crossing(n_robots, n_intervals, t_final_s)
        plans = {}
        for label, spec in configs.items():
            if label in LIMITED and n_robots > limits[LIMITED[label]]:
                continue
            result, plans[label] = run_one(problem, spec)
            rows.append({"config": label, **result})
            progress(
                f"{label:12s} robots={n_robots:3d} N={n_intervals:4d}: mean {result['mean_step_ms']:8.2f} ms, "
                f"max {result['max_step_ms']:8.2f} ms, cost {result['cost']:.4f}, switches {result['switches']}, "
                f"status {result['status']}"
            )
        reference = plans.get("interpreted")
        for row, label in zip(rows[len(rows) - len(plans) :], plans):
            row["same_as_interpreted"] = np.nan if reference is None else bool(np.array_equal(plans[label], reference))
    return pd.DataFrame(rows)


def growth_exponent(x: np.ndarray, y: np.ndarray) -> float:
    """Slope of log(y) against log(x) (least squares): 1 is linear growth."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def figure(frame: pd.DataFrame, path_stem: Path, horizon_robots: int = 3) -> list[Path]:
    """Mean step time against robots (N = 60) and against N (``horizon_robots`` robots), log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (key, fixed, label) in zip(
        axes,
        (
            ("robots", ("N", 60), "robots (N = 60)"),
            ("N", ("robots", horizon_robots), f"horizon N ({horizon_robots} robots)"),
        ),
    ):
        part = frame[frame[fixed[0]] == fixed[1]]
        for config, group in part.groupby("config", sort=False):
            group = group.sort_values(key)
            if len(group) < 2:
                continue
            slope = growth_exponent(group[key].to_numpy(float), group["mean_step_ms"].to_numpy(float))
            ax.loglog(group[key], group["mean_step_ms"], "o-", label=f"{config} (slope {slope:.2f})")
        xs = np.sort(part[key].unique()).astype(float)
        if len(xs) > 1 and len(part):
            ref = part[part[key] == xs[0]]["mean_step_ms"].min()
            ax.loglog(xs, ref * xs / xs[0], "k:", label="linear")
        ax.set_xticks(xs)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(label)
        ax.set_ylabel("mean step per sample [ms]")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle("sur on nsb_crossing_<n>: step time per sampling instant (all robots)")
    fig.tight_layout()
    paths = [path_stem.with_suffix(".svg"), path_stem.with_suffix(".png")]
    for path in paths:
        fig.savefig(path, dpi=120)
    plt.close(fig)
    return paths


def markdown(frame: pd.DataFrame) -> str:
    """The scaling table as Markdown (the columns a reader needs)."""
    cols = [
        "config",
        "robots",
        "N",
        "status",
        "mean_step_ms",
        "max_step_ms",
        "p95_step_ms",
        "mean_step_ms_per_robot",
        "iterations_per_robot_step",
        "compile_s",
        "cost",
        "switches",
        "max_violation",
        "same_as_interpreted",
    ]
    cells = ([f"{v:.4g}" if isinstance(v, float) else str(v) for v in row] for _, row in frame[cols].iterrows())
    return markdown_grid(cols, cells) + "\n"


def _ints(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.scaling", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results"), help="folder for the CSV, table and figure")
    parser.add_argument(
        "--robots", type=_ints, default=[3, 10, 30, 100], help="robot counts at N = 60 (default 3,10,30,100)"
    )
    parser.add_argument("--horizons", type=_ints, default=[20, 60, 120], help="N at 3 robots (default 20,60,120)")
    parser.add_argument("--t-final", type=float, default=6.0, help="closed-loop length in s (default 6)")
    parser.add_argument(
        "--configs", default=",".join(CONFIGS), help=f"comma-separated subset of {', '.join(CONFIGS)} (default all)"
    )
    parser.add_argument(
        "--centralized-up-to",
        type=int,
        default=10,
        help="run the centralized configuration only up to this many robots (default 10)",
    )
    parser.add_argument(
        "--paper-up-to",
        type=int,
        default=30,
        help="run the paper-faithful baseline only up to this many robots (default 30)",
    )
    args = parser.parse_args(argv)
    unknown = [c for c in args.configs.split(",") if c not in CONFIGS]
    if unknown:
        parser.error(f"--configs: unknown configuration {unknown[0]!r} (known: {', '.join(CONFIGS)})")
    if not args.t_final >= DT_S:
        parser.error(f"--t-final: must be at least one sample ({DT_S} s)")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"--out: cannot create {args.out}: {exc}")
    configs = {c: CONFIGS[c] for c in args.configs.split(",")}
    frame = sweep(
        args.robots,
        args.horizons,
        configs,
        args.t_final,
        centralized_up_to=args.centralized_up_to,
        paper_up_to=args.paper_up_to,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    stem = args.out / "fast_mpc_scaling"
    frame.to_csv(stem.with_suffix(".csv"), index=False)
    table = markdown(frame)
    stem.with_suffix(".md").write_text(table)
    figure(frame, stem)
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
