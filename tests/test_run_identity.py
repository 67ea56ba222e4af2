"""One configuration, one run: options made canonical before the run id; a result stored only for
the case whose identity it carries; a results.parquet refused by its row count before it is read."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import benchmark.store.storage as storage
import solvers
from benchmark.run.executor import RunResult, checked_result, run_cases
from benchmark.run.runner import Case, base_row, canonical_options, expand, run_case, spec_text, stored_identities
from benchmark.store.inputs import InputError
from benchmark.store.storage import CorruptResults, ResultsStore, check_folder, load_results
from tests_helpers import run_cli

SLEEPY = "plugins_for_tests:SleepySolver"
"""Sleeps ``seconds`` (default 0.3) per solve: a solver with one option, cheap to run."""
QUICK = ["--scenario", "nsb_encounter", "--mode", "open_loop", "--no-report", "--quiet"]


def _hashes(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` (the lock file aside: a writer rewrites its note)."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


# ----------------------------------------------------------------------------- canonical options
def test_one_configuration_spelled_three_ways_is_one_case_with_one_run_id():
    cases = expand(["egerstedt"], ["sur", "sur[preset=fast]", "sur[max_iter=3000]"], "open_loop")
    assert len(cases) == 1 and cases[0].options == {}
    assert cases[0].run_id == Case("egerstedt", "sur", {}, "open_loop").run_id


def test_presets_and_their_own_values_are_one_configuration():
    paper = expand(["egerstedt"], ["sur[preset=paper]", "sur[preset=paper,nlp=ipopt,jit=off]"])
    assert [c.options for c in paper] == [{"preset": "paper"}]
    other = expand(["egerstedt"], ["sur[preset=paper,nlp=fatrop]"])
    assert other[0].options == {"nlp": "fatrop", "preset": "paper"}  # differs from its preset: kept


def test_numbers_spelled_differently_are_one_value():
    cases = expand(["egerstedt"], ["bnb[time_limit_s=30]", "bnb[time_limit_s=30.0]", "bnb[time_limit_s=3e1]"])
    assert [c.options for c in cases] == [{"time_limit_s": "30"}]
    cases = expand(["egerstedt"], ["bnb[tol=1e-6]", "bnb[tol=0.000001]", "bnb[tol=1E-06]"])
    assert [c.options for c in cases] == [{"tol": "1e-6"}]
    assert [spec_text(v) for v in (True, 1.5, 1e20, 2.5e-10, 7, "rk4", (1, 2))] == [
        "true",
        "1.5",
        "1e20",
        "2.5e-10",
        "7",
        "rk4",
        "(1, 2)",
    ]


def test_run_ids_of_options_written_in_their_canonical_form_are_those_of_earlier_versions():
    """The run ids a folder written before holds for the usual spellings: --resume finds them."""
    (plain,) = expand(["egerstedt"], ["sur"])
    (paper,) = expand(["egerstedt"], ["sur[preset=paper]"])
    (both,) = expand([("egerstedt", {"n_intervals": 20})], ["sur[max_iter=500]"], "open_loop", [1])
    assert plain.run_id == "egerstedt-sur-bf21a9e8-closed_loop-s0"
    assert paper.run_id == "egerstedt-sur-422f15b0-closed_loop-s0"
    assert both.run_id == "egerstedt-655a3abc-sur-193b98f0-open_loop-s1"


def test_options_a_solver_refuses_or_a_broken_solver_keep_their_spelling():
    assert canonical_options("sur", {"max_iter": "many"}) == {"max_iter": "many"}
    assert canonical_options("plugins_for_tests:NoSuchSolver", {"a": "1"}) == {"a": "1"}


def test_the_options_column_is_the_canonical_json_whether_the_run_finished_or_not():
    case = Case("egerstedt", "sur", {"max_iter": "500", "preset": "fast"})
    finished = solvers.create("sur", max_iter="500").options_json()
    assert base_row(case)["options"] == finished == '{"max_iter": 500}'  # a timeout row reads as an ok row
    assert base_row(Case("egerstedt", "sur", {"max_iter": "many"}))["options"] == '{"max_iter": "many"}'


def test_resume_recognises_a_row_stored_under_options_as_they_were_written(tmp_path):
    """A folder of an earlier version: ``sleepy[seconds=0.30]`` stored under the id of that
    spelling. Resuming it with the canonical selection runs nothing; its files stay as they were."""
    out = tmp_path / "out"
    proc = run_cli("run", *QUICK, "--solver", f"{SLEEPY}[seconds=0.3]", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = check_folder(out)
    (canonical_id,) = rows["run_id"]
    legacy = Case("nsb_encounter", SLEEPY, {"seconds": "0.30"}, "open_loop")
    (out / "trajectories" / f"{canonical_id}.parquet").rename(out / "trajectories" / f"{legacy.run_id}.parquet")
    rows["run_id"] = legacy.run_id
    rows.to_parquet(out / "results.parquet", index=False)
    (out / "results.csv").unlink()  # a copy: the store writes it again
    assert stored_identities(check_folder(out), {legacy.run_id}) == {legacy.run_id, canonical_id}
    before = _hashes(out)
    proc = run_cli("run", *QUICK, "--solver", f"{SLEEPY}[seconds=3e-1]", "--resume", str(out))
    assert proc.returncode == 0, proc.stderr
    assert list(check_folder(out)["run_id"]) == [legacy.run_id]
    after = _hashes(out)
    assert {k: v for k, v in after.items() if k.startswith("trajectories") or k == "results.parquet"} == {
        k: v for k, v in before.items() if k.startswith("trajectories") or k == "results.parquet"
    }


def test_a_cli_run_of_one_configuration_spelled_three_ways_stores_one_row(tmp_path):
    out = tmp_path / "out"
    specs = [SLEEPY, f"{SLEEPY}[seconds=0.3]", f"{SLEEPY}[seconds=3e-1]", f"{SLEEPY}[seconds=0.01]"]
    proc = run_cli("run", *QUICK, *[a for s in specs for a in ("--solver", s)], "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = check_folder(out)
    assert sorted(rows["options"]) == ['{"seconds": 0.01}', "{}"]
    assert json.loads((out / "plan.json").read_text())["cases"][0]["options"] == {}


# ----------------------------------------------------------------------------- stored for its own case
class _Fake:
    """An executor that returns what ``answer(case)`` makes of each case (a cluster gone wrong)."""

    jobs = 1
    description = "a fake executor"

    def __init__(self, answer):
        self.answer = answer

    def run(self, cases, timeout_s=None, on_notice=None):
        for case in cases:
            yield self.answer(case)


@pytest.fixture
def stored_b(tmp_path) -> tuple[Path, Case, Case]:
    """A folder holding case B's row and trajectory; case A not run yet."""
    a, b = Case("nsb_encounter", "logic", {}, "open_loop", 0), Case("nsb_encounter", "logic", {}, "open_loop", 1)
    folder = tmp_path / "folder"
    row, frame = run_case(b)
    assert row["status"] == "ok" and frame is not None
    with ResultsStore(folder) as store:
        store.append(row, frame)
    return folder, a, b


