"""The defaults study (``python -m tools.defaults_study``): its summary on rows with known answers,
and a tiny run end to end whose table is made of the rows it ran (written beside it as CSV)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import closed_loop
from formulations.library.random_switched import random_switched
from tools.defaults_study import distribution, interleaved, main, markdown, per_problem

FASTEST_CASES = pd.DataFrame(
    [
        ("a", "sur", "ok", 10.0),
        ("a", "sur[nlp=fatrop]", "ok", 8.0),
        ("a", "sur[nlp=ipopt]", "ok", 20.0),
        ("b", "sur", "limit", 5.0),
        ("b", "sur[nlp=fatrop]", "limit", 4.0),
        ("b", "sur[nlp=ipopt]", "ok", 30.0),
        ("c", "sur", "ok", 40.0),
        ("c", "sur[nlp=fatrop]", "ok", 20.0),
        ("c", "sur[nlp=ipopt]", "error", math.inf),
        ("d", "sur", "skipped", math.nan),
    ],
    columns=["problem", "config", "status", "mean_step_ms"],
).assign(family="random_switched", nlp="fatrop", message=["", "", "", "", "", "", "", "", "", "why not"])


def test_the_summary_of_rows_with_known_answers():
    table = per_problem(FASTEST_CASES).set_index("problem")
    assert list(table.index) == ["a", "b", "c"]  # d did not run
    assert table.loc["a", "fastest"] == "sur[nlp=fatrop]" and table.loc["a", "ratio"] == pytest.approx(1.25)
    assert table.loc["b", "fastest"] == "sur[nlp=ipopt]" and math.isnan(table.loc["b", "ratio"])  # a limit default
    assert table.loc["c", "fastest"] == "sur[nlp=fatrop]" and table.loc["c", "ratio"] == pytest.approx(2.0)
    assert list(table["default_failed_other_converged"]) == [False, True, False]
    lines = distribution(per_problem(FASTEST_CASES))
    assert lines[0] == "- problems: 3; the default converged on 2"
    assert lines[1] == "- default within 1.5x of the fastest converged configuration: 1 of 2 (50%)"
    assert lines[2] == "- worst ratios: `c` 2.00 (`sur[nlp=fatrop]`), `a` 1.25 (`sur[nlp=fatrop]`)"
    assert lines[3].endswith(": 1: `b` (limit)")
    text = markdown(FASTEST_CASES, "python -m tools.defaults_study", steps=3, rounds=1)
    assert "| `b` | random_switched | limit | fatrop | 5 | — | `sur[nlp=ipopt]` | 30 | — |" in text
    assert "| `d` |" not in text and "Not run: `d` (why not)." in text


def test_interleaved_rounds_keep_the_best_time_drop_slow_configurations_but_not_the_kept_ones():
    times = {"fast": [5.0, 3.0, 4.0], "slow": [20.0, 1.0, 1.0], "default": [30.0, 9.0, 12.0]}
    calls = {name: 0 for name in times}

    def run(name):
        calls[name] += 1
        return times[name][calls[name] - 1], {"status": "ok", "round": calls[name]}

    best, quality = interleaved({name: name for name in times}, run, rounds=3, keep={"default"})
    assert calls == {"fast": 3, "slow": 1, "default": 3}  # slow: 20 > 2 x 5 after round 1, never again
    assert best == {"fast": 3.0, "slow": 20.0, "default": 9.0}
    assert quality["default"]["round"] == 3 and quality["slow"]["round"] == 1


def _table_lines(text: str) -> dict[str, list[str]]:
    """The per-problem rows of the document's table, by problem, as lists of cells."""
    out = {}
    for line in text.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            out[cells[0].strip("`")] = cells
    return out


def test_a_tiny_run_writes_the_table_of_the_rows_it_ran(tmp_path, capsys):
    out = tmp_path / "study.md"
    args = [
        "--instances",
        "2",
        "--steps",
        "3",
        "--jit",
        "off",
        "--library",
        "double_integrator_min_time",
        "--no-vehicle",
    ]
    assert main([*args, "--rounds", "1", "--n-intervals", "8", "--out", str(out)]) == 0
    text, rows = out.read_text(), pd.read_csv(out.with_suffix(".csv"))
    assert text in capsys.readouterr().out
    labels = ["random_switched[n_intervals=8,seed=0]", "random_switched[n_intervals=8,seed=1]"]
    assert list(rows["problem"].unique()) == [*labels, "double_integrator_min_time"]
    assert list(rows[rows["problem"] == "double_integrator_min_time"]["status"]) == ["skipped"]
    assert "Not run: `double_integrator_min_time` (free end time: open loop only)." in text
    rows = rows[rows["status"] != "skipped"]
    assert sorted(set(rows["config"])) == ["sur", "sur[nlp=fatrop]", "sur[nlp=ipopt]"]  # jit off: no jit=off twins
    for seed, label in enumerate(labels):
        problem = random_switched(seed=seed, n_intervals=8)
        mine = rows[rows["problem"] == label]
        assert (mine["nx"] == problem.nx).all() and (mine["nw"] == problem.nw).all() and (mine["N"] == 8).all()
        assert (mine["n_steps"] == 3).all() and (mine["mean_step_ms"] > 0).all()
        # the row is the closed loop it says: the same run again gives its cost
        again = closed_loop(problem, solvers.create("sur", nlp="ipopt").compile(problem), t_final_s=3 * problem.dt_s)
        ipopt = mine[mine["config"] == "sur[nlp=ipopt]"].iloc[0]
        assert ipopt["cost"] == pytest.approx(metrics(problem, again)["cost"], rel=1e-9)
    table = _table_lines(text)
    assert set(table) == set(labels)
    for label, cells in table.items():
        mine = rows[rows["problem"] == label].set_index("config")
        default = mine.loc["sur"]
        assert cells[2] == default["status"] and cells[3] == default["nlp"]
        assert cells[4] == f"{default['mean_step_ms']:.3g}" and cells[5] == f"{default['compile_s']:.3g}"
        ok = mine[mine["status"] == "ok"]["mean_step_ms"]
        assert cells[6] == f"`{ok.idxmin()}`" and cells[7] == f"{ok.min():.3g}"
        ratio = default["mean_step_ms"] / ok.min()
        assert cells[8] == (f"{ratio:.2f}" if default["status"] == "ok" else "—")
    rated = [
        rows[(rows["problem"] == p) & (rows["config"] == "sur")]["mean_step_ms"].iloc[0]
        / rows[(rows["problem"] == p) & (rows["status"] == "ok")]["mean_step_ms"].min()
        for p in labels
        if (rows[(rows["problem"] == p) & (rows["config"] == "sur")]["status"] == "ok").all()
    ]
    within = int(np.sum(np.array(rated) <= 1.5))
    assert f"configuration: {within} of {len(rated)}" in text


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--configs", "sur[nlp=ipopt],sur"], "--configs"),
        (["--configs", "sur,sur[nlp=nonsense]"], "--configs"),
        (["--configs", "sur,sur[nlp=ipopt"], "--configs"),
        (["--library", "no_such_problem"], "--library"),
        (["--instances", "-1"], "--instances"),
        (["--steps", "0"], "--steps"),
        (["--instances", "0", "--library", "none", "--no-vehicle"], "nothing to run"),
    ],
)
def test_bad_options_exit_2_naming_them(argv, word, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path / "x.md")])
    assert exc.value.code == 2
    assert word in capsys.readouterr().err
    assert not (tmp_path / "x.md").exists()
