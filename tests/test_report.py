"""The HTML report: summary tables, the paper's figures, open-loop figures, metadata, escaping of
user strings, size, and the pytest-benchmark page.

Results folders come from the real harness: the session's paper run (``paper_run``), small
open-loop runs through ``benchmark.runner.run_case``, and hand-made rows (a hostile run name, a
failed run) appended with ``ResultsStore``.
"""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
import reports
import reports.svg
from benchmark.run.runner import Case, run_case
from benchmark.store.storage import ResultsStore, load_results
from reports import nsb_figures, nsb_sections
from reports.figures import active_spans, objective_figure
from reports.metadata import run_metadata
from reports.runs import Run, load_runs, mode_groups
from reports.scenario import scenario_info
from reports.summary import summary_table
from reports.svg import changes, decimate, label, new_figure, to_svg

HOSTILE = "<script>alert(1)</script>"
HOSTILE_PROBLEM = "<img src=x onerror=alert(2)>"
TEX = r"$\frac{$ _x"
"""A malformed matplotlib formula: drawn as text, it must not stop the figures."""


# --- results folders -------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def open_loop_runs() -> tuple[tuple[dict, pd.DataFrame], ...]:
    """Open-loop runs by the real harness: nsb_encounter (sur, cia) and a coarse Lotka-Volterra
    (N = 20, 12 Euler steps per interval, so that it compiles in a second)."""
    lotka = formulations.build("lotka_volterra", n_intervals=20, substeps=12, plant_substeps=12)
    out = []
    for scenario, problem in (("nsb_encounter", None), ("lotka_volterra", lotka)):
        for solver in ("sur", "cia"):
            row, frame = run_case(Case(scenario, solver, {}, "open_loop"), problem)
            assert row["status"] == "ok", row["error"]
            out.append((row, frame))
    return tuple(out)


def hostile_rows(paper_out: Path) -> list[tuple[dict, pd.DataFrame | None]]:
    """Runs whose user-chosen strings are HTML: an ok run (a copy of the paper's nsb_static sur
    run, so its name reaches figure legends), a failed run, and a failed run of a hostile scenario."""
    rows = load_results(paper_out)
    sur = rows[(rows["scenario"] == "nsb_static") & (rows["solver"] == "sur")].iloc[0].to_dict()
    frame = pd.read_parquet(paper_out / "trajectories" / f"{sur['run_id']}.parquet")
    ok = dict(sur, solver=HOSTILE, options=json.dumps({"note": HOSTILE, "tex": TEX}), run_id="hostile-ok")
    failed = dict(
        sur,
        solver=HOSTILE,
        options=json.dumps({"x": HOSTILE}),
        status="error",
        run_id="hostile-failed",
        error=f"RuntimeError: {HOSTILE} exploded",
        cost=float("nan"),
        switches=float("nan"),
    )
    scenario = dict(failed, problem=HOSTILE_PROBLEM, scenario=HOSTILE, run_id="hostile-scenario")
    return [(ok, frame), (failed, None), (scenario, None)]


def combined_folder(paper_out: Path, target: Path) -> Path:
    """The paper run, the open-loop runs and the hostile rows in one results folder."""
    shutil.copytree(paper_out, target, dirs_exist_ok=True)
    store = ResultsStore(target)
    for row, frame in (*open_loop_runs(), *hostile_rows(paper_out)):
        store.append(row, frame)
    return target


class _Page(HTMLParser):
    """Summary tables and figure titles of a report page, by section (h2)."""

    def __init__(self):
        super().__init__()
        self.sections: dict[str, dict] = {}
        self._text: list[str] | None = None
        self._tag = ""
        self._row: list | None = None
        self._cell_classes = ""
        self.svg_count = 0

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "svg":
            self.svg_count += 1
            self.current["svgs"] += 1
        if tag in ("h2", "h4", "td", "th", "summary"):
            self._tag, self._text, self._cell_classes = tag, [], attrs.get("class") or ""
        if tag == "tr":
            self._row = []

    def handle_endtag(self, tag):
        if tag == "tr" and self._row is not None and hasattr(self, "current"):
            self.current["rows"].append(self._row)
            self._row = None
        if self._text is None or tag != self._tag:
            return
        text = "".join(self._text).strip()
        if tag == "h2":
            self.current = self.sections.setdefault(text, {"rows": [], "figures": [], "blocks": [], "svgs": 0})
        elif tag == "h4":
            self.current["figures"].append(text)
        elif tag == "summary":
            self.current["blocks"].append(text)
        elif self._row is not None:
            self._row.append((text, self._cell_classes.split()))
        self._text = None

    def handle_data(self, data):
        if self._text is not None:
            self._text.append(data)