def test_a_result_for_case_a_carrying_case_bs_run_id_is_refused(stored_b, tmp_path):
    folder, a, b = stored_b
    b_row = check_folder(folder).iloc[0].to_dict()
    forged = {**b_row, "seed": a.seed, "cost": -1.0}  # A's seed, B's run id
    frame = pd.DataFrame({"t_s": [0.0], "step_ms": [1.0], "step_status": ["ok"]})
    before = _hashes(tmp_path)
    result = RunResult(a, forged, frame, "", 1.0)
    assert checked_result(a, result) is result  # what the Dask check alone let through
    with ResultsStore(folder) as store:
        rows = run_cases([a], store, executor=_Fake(lambda case: result))
    assert rows["status"].tolist() == ["error"] and b.run_id in rows["error"].item()
    stored = check_folder(folder).set_index("run_id")
    assert list(stored.index) == [b.run_id, a.run_id] and stored.loc[a.run_id, "status"] == "error"
    after = _hashes(tmp_path)
    kept = [k for k in before if "results." not in k and "metadata" not in k]
    assert {k: after[k] for k in kept} == {k: before[k] for k in kept}  # B's trajectory, everything outside
    assert stored.loc[b.run_id, "cost"] == b_row["cost"]
    assert not (folder / "trajectories" / f"{a.run_id}.parquet").exists()


