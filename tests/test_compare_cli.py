"""``miocp-bench compare`` end to end: a real results folder (three configurations on seeded random
switched-LQ instances), its profiles checked against a direct computation from the stored rows,
the regression check (a folder against itself: exit 0; against a copy with 5 % higher costs:
exit 1, naming every run), pytest-benchmark JSON files, and the folders it refuses."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark.store.storage import check_folder, write_parquet_atomic
from tests_helpers import run_cli

CONFIGS = ("cia", "bnb", "cia[method=milp]")
SEEDS = 3


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("compare") / "base"
    args = ["run", "--scenario", "switched_lq[n_intervals=8]", "--mode", "open_loop", "--repetitions", str(SEEDS)]
    for config in CONFIGS:
        args += ["--solver", config]
    done = run_cli(*args, "--out", str(out), "--no-report", "--quiet")
    assert done.returncode == 0, done.stderr
    return out


def _costlier_copy(folder: Path, target: Path, factor: float) -> Path:
    shutil.copytree(folder, target)
    rows = pd.read_parquet(target / "results.parquet")
    rows["cost"] = rows["cost"] * factor
    write_parquet_atomic(target / "results.parquet", rows)
    (target / "results.csv").unlink()  # a copy of the Parquet file: written again on the next open
    check_folder(target)  # still a valid results folder
    return target


def _direct_time_profile(rows: pd.DataFrame) -> dict[str, list[tuple[float, float]]]:
    """The time profile computed here from the stored rows, without benchmark.compare: per config the
    (tau, fraction) steps at tau = 1 and at each of its ratios."""
    labels = {"{}": "", '{"method": "milp"}': "[method=milp]"}
    rows = rows.assign(config=[s + labels[o] for s, o in zip(rows["solver"], rows["options"])])
    best = rows[rows["status"] == "ok"].groupby("seed")["solve_s"].min()
    out = {}
    for config, runs in rows.groupby("config"):
        ratios = sorted(
            (t / best[s] if status == "ok" else np.inf)
            for t, s, status in zip(runs["solve_s"], runs["seed"], runs["status"])
        )
        taus = sorted({1.0, *[r for r in ratios if np.isfinite(r)]})
        out[config] = [(tau, sum(r <= tau for r in ratios) / SEEDS) for tau in taus]
    return out


def test_profiles_and_summary_of_one_folder(folder, tmp_path):
    out = tmp_path / "cmp"
    done = run_cli("compare", str(folder), "--out", str(out), "--pair", "cia", "bnb")
    assert done.returncode == 0, done.stderr
    for name in ("profiles.csv", "summary.csv", "summary.md", "summary.tex", "seeds.csv", "paired.csv"):
        assert (out / name).stat().st_size > 0, name
    for metric in ("time", "cost"):
        for suffix in ("svg", "pdf"):
            assert (out / "figures" / f"profile_{metric}.{suffix}").stat().st_size > 1000
    profiles = pd.read_csv(out / "profiles.csv")
    rows = check_folder(folder)
    for config, steps in _direct_time_profile(rows).items():
        mine = profiles[(profiles["metric"] == "time") & (profiles["config"] == config)]
        np.testing.assert_allclose(mine[["tau", "fraction"]].to_numpy(), np.array(steps), rtol=1e-12)
    summary = pd.read_csv(out / "summary.csv").set_index("config")
    assert list(summary.index) == sorted(CONFIGS) + ["virtual best"]
    assert (summary.loc[list(CONFIGS), "instances"] == SEEDS).all()
    assert summary.loc["bnb", "wins"] == SEEDS  # exact on a convex relaxation: never beaten on cost
    # anytime: bnb and cia's branch-and-bound record their search, HiGHS's MILP does not
    assert (summary.loc[["bnb", "cia"], "first_incumbent_s"] <= summary.loc[["bnb", "cia"], "gap_1pct_s"]).all()
    assert np.isnan(summary.loc["cia[method=milp]", "first_incumbent_s"])
    assert "\\toprule" in (out / "summary.tex").read_text()
    meta = json.loads((out / "compare.json").read_text())
    assert meta["shift_s"] == 1.0 and meta["instances"] == SEEDS
    assert "sgm_solve_s" in done.stdout and "shift 1 s" in done.stdout


def test_a_folder_against_itself_passes_the_regression_check(folder, tmp_path):
    done = run_cli("compare", str(folder), str(folder), "--out", str(tmp_path / "c"), "--fail-on", "cost:+1%")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "regression:" not in done.stdout


def test_five_percent_higher_costs_fail_a_one_percent_threshold(folder, tmp_path):
    costlier = _costlier_copy(folder, tmp_path / "after", 1.05)
    done = run_cli("compare", str(folder), str(costlier), "--out", str(tmp_path / "c"), "--fail-on", "cost:+1%")
    assert done.returncode == 1, done.stdout + done.stderr
    lines = [line for line in done.stdout.splitlines() if line.startswith("regression:")]
    assert len(lines) == len(CONFIGS) * SEEDS  # every run, by name
    assert all("cost" in line and "+5 %" in line for line in lines)
    loose = run_cli("compare", str(folder), str(costlier), "--out", str(tmp_path / "d"), "--fail-on", "cost:+10%")
    assert loose.returncode == 0, loose.stdout
    assert (tmp_path / "d" / "regressions.txt").read_text() == ""


def test_pytest_benchmark_files(tmp_path):
    def document(mean_s: float) -> dict:
        stats = {"min": mean_s, "max": mean_s, "mean": mean_s, "median": mean_s, "stddev": 0.0}
        return {"benchmarks": [{"fullname": "tests/benchmarks/test_x.py::test_step", "stats": stats}]}

    before, after = tmp_path / "before.json", tmp_path / "after.json"
    before.write_text(json.dumps(document(1.0e-3)))
    after.write_text(json.dumps(document(1.3e-3)))
    assert run_cli("compare", str(before), str(before), "--fail-on", "mean:+20%").returncode == 0
    slower = run_cli("compare", str(before), str(after), "--fail-on", "mean:+20%")
    assert slower.returncode == 1 and "test_step" in slower.stdout


def test_anytime_medians_stay_with_their_folder(folder, tmp_path):
    """Two folders of one suite share run ids: each folder's traces must stay with its own configurations."""
    after = tmp_path / "after"
    shutil.copytree(folder, after)
    rows = check_folder(after)
    for run_id in rows.loc[rows["solver"] == "bnb", "run_id"]:
        path = after / "trajectories" / f"{run_id}.parquet"
        frame = pd.read_parquet(path)
        frame["solver_anytime"] = ["[[100.0, 1.0, 1.0]]"] + [""] * (len(frame) - 1)
        write_parquet_atomic(path, frame)
    done = run_cli("compare", str(folder), str(after), "--out", str(tmp_path / "c"))
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(tmp_path / "c" / "summary.csv").set_index("config")
    assert summary.loc["after:bnb", "first_incumbent_s"] == 100.0
    assert summary.loc["base:bnb", "first_incumbent_s"] < 10.0