def parse(html: str) -> _Page:
    page = _Page()
    page.current = {"rows": [], "figures": [], "blocks": [], "svgs": 0}
    page.feed(html)
    return page


def table(section: dict) -> pd.DataFrame:
    """A section's summary table: header row, then one row per run (cell text)."""
    header = [text for text, _ in section["rows"][0]]
    return pd.DataFrame([[text for text, _ in row] for row in section["rows"][1:]], columns=header)


def best_cells(section: dict) -> set[tuple[int, str]]:
    header = [text for text, _ in section["rows"][0]]
    return {
        (i, header[j]) for i, row in enumerate(section["rows"][1:]) for j, (_, cls) in enumerate(row) if "best" in cls
    }


@pytest.fixture(scope="module")
def paper_page(paper_run, tmp_path_factory) -> tuple[str, _Page]:
    path = reports.render(paper_run["out"], tmp_path_factory.mktemp("paper_report") / "report.html")
    html = path.read_text()
    return html, parse(html)


@pytest.fixture(scope="module")
def combined(paper_run, tmp_path_factory) -> tuple[Path, str, _Page]:
    folder = combined_folder(paper_run["out"], tmp_path_factory.mktemp("combined"))
    html = reports.render(folder).read_text()
    return folder, html, parse(html)


# --- summary table ---------------------------------------------------------------------------


def test_summary_table_has_one_row_per_run_and_the_issue_columns(paper_page, paper_run):
    _, page = paper_page
    rows = load_results(paper_run["out"])
    for scenario in ("nsb_static", "nsb_dynamic"):
        shown = table(page.sections[f"nsb / {scenario} (closed loop)"])
        stored = rows[rows["scenario"] == scenario]
        assert list(shown["solver"]) == list(stored["solver"])
        for column in (
            "cost",
            "switches",
            "max_violation",
            "integral_violation",
            "min_distance",
            "mean_step_ms",
            "max_step_ms",
            "status",
        ):
            assert column in shown.columns
        for (_, s), (_, r) in zip(shown.iterrows(), stored.iterrows()):
            assert float(s["cost"]) == pytest.approx(r["cost"], rel=1e-3)
            assert int(s["switches"]) == r["switches"]


def test_best_values_are_the_column_optimum_among_ok_runs(paper_page, paper_run):
    _, page = paper_page
    rows = load_results(paper_run["out"])
    for scenario in ("nsb_static", "nsb_dynamic"):
        section = page.sections[f"nsb / {scenario} (closed loop)"]
        stored = rows[rows["scenario"] == scenario].reset_index(drop=True)
        expected = set()
        for column in (
            "cost",
            "switches",
            "max_violation",
            "integral_violation",
            "mean_step_ms",
            "max_step_ms",
            "compile_s",
        ):  # eta: only sur has one, nothing to compare
            expected |= {(i, column) for i in np.flatnonzero(stored[column] == stored[column].min())}
        expected |= {
            (i, "min_distance") for i in np.flatnonzero(stored["min_distance"] == stored["min_distance"].max())
        }
        assert best_cells(section) == expected


def test_failed_runs_do_not_compete_and_a_single_ok_run_is_not_highlighted():
    base = {"problem": "toy", "scenario": "toy", "options": "{}", "mode": "open_loop", "error": "", "seed": 0}
    rows = pd.DataFrame(
        [
            dict(base, solver="a", status="ok", cost=2.0, min_distance=0.5, switches=3),
            dict(base, solver="b", status="ok", cost=1.0, min_distance=0.7, switches=3),
            dict(base, solver="c", status="error", cost=0.1, min_distance=9.0, switches=0, error="boom"),
            dict(base, solver="d", status="limit", cost=0.5, min_distance=9.0, switches=0),
        ]
    )
    tab = summary_table(rows)
    col = {c: k for k, c in enumerate(tab.columns)}
    best = {(i, c) for i, r in enumerate(tab.rows) for c, k in col.items() if r.cells[k].best}
    assert best == {(1, "cost"), (1, "min_distance"), (0, "switches"), (1, "switches")}
    assert [r.failed for r in tab.rows] == [False, False, True, True]
    assert tab.rows[2].cells[col["error"]].text == "boom"
    single = summary_table(rows.iloc[[0, 2]])
    assert not any(c.best for r in single.rows for c in r.cells)


# --- NSB figures -----------------------------------------------------------------------------


