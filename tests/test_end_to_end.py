"""The paper's claims, from the real CLI at the paper's parameters (Chen et al. 2020, Sec. IV.C).

- static obstacles: the MPC (``sur`` in closed loop) uses fewer switchings than the logic
  supervisor and keeps the safe distance (we allow 0.05 m);
- moving obstacle: the MPC violates the safe distance only slightly, around t = 5.2 s, and
  less than the logic supervisor, which switches more.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from benchmark.store.storage import RESULT_COLUMNS, load_results

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("scenario", ["nsb_static", "nsb_dynamic"])
def test_mpc_switches_less_and_violates_less_than_logic(paper_run, scenario):
    sur, logic = paper_run["rows"][(scenario, "sur")], paper_run["rows"][(scenario, "logic")]
    assert sur["status"] == logic["status"] == "ok"
    assert sur["switches"] < logic["switches"]
    assert sur["max_violation"] < logic["max_violation"]
    assert sur["cost"] < logic["cost"]
    assert sur["n_steps"] == logic["n_steps"] == 240  # 12 s at 20 Hz


def test_static_mpc_keeps_the_safe_distance_with_two_switchings_per_robot(paper_run):
    sur = paper_run["rows"][("nsb_static", "sur")]
    assert sur["max_violation"] <= 0.05
    assert json.loads(sur["switches_per_agent"]) == [2, 2, 2]  # B -> A -> B for each robot, as in Fig. 7


def test_dynamic_mpc_violation_is_slight_and_near_5_2_s(paper_run):
    sur = paper_run["rows"][("nsb_dynamic", "sur")]
    assert 0 < sur["max_violation"] <= 0.1
    traj = pd.read_parquet(paper_run["out"] / "trajectories" / f"{sur['run_id']}.parquet")
    worst = traj["t_s"].iloc[int(np.nanargmin(traj["distance_1"]))]
    assert 4.9 <= worst <= 5.5


def test_results_files_follow_the_contract(paper_run):
    out = paper_run["out"]
    for name in ("results.csv", "results.parquet", "results.md", "report.html"):
        assert (out / name).stat().st_size > 0
    rows = load_results(out)
    assert list(rows.columns[: len(RESULT_COLUMNS)]) == RESULT_COLUMNS
    assert len(rows) == 4 and set(rows["solver"]) == {"sur", "logic"}
    assert set(rows["mode"]) == {"closed_loop"}
    csv = pd.read_csv(out / "results.csv")
    assert list(csv.columns[: len(RESULT_COLUMNS)]) == RESULT_COLUMNS
    for row in paper_run["list"]:
        traj = pd.read_parquet(out / "trajectories" / f"{row['run_id']}.parquet")
        assert len(traj) == row["n_steps"] + 1
        assert {"t_s", "robot1_x_m", "mode_robot1", "step_ms", "distance_1"} <= set(traj.columns)
        # the step times in the trajectory are the ones the row summarises
        assert traj["step_ms"].mean() == pytest.approx(row["mean_step_ms"], rel=1e-9)


def test_report_is_self_contained(paper_run):
    html = (paper_run["out"] / "report.html").read_text()
    assert html.count("<svg") >= 2  # one figure per scenario
    # nothing to fetch: no external resource reference (XML namespace URIs are names, not requests)
    for pattern in ('src="http', "src='http", 'href="http', "href='http", "url(http", "@import", "<link"):
        assert pattern not in html, pattern
    assert "<script" not in html
