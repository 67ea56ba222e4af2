"""The report of many runs: a synthetic folder of 1,000 runs (the paper suite's four runs repeated
over 250 seeds) renders into at most 10 MB, opens with the comparison over all instances, and draws
trajectory figures for each configuration's best and worst run only, with every run in its table
and in a distribution figure. (Its render time is measured in tests/benchmarks/test_bench_report.py.)"""

from __future__ import annotations

import re

import pandas as pd
import pytest

import reports
from benchmark.store.storage import check_folder
from tests_helpers import synthetic_folder

RUNS = 1000
MAX_BYTES = 10 * 2**20


@pytest.fixture(scope="module")
def thousand(paper_run, tmp_path_factory):
    folder = synthetic_folder(paper_run["out"], tmp_path_factory.mktemp("many") / "runs", RUNS)
    page = reports.render(folder, folder / "report.html")
    return folder, page.read_text(encoding="utf-8")


def test_a_thousand_runs_fit_in_ten_megabytes(thousand):
    folder, html = thousand
    assert len(html.encode()) <= MAX_BYTES
    assert html.count("<svg") <= 40  # not one set of figures per run: 1,000 runs would need thousands


def test_the_page_opens_with_every_configuration_over_every_instance(thousand):
    folder, html = thousand
    overview = html[html.index('id="overview"') : html.index('id="section-1"')]
    rows = check_folder(folder)
    for solver in rows["solver"].unique():
        assert f'<td class="text">{solver}</td>' in overview
    assert ">virtual best<" in overview
    assert overview.count("<svg") == 2  # the time and cost profiles
    instances = rows.groupby("solver")["seed"].count().iloc[0]  # every seed of both scenarios
    assert f'<td class="num">{instances}</td>' in overview


def test_each_configuration_is_drawn_by_its_best_and_worst_run(thousand):
    folder, html = thousand
    rows = check_folder(folder)
    for scenario, runs in rows.groupby("scenario"):
        section = html[html.index(f'">nsb / {scenario} <span class="muted">') :]  # its heading, not the nav
        end = section.find("<h2", 10)
        section = section[: end if end > 0 else None]
        assert f"{len(runs)} runs: the trajectory figures show" in section
        assert f"All {len(runs)} runs" in section  # the table, collapsed
        for solver, of_solver in runs.groupby("solver"):
            best = of_solver.loc[of_solver["cost"].idxmin(), "seed"]
            worst = of_solver.loc[of_solver["cost"].idxmax(), "seed"]
            headings = re.findall(r"<summary>([^<]*)</summary>", section)
            assert any(f"{solver} seed {best}" in h for h in headings), (solver, best, headings)
            assert any(f"{solver} seed {worst}" in h for h in headings) or solver == "logic", (solver, worst)
        assert "Distribution over the runs" in section


def test_every_figure_and_table_is_also_a_file_for_papers(thousand):
    folder, html = thousand
    svgs = sorted((folder / "figures").glob("*.svg"))
    assert len(svgs) == html.count("<svg")  # each inline figure once more as a file ...
    assert {p.stem for p in svgs} == {p.stem for p in (folder / "figures").glob("*.pdf")}  # ... and as a PDF
    assert all(p.read_text(encoding="utf-8").startswith("<?xml") and p.stat().st_size > 1000 for p in svgs)
    overview = pd.read_csv(folder / "tables" / "overview.csv")
    assert list(overview["config"]) == sorted(check_folder(folder)["solver"].unique()) + ["virtual best"]
    assert "\\toprule" in (folder / "tables" / "overview.tex").read_text()
    assert len(list((folder / "tables").glob("section-*.csv"))) == 2  # nsb_static, nsb_dynamic
    before = sorted(p.name for p in (folder / "figures").iterdir())
    (folder / "figures" / "my_plot.pdf").write_bytes(b"%PDF-1.4 mine")  # a file the report did not write
    reports.render(folder, folder / "report.html")  # a second render replaces its own files, not adds
    assert sorted(p.name for p in (folder / "figures").iterdir()) == sorted([*before, "my_plot.pdf"])
    assert (folder / "figures" / "my_plot.pdf").read_bytes() == b"%PDF-1.4 mine"
