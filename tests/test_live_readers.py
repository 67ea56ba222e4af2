"""Readers of a results folder while a run writes into it: results.csv is written before
results.parquet is renamed, and a reader takes exactly that order (and a read during which either
file changed) for what it is, never for damage."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import benchmark.store.storage as storage
from benchmark.store.storage import CorruptResults, ResultsStore, check_folder, csv_state, load_results, normalise


def _row(run_id: str, **values) -> dict:
    return {"scenario": "s", "solver": "y", "status": "ok", "run_id": run_id, "started_at": "t0", **values}


def _folder(tmp_path: Path, n: int = 3) -> Path:
    with ResultsStore(tmp_path / "f") as store:
        for k in range(n):
            store.append(_row(f"r{k}", cost=float(k)))
    return tmp_path / "f"


RUNS = 20
LOADS = 500
PER_RUN = LOADS // (RUNS - 1) + 1
"""Loads between two runs' starts: the last run starts after all LOADS loads."""


def _writer(out: Path, flags: Path) -> subprocess.Popen:
    """``miocp-bench run`` of RUNS short runs into ``out``, run k waiting for the file ``flags/k``."""
    exe = Path(sys.executable).with_name("miocp-bench")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "miocp_bench"]
    args = ["run", "--scenario", "nsb_encounter", "--mode", "open_loop", "--out", str(out), "--no-report", "--quiet"]
    for k in range(RUNS):
        args += ["--solver", f"plugins_for_tests:WaitingSolver[flag={flags / str(k)}]"]
    tests = str(Path(__file__).parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [tests, os.environ.get("PYTHONPATH")]))}
    return subprocess.Popen([*cmd, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def test_a_reader_loop_during_a_live_run_never_reports_damage(tmp_path):
    """LOADS loads of a folder with rows (load_results and check_folder in turn) while a suite of
    RUNS runs appends to it, the runs started one by one as the loads go on so that every load
    happens during the live run: none calls the folder damaged, and the rows seen only grow."""
    out, flags = tmp_path / "out", tmp_path / "flags"
    flags.mkdir()
    proc = _writer(out, flags)
    loads, during, seen, failures, started = 0, 0, [], [], 0
    deadline = time.monotonic() + 900
    try:
        while (proc.poll() is None or loads < LOADS) and time.monotonic() < deadline:
            live = proc.poll() is None
            if not live and not (out / "results.parquet").exists():
                break  # the writer failed: said below
            if started < RUNS and loads >= started * PER_RUN:
                (flags / str(started)).touch()  # the next run may finish
                started += 1
            try:
                rows = load_results(out) if len(seen) % 2 else check_folder(out)
            except FileNotFoundError:  # no row yet
                continue
            except CorruptResults as exc:
                failures.append(str(exc))
                continue
            if len(rows):
                loads += 1
                during += live
                seen.append(len(rows))
    finally:
        if proc.poll() is None:
            proc.kill()
        stdout, stderr = proc.communicate()
    assert proc.returncode == 0, stderr
    assert not failures, failures[:3]
    assert during >= LOADS, (loads, during)
    assert seen == sorted(seen) and seen[-1] == RUNS and len(set(seen)) == RUNS
    assert len(check_folder(out)) == RUNS and csv_state(out, check_folder(out)) == "same"


def test_the_csv_one_run_ahead_is_the_publication_in_progress_not_damage(tmp_path):
    folder = _folder(tmp_path)
    rows = load_results(folder)
    ahead = normalise(pd.DataFrame([*rows.to_dict("records"), _row("r3")]))
    ahead.to_csv(folder / "results.csv", index=False)  # written, results.parquet not yet renamed
    assert csv_state(folder, rows) == "ahead" and len(check_folder(folder)) == 3
    replaced = normalise(pd.DataFrame([*rows.to_dict("records")[1:], _row("r0", started_at="t1", cost=9.0)]))
    replaced.to_csv(folder / "results.csv", index=False)  # r0 run again: its new row moves to the end
    assert csv_state(folder, rows) == "ahead"
    with ResultsStore(folder):  # a writer killed there: the next store writes the copy again
        pass
    assert csv_state(folder, load_results(folder)) == "same" and len(pd.read_csv(folder / "results.csv")) == 3


def _rerun_and_edit(rows: pd.DataFrame) -> pd.DataFrame:
    """r0 run again (its new row at the end), and r1 edited."""
    return pd.concat([rows.iloc[[1]].assign(cost=7.0), rows.iloc[[2]], rows.iloc[[0]].assign(started_at="t1")])


@pytest.mark.parametrize(
    "edit, named",
    [
        (lambda rows: rows.assign(cost=[0.0, 1.0, 5.0]), "column 'cost'"),  # the last row edited
        (lambda rows: pd.concat([rows, rows.iloc[[0]]]), "holds 4 rows"),  # a stored run id once more
        (_rerun_and_edit, "column 'cost'"),
    ],
)
def test_a_csv_apart_from_the_parquet_otherwise_is_still_damage(tmp_path, edit, named):
    folder = _folder(tmp_path)
    edit(load_results(folder)).to_csv(folder / "results.csv", index=False)
    with pytest.raises(CorruptResults, match=named):
        check_folder(folder)


def test_a_read_that_saw_a_file_change_is_read_again_and_a_steady_difference_is_not(tmp_path, monkeypatch):
    folder = _folder(tmp_path)
    calls, real = [], storage.csv_state
    store = ResultsStore(folder)

    def racing(directory, rows):  # a writer publishes two runs while this reader reads
        calls.append(len(rows))
        if len(calls) == 1:
            store.append(_row("r3"))
            store.append(_row("r4"))
            raise CorruptResults("results.csv holds 5 rows, results.parquet 3")
        return real(directory, rows)

    monkeypatch.setattr(storage, "csv_state", racing)
    try:
        assert len(check_folder(folder)) == 5 and calls == [3, 5]
    finally:
        store.close()
    calls.clear()
    monkeypatch.setattr(storage, "csv_state", lambda d, r: calls.append(1) or storage._differs(d, "steady"))
    with pytest.raises(CorruptResults, match="steady"):
        check_folder(folder)
    assert calls == [1]  # nothing changed while it read: reported at once


def test_the_first_row_goes_to_results_parquet_first(tmp_path, monkeypatch):
    """With no results.parquet a CSV alone would be a damaged folder: the first publication writes
    the Parquet file first, every later one the CSV first."""
    order, real = [], storage._atomic_write
    monkeypatch.setattr(storage, "_atomic_write", lambda path, write: order.append(path.name) or real(path, write))
    with ResultsStore(tmp_path) as store:
        store.append(_row("r0"))
        order.append("|")
        store.append(_row("r1"))
        order.append("|")
        store.append(_row("r0", started_at="t1"))
    assert order == ["results.parquet", "results.csv", "|", "results.parquet", "|", "results.csv", "results.parquet"]
    assert csv_state(tmp_path, load_results(tmp_path)) == "same"
