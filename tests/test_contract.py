"""The results contract has one home (benchmark/contract.py): its row, its statuses, the docs' table.

The docs' table is what ``python -m tools.contract_docs`` writes; no module that reads or writes
rows lists contract columns of its own; the status vocabulary is defined once, in solvers/status.py.
"""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import pandas as pd
import pytest

import solvers
import solvers.base
from benchmark import contract
from benchmark.contract import ResultRow
from benchmark.run.runner import Case, run_case
from benchmark.store.storage import COLUMN_DTYPES, normalise
from tools import contract_docs

ROOT = Path(__file__).resolve().parents[1]
CONTRACT_NAMES = {c.name for c in contract.COLUMNS}
CHECKS_OF_A_TRAJECTORY = ("benchmark/checks/conformance.py", "benchmark/checks/problem_check.py")
"""Modules that assert a few metrics of a solver's or a problem's trajectory are finite: they read
no rows, so they are not held to the contract's selections."""


def test_the_docs_page_is_what_the_generator_writes():
    page = contract_docs.PAGE.read_text(encoding="utf-8")
    assert contract_docs.rewrite(page) == page, "docs/concepts.md is out of date: run python -m tools.contract_docs"
    assert contract_docs.main(["--check"]) == 0
    for c in contract.COLUMNS:
        assert f"| `{c.name}` | {c.kind} |" in page


def test_the_generator_rewrites_a_stale_table_and_refuses_a_page_without_its_markers():
    page = contract_docs.PAGE.read_text(encoding="utf-8")
    stale = page.replace("| `median_step_ms` |", "| `p50_step_ms` |")
    assert stale != page and contract_docs.rewrite(stale) == page
    with pytest.raises(ValueError, match="no generated part"):
        contract_docs.rewrite(page.replace(contract_docs.END, ""))


def test_the_row_declares_each_column_with_the_python_type_of_its_kind():
    python_type = {contract.TEXT: "str", contract.FLOAT: "float", contract.INTEGER: "int | None"}
    for f in dataclasses.fields(ResultRow):
        assert f.type == python_type[f.metadata["kind"]], f.name
        assert f.metadata["better"] in ("", "lower", "higher"), f.name
    assert contract.RESULT_COLUMNS + contract.EXTRA_COLUMNS == [c.name for c in contract.COLUMNS]  # extras last
    assert {"mode_violations", "median_step_ms", "problem_fingerprint"} <= set(
        contract.LATER_COLUMNS
    )  # old folders read


def test_a_row_has_every_column_in_contract_order_and_normalises_to_the_contract_dtypes():
    row = ResultRow(scenario="s", seed=3).to_dict()
    assert list(row) == contract.RESULT_COLUMNS + contract.EXTRA_COLUMNS
    assert row["error"] == "" and math.isnan(row["cost"]) and row["switches"] is None and row["seed"] == 3
    frame = normalise(pd.DataFrame([row]))
    assert {c: str(t) for c, t in frame.dtypes.items()} == COLUMN_DTYPES
    assert frame["switches"].isna().item() and frame["seed"].item() == 3


def test_a_row_refuses_a_name_outside_the_contract_and_sets_nothing():
    row = ResultRow()
    with pytest.raises(ValueError, match="not columns of the results contract: no_such_ms"):
        row.update({"cost": 1.0, "no_such_ms": 2.0})
    assert math.isnan(row.cost)
    with pytest.raises(ValueError, match="costs"):
        ResultRow.from_mapping({"costs": 1.0})
    assert ResultRow.from_mapping({"cost": 1.0, "status": "ok"}).to_dict()["cost"] == 1.0
    with pytest.raises(ValueError, match="'costs' is not a column"):
        contract.select("cost", "costs")


def test_a_run_returns_every_column_even_when_it_fails():
    row, frame = run_case(Case("egerstedt", "no_such_solver", {}, "open_loop"))
    assert list(row) == contract.RESULT_COLUMNS + contract.EXTRA_COLUMNS and frame is None
    assert row["status"] == "error" and row["error"] and row["problem"] == "egerstedt"


def test_the_status_vocabulary_is_defined_once():
    assert solvers.STATUSES is solvers.base.STATUSES is contract.STATUSES
    assert set(contract.SEVERITY) == set(contract.STATUSES)
    assert set(contract.PLANNED) <= set(contract.STATUSES) and set(contract.VERDICTS) <= set(contract.STATUSES)
    assert sorted(contract.SUMMARY_STATUSES) == sorted(contract.STATUSES)
    assert contract.worst_status(["ok", "limit", "timeout", "infeasible"]) == "timeout"
    assert contract.worst_status([]) == "ok" and contract.worst_status(["ok", "great"]) == "great"
    assert contract.severity("great") == contract.SEVERITY["error"]


def _listed_columns(source: str) -> list[tuple[int, list[str]]]:
    """Tuple, list and set literals of three or more strings, every one a contract column."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            strings = [e.value for e in node.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)]
            if len(strings) >= 3 and len(strings) == len(node.elts) and set(strings) <= CONTRACT_NAMES:
                found.append((node.lineno, strings))
    return found


def test_no_reader_or_writer_of_rows_lists_columns_of_its_own():
    """A list of columns outside the contract is a list that a new or renamed column misses: a
    table, comparison or report takes a named selection of :mod:`benchmark.contract` instead."""
    paths = [p for package in ("benchmark", "reports", "miocp_bench") for p in sorted((ROOT / package).rglob("*.py"))]
    exempt = {ROOT / "benchmark" / "contract.py", *(ROOT / p for p in CHECKS_OF_A_TRAJECTORY)}
    listed = {
        str(p.relative_to(ROOT)): found
        for p in paths
        if p not in exempt and (found := _listed_columns(p.read_text(encoding="utf-8")))
    }
    assert not listed, f"columns listed outside benchmark/contract.py: {listed}"
    assert _listed_columns('COLUMNS = ["cost", "switches", "solve_s"]') == [(1, ["cost", "switches", "solve_s"])]
    assert not _listed_columns('SELECTION = ("scenario", "solver", "mode", "repetitions")')  # not all columns