@pytest.mark.parametrize(
    "damage, named",
    [
        (lambda row: row.pop("run_id"), "no column run_id"),
        (lambda row: row.update(run_id=""), "run_id ''"),
        (lambda row: row.update(scenario="egerstedt"), "scenario 'egerstedt'"),
        (lambda row: row.update(seed="0"), "seed '0'"),
        (lambda row: row.pop("status"), "no column status"),
        (lambda row: row.update(status="great"), "status 'great'"),
    ],
)
def test_a_row_without_the_identity_of_its_case_is_an_error_row_of_that_case(stored_b, damage, named):
    folder, a, _ = stored_b

    def answer(case: Case) -> RunResult:
        row, frame = run_case(case)
        damage(row)
        return RunResult(case, row, frame, "", 1.0)

    with ResultsStore(folder) as store:
        rows = run_cases([a], store, executor=_Fake(answer))
    assert rows["status"].tolist() == ["error"] and named in rows["error"].item(), rows["error"].item()
    stored = check_folder(folder)  # the folder still reads back
    assert len(stored) == 2 and stored["run_id"].tolist()[-1] == a.run_id


def test_the_store_refuses_a_row_without_a_run_id_and_writes_nothing(stored_b):
    folder, _, _ = stored_b
    before = _hashes(folder)
    with ResultsStore(folder) as store:
        for row in ({"scenario": "s", "solver": "y", "status": "ok"}, {"run_id": "", "status": "ok"}):
            with pytest.raises(InputError, match="without a run_id"):
                store.append(row)
    assert _hashes(folder) == before and len(check_folder(folder)) == 1


# ----------------------------------------------------------------------------- rows read
def test_a_results_parquet_of_too_many_rows_is_refused_from_its_footer_unread(stored_b, tmp_path, monkeypatch):
    folder, _, _ = stored_b
    many = pa.table({"run_id": pa.array([0] * (storage.MAX_ROWS + 1), pa.int8())})
    pq.write_table(many, folder / "results.parquet")  # about 1 MB of rows in a few kB
    assert (folder / "results.parquet").stat().st_size < 100_000
    before = _hashes(tmp_path)

    def no_reading(*args, **kwargs):
        raise AssertionError("results.parquet was read")

    monkeypatch.setattr(pd, "read_parquet", no_reading)
    for read in (load_results, check_folder, ResultsStore):
        with pytest.raises(CorruptResults, match=f"declares {storage.MAX_ROWS + 1:,} rows") as caught:
            read(folder)
        assert "\n" not in str(caught.value)
    assert _hashes(tmp_path) == before


def test_the_cli_refuses_a_folder_over_the_row_limit_in_one_line(stored_b, tmp_path):
    folder, _, _ = stored_b
    pq.write_table(pa.table({"x": pa.array([1] * (storage.MAX_ROWS + 1), pa.int8())}), folder / "results.parquet")
    before = _hashes(tmp_path)
    for args in (["report", str(folder)], ["run", *QUICK, "--solver", "logic", "--resume", str(folder)]):
        proc = run_cli(*args)
        assert proc.returncode == 2 and "MAX_ROWS" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert _hashes(tmp_path) == before


def test_results_csv_is_read_no_further_than_two_rows_past_the_parquet(stored_b, monkeypatch):
    folder, _, _ = stored_b
    lines = (folder / "results.csv").read_text().splitlines()
    (folder / "results.csv").write_text("\n".join([*lines, *[lines[1]] * 50_000]) + "\n")
    read_rows = []
    original = pd.read_csv
    monkeypatch.setattr(pd, "read_csv", lambda *a, **k: read_rows.append(k.get("nrows")) or original(*a, **k))
    with pytest.raises(CorruptResults, match="holds more than 2 rows, results.parquet 1"):
        check_folder(folder)
    assert read_rows == [3]
