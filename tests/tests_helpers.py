"""Assertions shared by test modules."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np

from benchmark.checks.conformance import switch_problem
from formulations import ModeGroup, PathConstraint, Problem

TESTS = Path(__file__).parent


def assert_usage_error(proc: subprocess.CompletedProcess, words: list[str]) -> None:
    """Exit code 2, exactly one line on stderr naming ``words``, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("miocp-bench: error: ")
    assert "Traceback" not in proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


def tiny_symbols():
    """The symbols of tiny_kwargs' problem: x (2 states), w (2 modes), t."""
    return ca.SX.sym("x", 2), ca.SX.sym("w", 2), ca.SX.sym("t")


def tiny_kwargs(**changes) -> dict:
    """Problem keywords of a tiny valid problem, 2 states and one SOS1 group with modes a, b:
    x' = w_a * [1, 0] + w_b * [-1, x_0], stage cost x^T x. ``changes`` replace fields (``_symbols``:
    the symbols to write them with, from tiny_symbols)."""
    x, w, t = changes.pop("_symbols", None) or tiny_symbols()
    kwargs = dict(
        name="tiny",
        scenario="unit",
        x=x,
        w=w,
        t=t,
        mode_dynamics=[ca.vertcat(1.0, 0.0), ca.vertcat(-1.0, x[0])],
        mode_groups=[ModeGroup("g", ("a", "b"))],
        state_names=["x0", "x1"],
        x0=[0.0, 0.0],
        horizon_s=1.0,
        n_intervals=10,
        stage_cost=ca.dot(x, x),
    )
    kwargs.update(changes)
    return kwargs


def toy_problem(n_intervals: int = 6, hard_lower: float | None = None, **changes) -> Problem:
    """x' = w_up * 1 + w_down * (-1) + 0.5 (drift), cost (x - 0.3)^2 + 2 x_T^2: a convex relaxation.

    Mode fields do not depend on x, so the relaxed NLP is a convex QP and its value is a true
    lower bound on every binary plan, which tests can enumerate.
    """

    def costs(x):
        cons = [] if hard_lower is None else [PathConstraint("floor", x - hard_lower)]
        return dict(stage_cost=(x - 0.3) ** 2, terminal_cost=2 * x**2, path_constraints=cons)

    fields = dict(drift=ca.SX(0.5), horizon_s=1.2, n_intervals=n_intervals, t_final_s=1.2, x_lb=-5.0, x_ub=5.0)
    return switch_problem("toy", costs, **{**fields, **changes})


def given_trajectory(problem: Problem, mode: str, t_s, x, w, u, p_true, step_ms, stage_cost):
    """A Trajectory of states, modes and controls given by hand (``p_true`` at each sample time, the
    measured ``p`` the same on each interval), every step ok, no relaxed controls, eta or relaxed
    objective: what the metrics read, without a solver."""
    from benchmark.run.simulate import Trajectory

    n = len(w)
    return Trajectory(
        mode,
        np.asarray(t_s),
        np.asarray(x),
        np.asarray(w),
        np.full((n, problem.nw), np.nan),
        np.asarray(u),
        p_true[:-1],
        p_true,
        np.asarray(step_ms),
        ["ok"] * n,
        [""] * n,
        np.full(n, np.nan),
        np.full(n, np.nan),
        stage_cost=np.asarray(stage_cost),
    )


def folder_without(folder: Path, row: dict, column: str) -> None:
    """A results folder of one row as written before ``column`` existed: the row stored, then the
    column dropped from results.parquet and results.csv."""
    import pandas as pd

    from benchmark.store.storage import ResultsStore

    with ResultsStore(folder) as store:
        store.append(row)
    for name, read, write in (
        ("results.parquet", pd.read_parquet, lambda rows, path: rows.to_parquet(path, index=False)),
        ("results.csv", pd.read_csv, lambda rows, path: rows.to_csv(path, index=False)),
    ):
        write(read(folder / name).drop(columns=[column]), folder / name)


def fixed_settings(**given):
    """An NlpSettings with nothing measured at compile time (fatrop, the shifted warm start,
    interpreted NLP functions: what the tests of the MPC parts are written for), changed by ``given``."""
    from solvers.mpc.settings import NlpSettings

    return NlpSettings(**{"nlp": "fatrop", "warm_start": "shift", "jit": "off", **given})


