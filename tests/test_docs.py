"""The documentation site builds offline with warnings as errors, and its API reference holds
the public API's pages (generated from the docstrings)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_docs_site_builds_with_warnings_as_errors_and_documents_the_public_api(tmp_path):
    out = tmp_path / "html"
    env = {**os.environ, "MIOCP_BENCH_JIT": "off"}
    command = [
        sys.executable,
        "-m",
        "sphinx",
        "-W",
        "--keep-going",
        "-q",
        "-b",
        "html",
        "-d",
        str(tmp_path / "doctrees"),
    ]
    done = subprocess.run(
        [*command, str(ROOT / "docs"), str(out)], capture_output=True, text=True, env=env, timeout=600
    )
    assert done.returncode == 0, f"sphinx-build failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    pages = {
        "api/formulations.html": ["formulations.Problem", "formulations.ModeGroup", "formulations.PathConstraint",
                                  "formulations.Agent", "formulations.build"],
        "api/solvers.html": ["solvers.Solver", "solvers.Compiled", "solvers.Solution", "solvers.Capabilities",
                             "solvers.create", "solvers.get", "solvers.cia.BinApprox", "solvers.rounding.sur"],
        "api/benchmark.html": ["benchmark.run.simulate.closed_loop", "benchmark.run.metrics.metrics",
                               "benchmark.planning.suite.parse_suite", "benchmark.store.storage.ResultsStore",
                               "benchmark.analysis.statistics.summary"],
        "api/reports.html": ["reports.render"],
    }  # fmt: skip
    for page, anchors in pages.items():
        html = (out / page).read_text(encoding="utf-8")
        missing = [a for a in anchors if f'id="{a}"' not in html]
        assert not missing, f"{page} does not document {missing}"
    sections = ["getting_started", "concepts", "cli", "paper", "library", "mintoc", "fast_mpc_results", "trust"]
    tutorials = ["tutorials/own_problem", "tutorials/add_solver", "tutorials/compare_seeds", "tutorials/dask"]
    for page in sections + tutorials:
        assert (out / f"{page}.html").is_file(), f"no {page}.html in the built site"