def test_paper_report_has_the_papers_figures_per_solver_beside_logic(paper_page):
    html, page = paper_page
    for scenario, extra in (("nsb_static", []), ("nsb_dynamic", ["Moving obstacle at"])):
        section = page.sections[f"nsb / {scenario} (closed loop)"]
        assert section["blocks"] == ["sur vs logic", "Solve time per step, all runs"]
        titles = [
            "Robot paths",
            "Distance to the nearest obstacle",
            "Tracking error",
            "Active composite task",
            *extra,
            "Per-step solve time",
        ]
        assert [t for t in section["figures"] if not t.startswith("Moving")] == [t for t in titles if "Moving" not in t]
        assert len([t for t in section["figures"] if t.startswith("Moving")]) == len(extra)
        assert section["svgs"] == len(titles)
    assert "not drawn" not in html
    assert "<!--" not in html.split("<body>")[1]  # matplotlib's text comments are dropped


def test_moving_obstacle_snapshots_cover_robot_1_meeting_it_as_in_fig_12(paper_run):
    """Paper: robot 1 detects the moving obstacle at about t = 4.3 s and has passed it by 5.3 s."""
    rows = load_results(paper_run["out"])
    runs = load_runs(rows[rows["scenario"] == "nsb_dynamic"], paper_run["out"])
    (encounter,) = nsb_figures.encounters(runs, scenario_info("nsb_dynamic"))
    assert encounter.robot == 0
    assert 3.8 <= encounter.t_start_s <= 4.4
    assert 5.2 <= encounter.t_end_s <= 6.5
    assert encounter.obstacle.velocity_mps == (0.0, 2.14)


@pytest.mark.parametrize("scenario", ["nsb_static", "nsb_dynamic"])
def test_distance_and_tracking_error_from_the_definition_match_the_stored_outputs(paper_run, scenario):
    """Without the stored outputs the figures compute distance and tracking error from the
    scenario's metadata (obstacles, references): the same numbers as the problem's CasADi outputs."""
    rows = load_results(paper_run["out"])
    info = scenario_info(scenario)
    for run in load_runs(rows[rows["scenario"] == scenario], paper_run["out"]):
        stored = run.frame
        stripped = Run(
            run.row,
            run.name,
            run.color,
            stored.drop(columns=[c for c in stored if c.startswith(("distance", "tracking_error"))]),
        )
        names = ["robot1", "robot2", "robot3"]
        for i in range(3):
            np.testing.assert_allclose(
                nsb_figures._distance(stripped, i, names, info), stored[f"distance_{i + 1}"], rtol=1e-9, atol=1e-9
            )
            np.testing.assert_allclose(
                nsb_figures._tracking_error(stripped, i, names, info),
                stored[f"tracking_error_{i + 1}"],
                rtol=1e-9,
                atol=1e-9,
            )


def test_missing_columns_mean_missing_figures_not_a_crash(paper_run, tmp_path):
    rows = load_results(paper_run["out"])
    store = ResultsStore(tmp_path)
    for _, row in rows[rows["scenario"] == "nsb_dynamic"].iterrows():
        frame = pd.read_parquet(paper_run["out"] / "trajectories" / f"{row['run_id']}.parquet")
        keep = ["t_s", "step_ms", "step_status", "robot1_x_m", "robot1_y_m", "robot2_x_m"]  # robot 2 without y
        store.append(row.to_dict(), frame[keep])
    html = reports.render(tmp_path).read_text()
    page = parse(html)
    section = page.sections["nsb / nsb_dynamic (closed loop)"]
    assert "not drawn" not in html
    # paths, distance (from the metadata), tracking error (from the references), the snapshots,
    # the step times (step_ms, which every trajectory has); no mode figure (no mode columns)
    assert section["figures"][:3] == ["Robot paths", "Distance to the nearest obstacle", "Tracking error"]
    assert "Active composite task" not in section["figures"] and "Per-step solve time" in section["figures"]


def test_many_robots_show_the_closest_ones(paper_run):
    rows = load_results(paper_run["out"])
    row = rows[(rows["scenario"] == "nsb_static") & (rows["solver"] == "sur")].iloc[0]
    frame = pd.read_parquet(paper_run["out"] / "trajectories" / f"{row['run_id']}.parquet")
    t = frame["t_s"].to_numpy()
    wide = {"t_s": t}
    closest = {}
    for i in range(12):  # robot i keeps a distance of 1 + |i - 7| m
        wide[f"robot{i + 1}_x_m"] = t + i
        wide[f"robot{i + 1}_y_m"] = t
        wide[f"distance_{i + 1}"] = np.full(len(t), 1.0 + abs(i - 7))
        closest[i] = 1.0 + abs(i - 7)
    run = Run(row.to_dict(), "sur", "C0", pd.DataFrame(wide))
    shown, n = nsb_figures.shown_robots([run], scenario_info("nsb_static"))
    assert n == 12 and shown == sorted(sorted(closest, key=lambda i: (closest[i], i))[:6])
    assert nsb_figures.per_robot_figure([run], scenario_info("nsb_static"), nsb_figures.DISTANCE).count("<svg") == 1