QUICK_RUN_ARGS = [
    "--scenario",
    "egerstedt[n_intervals=10]",
    "--solver",
    "fixed",
    "--mode",
    "closed_loop",
    "--no-report",
    "--quiet",
]
"""`run` arguments of three short closed-loop runs (fixed: one per mode), each in its own worker process."""


def run_cli(*args: str, cwd: str | os.PathLike | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run the installed console script (the real entry point), capturing output."""
    exe = Path(sys.executable).with_name("miocp-bench")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "miocp_bench"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(TESTS), os.environ.get("PYTHONPATH")]))}
    return subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env)


def bench_info(problem: Problem, traj) -> dict:
    """What every pytest-benchmark entry stores in ``extra_info``: the run's quality, not only its speed."""
    from benchmark.run.metrics import metrics
    from benchmark.run.simulate import worst_status

    row = metrics(problem, traj)
    return {
        "cost": row["cost"],
        "switches": row["switches"],
        "max_violation": row["max_violation"],
        "status": worst_status(traj.step_status),
        "eta": row["eta"],
        "n_steps": row["n_steps"],
    }


DEFAULTS_TIMES: dict[str, dict[str, float]] = {}
"""test_bench_defaults: per benchmark group (scenario and mode), each configuration's time in ms
(one open-loop solve, or a closed loop's mean step), for the summary of the default's ratio."""


def defaults_summary(times: dict[str, dict[str, float]], default: str = "sur") -> list[str]:
    """Per group, the default's time over the fastest configuration's, and which one that is."""
    lines = []
    for group, by_config in sorted(times.items()):
        if default not in by_config:
            continue
        fastest = min(by_config, key=by_config.get)
        ratio = by_config[default] / by_config[fastest]
        lines.append(
            f"{group:42s} default {by_config[default]:9.2f} ms  fastest {fastest:26s} "
            f"{by_config[fastest]:9.2f} ms  ratio {ratio:5.2f}{'  > 1.5' if ratio > 1.5 else ''}"
        )
    return lines


def synthetic_folder(base: Path, target: Path, n_runs: int, seed: int = 0) -> Path:
    """A results folder of ``n_runs`` runs made from a real one: its rows repeated over new seeds
    (run ids new, costs jittered by 5 %), each with a copy of its trajectory; written as the store
    writes it (Parquet rows, trajectories; the CSV copy is written again on the next open)."""
    import shutil

    import pandas as pd

    from benchmark.store.storage import check_folder, write_parquet_atomic

    rows = check_folder(base)
    (target / "trajectories").mkdir(parents=True)
    for name in ("metadata.json", "plan.json"):
        if (base / name).exists():
            shutil.copy(base / name, target / name)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_runs):
        row = rows.iloc[k % len(rows)].copy()
        source = base / "trajectories" / f"{row['run_id']}.parquet"
        row["seed"] = k // len(rows)
        row["run_id"] = f"synthetic-{k:05d}"
        row["cost"] = float(row["cost"]) * (1 + 0.05 * rng.standard_normal())
        shutil.copy(source, target / "trajectories" / f"{row['run_id']}.parquet")
        out.append(row)
    write_parquet_atomic(target / "results.parquet", pd.DataFrame(out))
    check_folder(target)
    return target


def integrate_plan(rhs, x0, plan, dt_s: float) -> tuple[float, np.ndarray]:
    """A plan integrated by SciPy's solve_ivp (DOP853, rtol 1e-11), the Lagrange term as an extra
    state: ``rhs(x, *args) -> (xdot, lagrange)`` with ``args`` the plan's entry of each interval (its
    mode, and its controls where it has some). Returns the integral cost and the node states."""
    from scipy.integrate import solve_ivp

    def augmented(_t, z, *args):
        f, lagrange = rhs(z[:-1], *args)
        return [*f, lagrange]

    z = np.array([*x0, 0.0])
    nodes = [z[:-1].copy()]
    for k, args in enumerate(plan):
        z = solve_ivp(
            augmented, (k * dt_s, (k + 1) * dt_s), z, args=tuple(args), method="DOP853", rtol=1e-11, atol=1e-13
        ).y[:, -1]
        nodes.append(z[:-1].copy())
    return float(z[-1]), np.array(nodes)


def open_loop_json(out) -> list[str]:
    """The ``run`` arguments of an open-loop run into ``out`` that prints its rows as JSON lines, without a report."""
    return ["--mode", "open_loop", "--out", str(out), "--json", "--no-report"]
