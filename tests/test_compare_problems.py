"""``compare`` when one name ran two problems, end to end: two real results folders of the same
two scenarios, one of which (``weighted_small_problem``) was built with another stage-cost
weight for the second folder. The changed scenario gets one line, its runs stay out of the
regression check (unless ``--allow-problem-change``) and out of a paired test across the folders;
a real regression on the unchanged scenario still fails; folders without fingerprints compare as
before, with a note."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from benchmark.store.storage import check_folder, load_results, write_parquet_atomic
from benchmark.tables import scenario_labels
from plugins_for_tests import COST_WEIGHT_ENV
from tests_helpers import run_cli

CHANGED = "plugins_for_tests:weighted_small_problem"
SAME = "switched_lq[n_intervals=4]"
SOLVERS = ("sur", "cia")


def _run(out: Path, weight: str) -> Path:
    before = os.environ.get(COST_WEIGHT_ENV)
    os.environ[COST_WEIGHT_ENV] = weight  # run_cli's processes inherit it
    try:
        args = ["run", "--scenario", CHANGED, "--scenario", SAME, "--mode", "open_loop"]
        for solver in SOLVERS:
            args += ["--solver", solver]
        done = run_cli(*args, "--out", str(out), "--no-report", "--quiet")
    finally:
        if before is None:
            os.environ.pop(COST_WEIGHT_ENV, None)
        else:
            os.environ[COST_WEIGHT_ENV] = before
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("problems")
    return _run(root / "A", "3.0"), _run(root / "B", "4.5")  # not 2: CasADi writes 2 * y as twice(y)


def _edited_copy(folder: Path, target: Path, edit) -> Path:
    shutil.copytree(folder, target)
    rows = pd.read_parquet(target / "results.parquet")
    write_parquet_atomic(target / "results.parquet", edit(rows))
    (target / "results.csv").unlink()  # a copy of the Parquet file: written again on the next open
    check_folder(target)
    return target


def _lines(done, prefix: str) -> list[str]:
    return [line for line in done.stdout.splitlines() if line.startswith(prefix)]


def _by_scenario(folder: Path, column: str) -> pd.Series:
    rows = check_folder(folder)
    return rows.assign(label=scenario_labels(rows)).set_index(["label", "solver"])[column]


def test_the_runs_record_which_problem_they_solved(folders):
    a, b = (_by_scenario(f, "problem_fingerprint") for f in folders)
    assert all(re.fullmatch(r"[0-9a-f]{12}-[0-9a-f]{12}", v) for v in [*a, *b])
    for solver in SOLVERS:
        assert a[(SAME, solver)] == b[(SAME, solver)]
        before, after = (x[(CHANGED, solver)].split("-") for x in (a, b))
        assert before[0] == after[0] and before[1] != after[1]  # a weight: the numbers changed, not the structure
    for folder, rows in zip(folders, (a, b)):
        listed = json.loads((folder / "metadata.json").read_text())["problem_fingerprints"]
        assert listed == {CHANGED: {"0": rows[(CHANGED, "sur")]}, SAME: {"0": rows[(SAME, "sur")]}}
    costs = [_by_scenario(f, "cost") for f in folders]
    assert costs[1][(CHANGED, "sur")] == pytest.approx(1.5 * costs[0][(CHANGED, "sur")], rel=1e-6)


def test_a_changed_problem_is_one_line_and_out_of_the_regression_check(folders, tmp_path):
    a, b = folders
    done = run_cli("compare", str(a), str(b), "--out", str(tmp_path / "c"), "--fail-on", "cost:+1%")
    assert done.returncode == 0, done.stdout + done.stderr  # B's 50 % higher costs are another problem's
    assert _lines(done, "problem changed:") == [
        f"problem changed: {CHANGED} ran a different problem in B than in A (structure same, numbers differ)"
    ]
    left_out = _lines(done, "left out of the regression check:")
    assert len(left_out) == 1 and "2 runs of B" in left_out[0] and "--allow-problem-change" in left_out[0]
    assert not _lines(done, "regression:") and not _lines(done, "problem not checked")
    written = (tmp_path / "c" / "regressions.txt").read_text().splitlines()
    assert written == _lines(done, "problem changed:") + left_out
    assert json.loads((tmp_path / "c" / "compare.json").read_text())["problems"] == written


def test_allow_problem_change_compares_them_anyway(folders, tmp_path):
    a, b = folders
    done = run_cli(
        "compare", str(a), str(b), "--out", str(tmp_path / "c"), "--fail-on", "cost:+1%", "--allow-problem-change"
    )
    assert done.returncode == 1, done.stdout + done.stderr
    regressions = _lines(done, "regression:")
    assert len(regressions) == len(SOLVERS) and all(CHANGED in line and "+50 %" in line for line in regressions)
    assert len(_lines(done, "problem changed:")) == 1
    assert len(_lines(done, "compared anyway (--allow-problem-change): 2 runs")) == 1


def test_a_real_regression_on_an_unchanged_problem_still_fails(folders, tmp_path):
    a, b = folders

    def costlier(rows: pd.DataFrame) -> pd.DataFrame:
        same = rows["scenario"] == "switched_lq"
        return rows.assign(cost=rows["cost"].where(~same, rows["cost"] * 1.05))

    worse = _edited_copy(b, tmp_path / "B", costlier)
    done = run_cli("compare", str(a), str(worse), "--out", str(tmp_path / "c"), "--fail-on", "cost:+1%")
    assert done.returncode == 1, done.stdout + done.stderr
    regressions = _lines(done, "regression:")
    assert len(regressions) == len(SOLVERS)
    assert all("switched_lq[n_intervals=4]" in line and "+5 %" in line for line in regressions)
    assert len(_lines(done, "problem changed:")) == 1


def test_folders_without_fingerprints_compare_as_before_with_a_note(folders, tmp_path):
    old = [_edited_copy(f, tmp_path / f.name, lambda rows: rows.drop(columns=["problem_fingerprint"])) for f in folders]
    assert (load_results(old[0])["problem_fingerprint"] == "").all()  # an older folder still loads
    done = run_cli("compare", *map(str, old), "--out", str(tmp_path / "c"), "--fail-on", "cost:+1%")
    assert done.returncode == 1, done.stdout + done.stderr  # nothing to tell the problems apart: as before
    assert _lines(done, "problem not checked:") == [
        f"problem not checked: {name} has no problem fingerprints (written before they were recorded): "
        "its runs are compared as before"
        for name in ("A", "B")
    ]
    assert len(_lines(done, "regression:")) == len(SOLVERS) and not _lines(done, "problem changed:")


def test_a_pair_across_the_folders_pairs_only_runs_of_one_problem(folders, tmp_path):
    a, b = folders
    done = run_cli("compare", str(a), str(b), "--out", str(tmp_path / "c"), "--pair", "A:sur", "B:sur")
    assert done.returncode == 0, done.stdout + done.stderr
    assert len(_lines(done, "left out of the paired test: 2 runs of A:sur and B:sur on 1 instance ")) == 1
    paired = pd.read_csv(tmp_path / "c" / "paired.csv").set_index("scenario")["pairs"]
    assert paired.to_dict() == {SAME: 1}  # nothing of the changed scenario to pair
    anyway = run_cli(
        "compare", str(a), str(b), "--out", str(tmp_path / "d"), "--pair", "A:sur", "B:sur", "--allow-problem-change"
    )
    assert anyway.returncode == 0, anyway.stdout + anyway.stderr
    assert pd.read_csv(tmp_path / "d" / "paired.csv").set_index("scenario")["pairs"].to_dict() == {SAME: 1, CHANGED: 1}


def test_a_structure_change_is_named_as_such(folders, tmp_path):
    a, b = folders

    def other_structure(rows: pd.DataFrame) -> pd.DataFrame:
        changed = rows["scenario"] == CHANGED
        edited = ["0" * 12 + "-" + f.split("-")[1] for f in rows["problem_fingerprint"]]
        return rows.assign(problem_fingerprint=rows["problem_fingerprint"].where(~changed, edited))

    edited = _edited_copy(a, tmp_path / "B", other_structure)
    done = run_cli("compare", str(a), str(edited), "--out", str(tmp_path / "c"), "--fail-on", "cost:+1%")
    assert done.returncode == 0, done.stdout + done.stderr
    assert _lines(done, "problem changed:") == [
        f"problem changed: {CHANGED} ran a different problem in B than in A (structure differs, numbers same)"
    ]