# --- open loop -------------------------------------------------------------------------------


def test_open_loop_sections_compare_backends_over_the_relaxed_solution(combined):
    _, html, page = combined
    encounter = page.sections["nsb / nsb_encounter (open loop)"]
    lotka = page.sections["lotka_volterra / lotka_volterra (open loop)"]
    assert encounter["figures"] == [
        "Robot paths",
        "Distance to the nearest obstacle",
        "Mode trajectories over the relaxed solution",
        "Cost, rounding error and gap",
    ]
    assert lotka["figures"] == [
        "State trajectories",
        "Mode trajectories over the relaxed solution",
        "Cost, rounding error and gap",
    ]
    for section in (encounter, lotka):
        shown = table(section)
        assert {"relaxed_cost", "gap", "eta"} <= set(shown.columns)
        assert list(shown["solver"]) == ["sur", "cia"]
        # cost >= relaxed cost, gap = (cost - relaxed) / |cost|: the table shows the stored numbers
        cost, relaxed, gap = (shown[c].astype(float) for c in ("cost", "relaxed_cost", "gap"))
        assert (cost >= relaxed - 1e-3).all()
        np.testing.assert_allclose(gap, (cost - relaxed) / cost.abs(), atol=2e-3)


def test_lotka_volterra_modes_figure_draws_the_binary_plan_and_the_relaxed_one():
    ((row, frame),) = [
        (r, f) for r, f in open_loop_runs() if r["scenario"] == "lotka_volterra" and r["solver"] == "sur"
    ]
    groups = mode_groups(frame)
    assert [(g.name, g.modes) for g in groups] == [("fishing", ("no_fishing", "fishing"))]
    assert objective_figure([Run(row, "sur", "C0", frame)]).count("<svg") == 1


# --- escaping --------------------------------------------------------------------------------


def test_user_strings_are_escaped_everywhere(combined):
    _, html, page = combined
    assert HOSTILE not in html and HOSTILE_PROBLEM not in html
    assert "<script" not in html and "<img" not in html
    escaped = HOSTILE.replace("<", "&lt;").replace(">", "&gt;")
    assert escaped in html
    # the hostile ok run is compared with logic, so its name is drawn in legends: as glyph paths
    section = page.sections["nsb / nsb_static (closed loop)"]
    assert any(HOSTILE in b for b in section["blocks"])
    for svg in re.findall(r"<svg.*?</svg>", html, re.S):
        assert "alert" not in svg and "script" not in svg.lower() and "<!--" not in svg
    # the failed runs: status error, their error text in the error column
    shown = table(section)
    failed = shown[shown["status"] == "error"]
    assert list(failed["error"]) == [f"RuntimeError: {HOSTILE} exploded"]
    assert f"{HOSTILE_PROBLEM} / {HOSTILE} (closed loop)" in page.sections


@pytest.mark.parametrize("text", [TEX, "_hidden", "a $x$ b", r"back\slash $", HOSTILE])
def test_labels_are_drawn_as_the_text_they_are(text):
    fig, axes = new_figure(1, 1)
    axes[0, 0].plot([0, 1], [0, 1], label=label(text))
    legend = axes[0, 0].legend()
    (entry,) = legend.get_texts()
    shown, is_math = entry._preprocess_math(entry.get_text())  # what matplotlib will draw
    assert (shown, is_math) == (label(text).replace(r"\$", "$"), False)
    assert shown.strip() == text
    assert to_svg(fig).count("<svg") == 1


def test_svg_ids_are_unique_across_figures_and_links_stay_inside_their_figure():
    svgs = []
    for _ in range(2):
        fig, axes = new_figure(1, 2)
        axes[0, 0].plot([0, 1], [0, 1], "o-", label="a")
        axes[0, 1].plot([0, 1], [1, 0], "s--")
        axes[0, 0].legend()
        svgs.append(to_svg(fig))
    ids = [set(re.findall(r'\bid="([^"]+)"', s)) for s in svgs]
    assert ids[0] and not ids[0] & ids[1]
    for svg, own in zip(svgs, ids):
        links = set(re.findall(r'(?:href="|url\()#([^")]+)', svg))
        assert links and links <= own