def test_an_output_folder_inside_a_results_folder_is_refused(folder):
    done = run_cli("compare", str(folder), "--out", str(folder / "cmp"))
    assert done.returncode == 2 and "results folder" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (folder / "cmp").exists()
    assert not json.loads((folder / "metadata.json").read_text())["command"].startswith("miocp-bench compare")


@pytest.mark.parametrize("damage", ["not_a_folder", "truncated_parquet", "bad_threshold"])
def test_refusals_are_one_line(folder, tmp_path, damage):
    target = folder
    extra = []
    if damage == "not_a_folder":
        target = tmp_path / "empty"
        target.mkdir()
    elif damage == "truncated_parquet":
        target = tmp_path / "damaged"
        shutil.copytree(folder, target)
        data = (target / "results.parquet").read_bytes()
        (target / "results.parquet").write_bytes(data[: len(data) // 2])
    else:
        extra = ["--fail-on", "cost:more"]
    done = run_cli("compare", str(target), "--out", str(tmp_path / "c"), *extra)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "Traceback" not in done.stderr


def test_the_report_opens_with_the_comparison_and_the_searches_over_time(folder, tmp_path):
    import reports

    page = reports.render(folder, tmp_path / "report.html")
    html = page.read_text(encoding="utf-8")
    overview = html[html.index('id="overview"') : html.index('id="section-1"')]
    assert "first_<wbr>incumbent_<wbr>s" in overview and "Anytime behaviour: gap over time" in overview
    assert overview.count("<svg") == 3  # two profiles and the gap over time
    assert (tmp_path / "figures" / "overview-anytime-gap.svg").stat().st_size > 1000
    table = pd.read_csv(tmp_path / "tables" / "overview.csv").set_index("config")
    assert table.loc["bnb", "first_incumbent_s"] <= table.loc["bnb", "gap_1pct_s"]


def test_a_pair_label_is_read_as_the_solver_stores_its_options():
    """``--pair sur 'bnb[time_limit_s=5]'`` names the stored ``bnb[time_limit_s=5.0]`` (a float
    option), with a folder's prefix too; a label no solver explains is left for paired_test to refuse."""
    from benchmark.analysis.folders import _as_stored

    present = {"sur", "bnb[time_limit_s=5.0]", "before:bnb[time_limit_s=5.0]", "after:sur"}
    assert _as_stored("bnb[time_limit_s=5]", present, []) == "bnb[time_limit_s=5.0]"
    assert _as_stored("before:bnb[time_limit_s=5]", present, ["before", "after"]) == "before:bnb[time_limit_s=5.0]"
    assert _as_stored("sur", present, []) == "sur"
    assert _as_stored("no_such_solver[x=1]", present, []) == "no_such_solver[x=1]"
    assert _as_stored("bnb[no_such_option=1]", present, []) == "bnb[no_such_option=1]"
    twin = {"1:results:bnb[time_limit_s=5.0]"}  # two folders named results are labelled 1:results, 2:results
    assert _as_stored("1:results:bnb[time_limit_s=5]", twin, ["1:results", "2:results"]) == next(iter(twin))
