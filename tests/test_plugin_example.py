"""The example plugin (examples/plugin_greedy), installed with pip as a separate distribution:
found through its entry point, and one benchmark row on it."""

from __future__ import annotations

from importlib.metadata import entry_points

import numpy as np

import formulations
import solvers
from benchmark.run.runner import Case, run_case


def test_greedy_is_discovered_through_its_entry_point_from_its_own_distribution():
    assert "greedy" in solvers.names()
    (ep,) = [ep for ep in entry_points(group=solvers.registry.GROUP) if ep.name == "greedy"]
    assert ep.value == "miocp_greedy:GreedySolver"
    assert ep.dist is not None and ep.dist.name == "miocp-bench-greedy"
    cls = solvers.get("greedy")
    assert cls.__module__.startswith("miocp_greedy") and cls.name == "greedy"
    loaded, errors = solvers.load_all()
    assert "greedy" in loaded and "greedy" not in errors


def test_one_closed_loop_benchmark_row_on_greedy_is_ok_with_finite_metrics():
    problem = formulations.build("nsb_static", t_final_s=2.0)
    row, frame = run_case(Case("nsb_static", "greedy"), problem)
    assert row["status"] == "ok", row["error"]
    assert row["error"] == "" and row["options"] == "{}"
    assert row["n_steps"] == 40  # 2 s at 20 Hz
    for key in ("cost", "max_violation", "integral_violation", "min_distance", "switches", "mean_step_ms", "compile_s"):
        assert np.isfinite(row[key]), (key, row[key])
    assert row["cost"] > 0 and row["min_distance"] > 0
    assert len(frame) == 41 and set(frame["step_status"].iloc[:-1]) == {"ok"}