def _numbers(path_data: str) -> np.ndarray:
    return np.array([float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", path_data)])


def test_svg_is_compacted_without_moving_what_is_drawn(monkeypatch):
    """to_svg keeps every vertex matplotlib draws (to 0.05 pt) and every glyph of the text, in at most
    60 % of matplotlib's bytes: no metadata, indentation, unused ids or bare groups, one command
    letter per polyline."""
    raw = []
    compact = reports.svg.compact
    monkeypatch.setattr(reports.svg, "compact", lambda svg, prefix: compact(raw.append(svg) or svg, prefix))
    rng = np.random.default_rng(1)
    t = np.linspace(0, 10, 400)
    y = np.cumsum(rng.normal(0, 1, 400))
    fig, axes = new_figure(1, 2)
    axes[0, 0].plot(t, y, color="C3")
    axes[0, 0].set_title("robot 1: distance to the nearest obstacle (m)")
    axes[0, 1].plot(t, -y, "--", label="sur")
    axes[0, 1].legend()
    svg = to_svg(fig)
    (original,) = raw
    assert len(svg) <= 0.6 * len(original)

    def line(text: str) -> str:
        (data,) = re.findall(r'<path d="([^"]*)"[^>]*stroke: ?#d62728', text)
        return data

    before, after = _numbers(line(original)), _numbers(line(svg))
    assert len(before) == len(after) > len(t)  # matplotlib's own simplification aside, every vertex
    assert np.abs(before - after).max() <= 0.05 + 1e-9
    assert len(re.findall(r"[A-Za-z]", line(svg))) == 1  # "M" and then only coordinates
    glyphs = re.compile(
        r'<use (?:xlink:)?href="#[^"]*"(?: x="[^"]*")?(?: y="[^"]*")?/>|<use (?:xlink:)?href="#[^"]*" '
        r'transform="translate\([^)]*\)"/>'
    )
    assert len(glyphs.findall(svg)) == len(glyphs.findall(original)) > 40
    assert "<metadata" not in svg and "<g>" not in svg and "xlink" not in svg and "\n" not in svg.strip()


# --- metadata --------------------------------------------------------------------------------


def test_metadata_json_is_shown_and_missing_keys_are_tolerated(paper_run, tmp_path):
    shutil.copytree(paper_run["out"], tmp_path, dirs_exist_ok=True)
    (tmp_path / "trajectories").rename(tmp_path / "no_trajectories")  # the header is what is tested here
    rows = load_results(tmp_path)
    (tmp_path / "metadata.json").write_text(
        json.dumps(
            {
                "command": f"miocp-bench run --out {HOSTILE}",
                "suite": "paper",
                "invocations": [
                    {"command": "miocp-bench run", "started_at": "2026-01-01T00:00:00+00:00", "jobs": 1},
                    {"command": f"miocp-bench run --out {HOSTILE}", "started_at": "2026-01-02T03:04:05+00:00"},
                ],
                "started_at": "2026-01-02T03:04:05+00:00",
                "finished_at": "2026-01-02T03:14:05+00:00",
                "version": "9.9.9",
                "machine": {"cpu": "Test CPU 3000", "cores": 64, "platform": "TestOS", "python": "3.99"},
                "solver_versions": {"casadi": "1.2.3"},
                "jobs": 4,
                "scheduler": "tcp://10.0.0.1:8786",
            }
        )
    )
    html = reports.render(tmp_path).read_text()
    for text in (
        "miocp-bench 9.9.9",
        "Test CPU 3000, 64 cores",
        "casadi 1.2.3",
        "runs on the Dask cluster at tcp://10.0.0.1:8786",  # not "4 runs shared the machine": the workers' machines
        "2026-01-02T03:14:05+00:00",
        "--out &lt;script&gt;",
        "(suite paper)",
        "2 runs into this folder",
        "2026-01-01T00:00:00+00:00, 1 at a time",
    ):
        assert text in html, text
    assert "(rendering)" not in html

    (tmp_path / "metadata.json").write_text(json.dumps({"command": "miocp-bench run", "machine": None}))
    meta = run_metadata(tmp_path, rows)
    assert meta.command == "miocp-bench run" and meta.machine_source == "rendering" and meta.jobs is None
    assert meta.version == "0.1.0" or meta.version == ", ".join(sorted(set(rows["version"])))
    assert meta.started_at == min(rows["started_at"])

    (tmp_path / "metadata.json").write_text("{not json")
    html = reports.render(tmp_path).read_text()
    assert "metadata.json is unreadable" in html and "machine (rendering)" in html


def test_without_metadata_json_the_rendering_machine_is_named_as_such(paper_run, tmp_path):
    shutil.copytree(paper_run["out"], tmp_path, dirs_exist_ok=True)
    (tmp_path / "metadata.json").unlink(missing_ok=True)
    (tmp_path / "trajectories").rename(tmp_path / "no_trajectories")  # the header is what is tested here
    html = reports.render(tmp_path).read_text()
    rows = load_results(tmp_path)
    assert f"runs started</th><td>{min(rows['started_at'])}" in html
    cpu = (
        next(
            (
                line.split(":", 1)[1].strip()
                for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")
            ),
            None,
        )
        if Path("/proc/cpuinfo").exists()
        else None
    )
    assert "machine (rendering)" in html and "not necessarily the one that ran them" in html
    if cpu:
        assert cpu in html
    import casadi

    assert f"casadi {casadi.__version__}" in html


# --- size ------------------------------------------------------------------------------------


def test_a_long_run_with_many_robots_stays_under_5_mb(paper_run, tmp_path):
    """20 000 samples of 10 robots against logic: lines are decimated, step plots drawn at changes."""
    rows = load_results(paper_run["out"])
    rng = np.random.default_rng(0)
    n, robots = 20_000, 10
    t = np.arange(n) * 0.05
    store = ResultsStore(tmp_path)
    for _, row in rows[rows["scenario"] == "nsb_static"].iterrows():
        frame = {"t_s": t, "step_ms": np.ones(n), "step_status": ["ok"] * n}
        for i in range(robots):
            frame[f"robot{i + 1}_x_m"] = np.cumsum(rng.normal(0, 0.05, n))
            frame[f"robot{i + 1}_y_m"] = np.cumsum(rng.normal(0, 0.05, n))
        for i in range(robots):
            mode = (rng.random(n) < 0.01).cumsum() % 2
            frame[f"mode_robot{i + 1}"] = mode.astype(float)
            frame[f"w_robot{i + 1}_A"], frame[f"w_robot{i + 1}_B"] = 1.0 - mode, mode.astype(float)
        for i in range(robots):
            frame[f"distance_{i + 1}"] = 1 + np.abs(np.sin(t / (i + 1))) + rng.normal(0, 0.01, n)
            frame[f"tracking_error_{i + 1}"] = np.abs(rng.normal(0, 0.1, n))
        frame["step_ms"] = rng.lognormal(3, 0.3, n)
        store.append(row.to_dict(), pd.DataFrame(frame))
    path = reports.render(tmp_path)
    assert path.stat().st_size < 5_000_000
    assert "not drawn" not in path.read_text()


def _more_robots(frame: pd.DataFrame, copies: int = 1) -> pd.DataFrame:
    """A paper trajectory with its three robots repeated ``copies`` times, 30 m further up each
    time (positions, modes, distance, tracking error): a section of 3 (copies + 1) robots."""
    frame = frame.copy()
    for c in range(1, copies + 1):
        for i in range(1, 4):
            j = 3 * c + i
            frame[f"robot{j}_x_m"] = frame[f"robot{i}_x_m"]
            frame[f"robot{j}_y_m"] = frame[f"robot{i}_y_m"] + 30.0 * c
            frame[f"mode_robot{j}"] = frame[f"mode_robot{i}"]
            for mode in ("A", "B"):
                frame[f"w_robot{j}_{mode}"] = frame[f"w_robot{i}_{mode}"]
            frame[f"distance_{j}"] = frame[f"distance_{i}"] + 0.5 * c
            frame[f"tracking_error_{j}"] = frame[f"tracking_error_{i}"]
    return frame


def test_many_robots_draw_the_baseline_once_for_two_solvers(paper_run, tmp_path):
    """With more than PAIRED_MAX_ROBOTS robots, two solvers and logic share one block: logic's
    robots are drawn once, not once per solver, and the block's figures take at most 75 % of
    the bytes of the paper's layout (a block per solver) for the same runs. Three robots keep
    the paper's layout."""
    rows = load_results(paper_run["out"])
    static = rows[rows["scenario"] == "nsb_static"]
    frames = {
        r["solver"]: pd.read_parquet(paper_run["out"] / "trajectories" / f"{r['run_id']}.parquet")
        for _, r in static.iterrows()
    }
    sur = static[static["solver"] == "sur"].iloc[0].to_dict()
    three = load_runs(static, paper_run["out"]) + [Run(dict(sur, solver="cia"), "cia", "C2", frames["sur"])]
    assert [[r.name for r in pair] for pair in nsb_sections.comparisons([three[0], three[2]], three[1])] == [
        ["sur", "logic"],
        ["cia", "logic"],
    ]

    store = ResultsStore(tmp_path)
    for _, row in static.iterrows():
        store.append(row.to_dict(), _more_robots(frames[row["solver"]]))
    store.append(dict(sur, solver="cia", run_id="many-cia"), _more_robots(frames["sur"]))
    html = reports.render(tmp_path).read_text()
    section = parse(html).sections["nsb / nsb_static (closed loop)"]
    assert section["blocks"] == ["sur, cia vs logic", "Solve time per step, all runs"]
    assert section["figures"] == [
        "Robot paths",
        "Distance to the nearest obstacle",
        "Tracking error",
        "Active composite task",
        "Per-step solve time",
    ]
    assert "not drawn" not in html

    runs = {r.solver: r for r in load_runs(load_results(tmp_path), tmp_path)}
    info = scenario_info("nsb_static")
    draws = (
        lambda rs: nsb_figures.paths_figure(rs, info),
        lambda rs: nsb_figures.per_robot_figure(rs, info, nsb_figures.DISTANCE),
        lambda rs: nsb_figures.per_robot_figure(rs, info, nsb_figures.TRACKING),
        lambda rs: nsb_figures.modes_figure(rs, info),
    )
    shared = sum(len(draw([runs["sur"], runs["cia"], runs["logic"]])) for draw in draws)
    paired = sum(len(draw([runs[s], runs["logic"]])) for draw in draws for s in ("sur", "cia"))
    assert shared <= 0.75 * paired


# --- helpers: decimation, step changes, mode groups --------------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=3000), st.integers(8, 400))
def test_decimate_keeps_ends_and_extremes(values, max_points):
    y = np.array(values)
    keep = decimate(y, max_points)
    assert (np.diff(keep) > 0).all() and keep[0] == 0 and keep[-1] == len(y) - 1
    if len(y) <= max_points:
        assert len(keep) == len(y)
    else:
        assert len(keep) <= max_points + 2
        assert y[keep].min() == y.min() and y[keep].max() == y.max()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 3), min_size=1, max_size=400))
def test_step_plot_through_the_changes_is_the_series(values):
    y = np.array(values, float)
    keep = changes(y)
    # the step function (where="post") through the kept points, evaluated at every index
    held = y[keep][np.searchsorted(keep, np.arange(len(y)), side="right") - 1]
    np.testing.assert_array_equal(held, y)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=200), st.floats(0.01, 10.0))
def test_active_spans_cover_exactly_the_active_intervals(active, dt_s):
    t = np.arange(len(active) + 1) * dt_s
    w = np.append(np.array(active, float), np.nan)  # the trajectory's last row holds no mode
    covered = np.zeros(len(active), bool)
    for start, duration in active_spans(t, w):
        assert duration > 0
        covered[(t[:-1] >= start - 1e-9) & (t[:-1] < start + duration - 1e-9)] = True
    np.testing.assert_array_equal(covered, active)
    # maximal runs: no two spans touch
    spans = active_spans(t, w)
    assert all(a[0] + a[1] < b[0] - 1e-12 for a, b in zip(spans, spans[1:]))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from(["robot", "tank", "r"]), st.integers(1, 120)), min_size=1, max_size=12, unique=True
    ),
    st.lists(st.text("ABCxyz_", min_size=1, max_size=6), min_size=1, max_size=6, unique=True),
)
def test_mode_groups_are_read_back_from_the_column_names(groups, modes):
    names = [f"{a}{b}" for a, b in groups]  # prefixes of each other, e.g. robot1 and robot12
    columns = {"t_s": [0.0]}
    columns.update({f"mode_{name}": [0.0] for name in names})
    for name in names:
        for mode in modes:
            columns[f"w_{name}_{mode}"] = [1.0]
            columns[f"w_rel_{name}_{mode}"] = [0.5]
    frame = pd.DataFrame(columns)
    assert [(g.name, g.modes) for g in mode_groups(frame)] == [(n, tuple(modes)) for n in names]


# --- pytest-benchmark page ---------------------------------------------------------------------

BENCH_FILE = textwrap.dedent("""
    import time
    import pytest

    @pytest.mark.parametrize("n", [1, 3])
    def test_sleep(benchmark, n):
        benchmark.extra_info.update(cost=0.5 * n, switches=n, max_violation=0.0, status="ok", note="<b>bold</b>")
        benchmark.pedantic(time.sleep, args=(n * 1e-3,), rounds=3, iterations=1)

    def test_plain(benchmark):
        benchmark.extra_info["iterations"] = 7  # a solver's own count: not pytest-benchmark's iterations
        benchmark(sum, range(100))
""")


@pytest.fixture(scope="module")
def bench_json(tmp_path_factory) -> Path:
    """A real pytest-benchmark JSON file from a tiny benchmark module."""
    folder = tmp_path_factory.mktemp("bench")
    (folder / "test_tiny_bench.py").write_text(BENCH_FILE)
    out = folder / "bench.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            str(folder),
            "--benchmark-enable",
            "--benchmark-only",
            "--benchmark-json",
            str(out),
            "--rootdir",
            str(folder),
            "-c",
            "/dev/null",
            "-p",
            "no:xdist",
        ],
        capture_output=True,
        text=True,
        cwd=folder,
        timeout=300,
        env={k: v for k, v in os.environ.items() if not k.startswith("PYTEST_XDIST")},
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def test_pytest_benchmark_page_lists_every_benchmark_with_its_stats_and_extra_info(bench_json, tmp_path):
    data = json.loads(bench_json.read_text())
    path = reports.render_pytest_benchmark(bench_json, tmp_path / "bench.html")
    html = path.read_text()
    page = parse(html)
    shown = table(page.sections["Benchmarks"])
    assert list(shown["name"]) == [b["name"] for b in data["benchmarks"]]
    assert list(shown.columns[:13]) == [  # the run's quality next to its name, then the times
        "name",
        "params",
        "status",
        "cost",
        "switches",
        "max_violation",
        "mean_ms",
        "min_ms",
        "max_ms",
        "stddev_ms",
        "median_ms",
        "rounds",
        "iterations",
    ]
    for (_, cells), bench in zip(shown.iterrows(), data["benchmarks"]):
        for key in ("mean", "min", "max", "stddev"):
            assert float(cells[f"{key}_ms"]) == pytest.approx(1e3 * bench["stats"][key], rel=1e-3)
        assert int(cells["rounds"]) == bench["stats"]["rounds"]
        extra = bench["extra_info"]
        if "cost" in extra:
            assert float(cells["cost"]) == extra["cost"] and int(cells["switches"]) == extra["switches"]
            assert cells["params"] == f"n={bench['params']['n']}"
    plain = shown[shown["name"] == "test_plain"].iloc[0]
    assert plain["extra_info.iterations"] == "7" and plain["iterations"] == str(
        next(b for b in data["benchmarks"] if b["name"] == "test_plain")["stats"]["iterations"]
    )
    assert "<b>bold</b>" not in html and "&lt;b&gt;bold&lt;/b&gt;" in html
    machine = data["machine_info"]
    assert machine["node"] in html and machine["cpu"]["brand_raw"] in html
    assert page.svg_count == 1 and "<script" not in html


def test_pytest_benchmark_rows_that_are_not_ok_are_shaded(tmp_path):
    stats = {"min": 1e-3, "max": 2e-3, "mean": 1.5e-3, "stddev": 1e-4, "median": 1.5e-3, "rounds": 3, "iterations": 1}
    benchmarks = [
        {"name": f"test_{status}", "fullname": f"t::test_{status}", "stats": stats, "extra_info": {"status": status}}
        for status in ("ok", "limit", "timeout")
    ]
    source = tmp_path / "bench.json"
    source.write_text(json.dumps({"benchmarks": benchmarks}))
    html = reports.render_pytest_benchmark(source, tmp_path / "bench.html").read_text()
    assert '<tr class="status-limit">' in html and '<tr class="status-timeout">' in html
    assert '<tr class="status-ok">' in html  # shaded by the stylesheet only where not ok


def test_pytest_benchmark_page_refuses_a_file_that_is_not_one(tmp_path):
    with pytest.raises(reports.ReportError, match="no such file"):
        reports.render_pytest_benchmark(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("[1, 2")
    with pytest.raises(reports.ReportError, match="not a pytest-benchmark JSON"):
        reports.render_pytest_benchmark(tmp_path / "bad.json")
    (tmp_path / "results.json").write_text(json.dumps({"rows": []}))
    with pytest.raises(reports.ReportError, match="benchmarks"):
        reports.render_pytest_benchmark(tmp_path / "results.json")
    (tmp_path / "empty.json").write_text(json.dumps({"benchmarks": []}))
    assert reports.render_pytest_benchmark(tmp_path / "empty.json").read_text().count("<svg") == 0


def test_cli_renders_a_pytest_benchmark_file_and_refuses_bad_use(bench_json, tmp_path):
    from tests_helpers import run_cli

    out = tmp_path / "bench.html"
    proc = run_cli("report", "--from-pytest-benchmark", str(bench_json), "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    html = out.read_text()
    assert "test_sleep" in html and "test_plain" in html and "&lt;b&gt;bold&lt;/b&gt;" in html
    proc = run_cli("report", str(tmp_path), "--from-pytest-benchmark", str(bench_json))
    assert proc.returncode == 2 and "not both" in proc.stderr
    proc = run_cli("report", "--from-pytest-benchmark", str(tmp_path / "missing.json"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "missing.json" in proc.stderr
