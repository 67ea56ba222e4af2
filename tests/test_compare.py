"""benchmark.compare against hand computations: ratios, profiles, summaries, seed statistics,
paired tests, thresholds and regressions on small tables written out here."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from benchmark.analysis.statistics import (
    Threshold,
    benchmark_json_regressions,
    config_label,
    paired_test,
    parse_threshold,
    performance_ratios,
    profile,
    regressions,
    seed_statistics,
    shifted_geometric_mean,
    summary,
    unmatched,
    with_keys,
)
from benchmark.store.storage import normalise

INF = math.inf
BNB, CIA, SUR = "bnb[warm=true]", "cia[method=milp,tol=1e-12]", "sur"
OPTIONS = {"bnb": '{"warm": true}', "cia": '{"method": "milp", "tol": 1e-12}', "sur": "{}"}
I0, I1, I2, I3 = (f"p/s/open_loop/{seed}" for seed in range(4))


def run(solver, seed, status, cost, solve_s, switches=None, max_violation=None, mean_step_ms=1.0, **more):
    return {
        "problem": "p",
        "scenario": "s",
        "scenario_options": "{}",
        "solver": solver,
        "options": OPTIONS.get(solver, "{}"),
        "mode": "open_loop",
        "status": status,
        "cost": cost,
        "switches": switches,
        "max_violation": max_violation,
        "mean_step_ms": mean_step_ms,
        "solve_s": solve_s,
        "seed": seed,
        "run_id": f"{solver}-{seed}-{more.get('mode', 'open_loop')}",
        **more,
    }


NAN = math.nan
ROWS = normalise(
    pd.DataFrame(
        [
            # seed 0: all ok
            run("bnb", 0, "ok", 10.0, 2.0, 2, 0.0),
            run("cia", 0, "ok", 12.0, 1.0, 4, 0.3),
            run("sur", 0, "ok", 15.0, 0.5, 6, 0.0),
            # seed 1: bnb and cia tie on cost, sur fails
            run("bnb", 1, "ok", 8.0, 4.0, 3, 0.1),
            run("cia", 1, "ok", 8.0, 2.0, 3, 0.0),
            run("sur", 1, "error", NAN, 0.1),
            # seed 2: nobody ok (bnb times out with a cost)
            run("bnb", 2, "timeout", 20.0, 10.0, 9, 0.5),
            run("cia", 2, "error", NAN, 0.2),
            run("sur", 2, "infeasible", NAN, 0.3),
            # seed 3: negative costs, cia has no run
            run("bnb", 3, "ok", -4.0, 3.0, 1, 0.2),
            run("sur", 3, "ok", -2.0, 1.5, 5, 0.4),
        ]
    )
)


def test_config_label_sorts_keys_and_writes_booleans_lower_case():
    assert config_label("cia", '{"tol": 1e-12, "method": "milp"}') == "cia[method=milp,tol=1e-12]"
    assert config_label("bnb", {"warm": True, "depth": 3, "cold": False}) == "bnb[cold=false,depth=3,warm=true]"
    assert config_label("sur", "{}") == "sur"
    assert config_label("sur", "") == "sur"
    assert config_label("sur", math.nan) == "sur"
    with pytest.raises(ValueError, match="not JSON"):
        config_label("sur", "{warm")


def test_with_keys_adds_instance_and_config_without_changing_the_rows():
    keyed = with_keys(ROWS)
    assert list(keyed["instance"][:3]) == [I0, I0, I0]
    assert list(keyed["config"][:3]) == [BNB, CIA, SUR]
    assert "instance" not in ROWS.columns
    with_options = ROWS.iloc[:1].assign(scenario_options='{"n_intervals": 20}')
    assert with_keys(with_options)["instance"].iloc[0] == "p/s[n_intervals=20]/open_loop/0"


def _by_instance(ratios: dict[str, list[float]]) -> pd.DataFrame:
    """Expected ratios: a column per configuration, a row per instance I0..I3 of ROWS."""
    return pd.DataFrame(ratios, index=pd.Index([I0, I1, I2, I3], name="instance"))


def test_cost_ratios_by_hand():
    expected = _by_instance(
        {
            # seed 0: best 10 -> 10/10, 1 + (12 - 10)/10, 1 + (15 - 10)/10
            # seed 1: best 8 (tie) -> 1, 1, sur error
            # seed 2: nobody ok -> inf everywhere
            # seed 3: best -4, |best| = 4 -> bnb 1, cia missing, sur 1 + (-2 + 4)/4
            BNB: [1.0, 1.0, INF, 1.0],
            CIA: [1.2, 1.0, INF, INF],
            SUR: [1.5, INF, INF, 1.5],
        }
    )
    ratios = performance_ratios(ROWS, "cost")
    pd.testing.assert_frame_equal(ratios, expected, check_names=False)
    assert ratios.index.name == "instance" and ratios.columns.name == "config"


def test_time_ratios_by_hand():
    expected = _by_instance(
        {
            # seed 0: min 0.5 -> 2/0.5, 1/0.5, 0.5/0.5
            # seed 1: ok runs 4 and 2 -> 4/2, 2/2, sur error
            # seed 2: nobody ok; seed 3: ok runs 3 and 1.5 -> 3/1.5, missing, 1.5/1.5
            BNB: [4.0, 2.0, INF, 2.0],
            CIA: [2.0, 1.0, INF, INF],
            SUR: [1.0, INF, INF, 1.0],
        }
    )
    pd.testing.assert_frame_equal(performance_ratios(ROWS, "time"), expected, check_names=False)


def test_time_ratio_of_a_zero_time_is_floored():
    rows = normalise(pd.DataFrame([run("bnb", 0, "ok", 1.0, 0.0), run("cia", 0, "ok", 1.0, 2e-9)]))
    ratios = performance_ratios(rows, "time")
    assert ratios.loc[I0, BNB] == 1.0 and ratios.loc[I0, CIA] == pytest.approx(2.0)  # 2e-9 / 1e-9


def test_ratios_reject_several_runs_of_a_config_on_an_instance_and_unknown_metrics():
    twice = pd.concat([ROWS, ROWS.iloc[[0]].assign(run_id="again")], ignore_index=True)
    with pytest.raises(ValueError, match=r"instance 'p/s/open_loop/0', config 'bnb\[warm=true\]': 2 runs"):
        performance_ratios(twice, "cost")
    with pytest.raises(ValueError, match="'speed'"):
        performance_ratios(ROWS, "speed")


def _rows_of(frame: pd.DataFrame) -> list[tuple]:
    return [(m, c, t, f) for m, c, t, f in frame.itertuples(index=False)]


def test_cost_profile_by_hand():
    got = profile(performance_ratios(ROWS, "cost"), "cost")
    assert list(got.columns) == ["metric", "config", "tau", "fraction"]
    assert _rows_of(got) == [
        ("cost", BNB, 1.0, 0.75),  # ratios 1, 1, inf, 1: three of four at 1
        ("cost", CIA, 1.0, 0.25),  # ratios 1.2, 1, inf, inf
        ("cost", CIA, 1.2, 0.5),
        ("cost", SUR, 1.0, 0.0),  # ratios 1.5, inf, inf, 1.5: best nowhere, yet a tau = 1 row
        ("cost", SUR, 1.5, 0.5),
    ]


def test_time_profile_by_hand():
    got = profile(performance_ratios(ROWS, "time"), "time")
    assert _rows_of(got) == [
        ("time", BNB, 1.0, 0.0),  # ratios 4, 2, inf, 2
        ("time", BNB, 2.0, 0.5),
        ("time", BNB, 4.0, 0.75),
        ("time", CIA, 1.0, 0.25),  # ratios 2, 1, inf, inf
        ("time", CIA, 2.0, 0.5),
        ("time", SUR, 1.0, 0.5),  # ratios 1, inf, inf, 1
    ]


def test_profile_rejects_ratios_below_one():
    with pytest.raises(ValueError, match="below 1"):
        profile(pd.DataFrame({"a": [0.5, 1.0]}), "cost")


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 6).flatmap(
        lambda n: st.lists(
            st.lists(st.one_of(st.floats(1.0, 50.0), st.just(1.0), st.just(INF)), min_size=n, max_size=n),
            min_size=1,
            max_size=4,
        )
    )
)
def test_profile_is_a_step_function_of_the_direct_counts(columns):
    ratios = pd.DataFrame({f"c{i}": values for i, values in enumerate(columns)})
    n = len(ratios)
    got = profile(ratios, "time")
    assert list(got["config"].unique()) == sorted(ratios.columns)
    for config, steps in got.groupby("config"):
        r = ratios[config].to_numpy()
        taus, fractions = steps["tau"].to_numpy(), steps["fraction"].to_numpy()
        assert taus[0] == 1.0 and np.all(np.diff(taus) > 0)
        assert np.all(np.diff(fractions) >= 0)
        assert fractions[-1] == np.isfinite(r).sum() / n
        assert set(taus) == {1.0} | set(r[np.isfinite(r)])
        for tau, fraction in zip(taus, fractions):
            assert fraction == sum(v <= tau for v in r) / n


def test_shifted_geometric_mean_by_hand():
    # (1 + 1) * (3 + 1) * (7 + 1) = 64, cube root 4, minus the shift 1
    assert shifted_geometric_mean([1.0, 3.0, 7.0, NAN, INF]) == pytest.approx(3.0)
    # shift 10: sqrt((0 + 10) * (30 + 10)) - 10 = 20 - 10
    assert shifted_geometric_mean(np.array([0.0, 30.0]), shift=10.0) == pytest.approx(10.0)
    assert math.isnan(shifted_geometric_mean([NAN]))
    assert shifted_geometric_mean(pd.Series([2, None], dtype="Int64")) == pytest.approx(2.0)


def test_summary_counts_statistics_and_virtual_best():
    table = summary(ROWS, shift_s=1.0).set_index("config")
    assert list(table.index) == [BNB, CIA, SUR, "virtual best"]
    assert table.attrs["shift_s"] == 1.0
    counts = table[["instances", "ok", "limit", "timeout", "infeasible", "error"]]
    assert counts.loc[BNB].tolist() == [4, 3, 0, 1, 0, 0]
    assert counts.loc[CIA].tolist() == [3, 2, 0, 0, 0, 1]  # no run on seed 3
    assert counts.loc[SUR].tolist() == [4, 2, 0, 0, 1, 1]
    assert counts.loc["virtual best"].tolist() == [4, 3, 0, 0, 0, 0]  # seeds 0, 1, 3 have an ok run
    # solve_s of all runs, shift 1: bnb 2, 4, 10, 3 -> (3 * 5 * 11 * 4) ** (1/4) - 1
    assert table.loc[BNB, "sgm_solve_s"] == pytest.approx(660 ** (1 / 4) - 1)
    assert table.loc[CIA, "sgm_solve_s"] == pytest.approx((2 * 3 * 1.2) ** (1 / 3) - 1)  # 1, 2, 0.2
    assert table.loc[SUR, "sgm_solve_s"] == pytest.approx((1.5 * 1.1 * 1.3 * 2.5) ** (1 / 4) - 1)
    # virtual best: fastest ok run per instance 0.5 (sur), 2 (cia), 1.5 (sur)
    assert table.loc["virtual best", "sgm_solve_s"] == pytest.approx((1.5 * 3 * 2.5) ** (1 / 3) - 1)
    # ok costs, linear quartiles: bnb -4, 8, 10: q25 = -4 + 0.5 * 12 = 2, q75 = 8 + 0.5 * 2 = 9
    assert (table.loc[BNB, "cost_median"], table.loc[BNB, "cost_iqr"]) == (8.0, 7.0)
    assert (table.loc[CIA, "cost_median"], table.loc[CIA, "cost_iqr"]) == (10.0, 2.0)  # 8, 12: 11 - 9
    # sur -2, 15: q25 = -2 + 0.25 * 17 = 2.25, q75 = -2 + 0.75 * 17 = 10.75
    assert (table.loc[SUR, "cost_median"], table.loc[SUR, "cost_iqr"]) == (6.5, 8.5)
    # bnb's ok switches 2, 3, 1 and violations 0, 0.1, 0.2 (the timed-out run's are not counted)
    assert (table.loc[BNB, "switches_median"], table.loc[BNB, "switches_iqr"]) == (2.0, 1.0)
    assert table.loc[BNB, "max_violation_median"] == pytest.approx(0.1)
    assert table.loc[BNB, "max_violation_iqr"] == pytest.approx(0.1)
    # virtual best: cheapest ok run per instance, bnb on all three (the seed 1 tie goes to bnb by name)
    assert (table.loc["virtual best", "cost_median"], table.loc["virtual best", "cost_iqr"]) == (8.0, 7.0)
    assert table.loc["virtual best", "switches_median"] == 2.0  # 2, 3, 1
    # wins: bnb seeds 0, 1 (tie), 3; cia seed 1 (tie); sur none
    assert table["wins"].iloc[:3].tolist() == [3.0, 1.0, 0.0]
    assert math.isnan(table.loc["virtual best", "wins"])


SEEDED = normalise(
    pd.DataFrame(
        [
            run("bnb", seed, "ok", cost, 1.0, mean_step_ms=ms)
            for seed, cost, ms in zip(range(7), [5, 1, 4, 2, 3, 9, 6], [2] * 7)
        ]
        + [run("cia", 0, "ok", 7.0, 1.0, switches=3, mean_step_ms=4.0)]
        + [run("cia", 1, "error", NAN, 1.0, mean_step_ms=8.0)]
    )
)


def test_seed_statistics_with_one_run_and_several():
    got = seed_statistics(SEEDED, n_resamples=500, seed=3).set_index("config")
    assert got.loc[BNB, "runs"] == 7 and got.loc[CIA, "runs"] == 2
    # cia: one ok run, so its interval is the point itself; mean_step_ms over both runs (4, 8)
    assert got.loc[CIA, ["cost_median", "cost_low", "cost_high"]].tolist() == [7.0, 7.0, 7.0]
    assert got.loc[CIA, ["switches_median", "switches_low", "switches_high"]].tolist() == [3.0, 3.0, 3.0]
    assert got.loc[CIA, "mean_step_ms_median"] == 6.0
    assert got.loc[CIA, "mean_step_ms_low"] <= 6.0 <= got.loc[CIA, "mean_step_ms_high"]
    # bnb: costs 1..6 and 9, median 4; bootstrap medians lie within the data
    assert got.loc[BNB, "cost_median"] == 4.0
    assert 1.0 <= got.loc[BNB, "cost_low"] <= 4.0 <= got.loc[BNB, "cost_high"] <= 9.0
    assert got.loc[BNB, "cost_low"] < got.loc[BNB, "cost_high"]
    assert math.isnan(got.loc[BNB, "switches_median"])  # no values: NaN, not an error
    assert got.loc[BNB, ["mean_step_ms_low", "mean_step_ms_high"]].tolist() == [2.0, 2.0]  # all equal
    again = seed_statistics(SEEDED, n_resamples=500, seed=3).set_index("config")
    pd.testing.assert_frame_equal(got, again)
    assert list(got.reset_index().columns[:4]) == ["config", "scenario", "mode", "runs"]


def _pairs_rows():
    a = [3.0, 1.0, 4.0, 1.5, 5.0, 9.0, 2.0]
    b = [3.5, 0.0, 6.0, 2.5, 5.5, 12.0, 2.0]
    rows = [run("bnb", s, "ok", c, 1.0) for s, c in enumerate(a)] + [
        run("cia", s, "ok", c, 1.0) for s, c in enumerate(b)
    ]
    rows.append(run("bnb", 7, "ok", 1.0, 1.0))  # cia failed on seed 7: not a pair
    rows.append(run("cia", 7, "timeout", 0.5, 1.0))
    rows.append(run("bnb", 0, "ok", 1.0, 1.0, mode="closed_loop"))  # a single pair in closed loop
    rows.append(run("cia", 0, "ok", 2.0, 1.0, mode="closed_loop"))
    return normalise(pd.DataFrame(rows)), np.array(b) - np.array(a)


def test_paired_test_matches_a_direct_wilcoxon_call():
    rows, differences = _pairs_rows()
    got = paired_test(rows, BNB, CIA).set_index("mode")
    direct = stats.wilcoxon(differences)
    assert got.loc["open_loop", "pairs"] == 7
    assert got.loc["open_loop", "median_difference"] == float(np.median(differences))  # 0.5
    assert got.loc["open_loop", "median_difference"] == 0.5
    assert got.loc["open_loop", "statistic"] == pytest.approx(direct.statistic)
    assert got.loc["open_loop", "p_value"] == pytest.approx(direct.pvalue)
    assert got.loc["closed_loop", "pairs"] == 1 and got.loc["closed_loop", "median_difference"] == 1.0
    assert math.isnan(got.loc["closed_loop", "statistic"]) and math.isnan(got.loc["closed_loop", "p_value"])
    same = paired_test(rows.assign(cost=1.0), BNB, CIA).set_index("mode")
    assert math.isnan(same.loc["open_loop", "p_value"])  # all differences zero
    with pytest.raises(ValueError, match=r"no configuration 'nope' in the rows; present: bnb\[warm=true\], cia\["):
        paired_test(rows, BNB, "nope")


def test_parse_threshold_good_inputs():
    assert parse_threshold("cost:+1%") == Threshold("cost", 0.01, True)
    assert parse_threshold("mean_step_ms:+20%") == Threshold("mean_step_ms", 0.2, True)
    assert parse_threshold("switches:+0") == Threshold("switches", 0.0, False)
    assert parse_threshold(" solve_s : +0.5 ") == Threshold("solve_s", 0.5, False)
    assert parse_threshold("mean:+10%", allowed=("mean", "median")) == Threshold("mean", 0.1, True)
    assert str(parse_threshold("cost:+1%")) == "cost:+1%"


@pytest.mark.parametrize("text", ["cost", "cost:", "cost:+", "cost:+x%", "cost:-1%", "cost:+1%%", ":+1", "cost:+1 %s"])
def test_parse_threshold_malformed(text):
    with pytest.raises(ValueError, match="expected METRIC") as error:
        parse_threshold(text)
    assert repr(text) in str(error.value) and "\n" not in str(error.value)


def test_parse_threshold_unknown_metric():
    with pytest.raises(ValueError, match="unknown metric 'speed'"):
        parse_threshold("speed:+1%")
    with pytest.raises(ValueError, match="unknown metric 'cost'"):
        parse_threshold("cost:+1%", allowed=("mean",))


REGRESSION_ROWS = normalise(
    pd.DataFrame([run(solver, seed, "ok", 2.0 + seed, 1.0) for solver in ("bnb", "sur") for seed in range(3)])
)


def test_regressions_of_a_frame_with_itself_and_of_five_percent_more_cost():
    assert regressions(REGRESSION_ROWS, REGRESSION_ROWS, ["cost:+0", "mean_step_ms:+0%"]) == []
    worse = REGRESSION_ROWS.assign(cost=REGRESSION_ROWS["cost"] * 1.05)
    lines = regressions(REGRESSION_ROWS, worse, ["cost:+1%"])
    assert len(lines) == 6  # one per instance and configuration
    assert lines[0] == f"{I0} {BNB}: cost 2 -> 2.1 (+5 %, limit +1 %)"
    assert regressions(REGRESSION_ROWS, worse, [parse_threshold("cost:+10%")]) == []
    absolute = regressions(REGRESSION_ROWS, worse, ["cost:+0.12"])
    assert len(absolute) == 4  # increases 0.1, 0.15, 0.2 per configuration: the last two of each
    assert absolute[0] == f"{I1} {BNB}: cost 3 -> 3.15 (+0.15, limit +0.12)"


def test_regressions_report_ok_to_error_and_skip_unmatched_runs():
    after = REGRESSION_ROWS.copy()
    after.loc[0, ["status", "cost"]] = ["error", NAN]
    after = after.drop(index=5)  # sur seed 2 gone
    after = pd.concat([after, normalise(pd.DataFrame([run("cia", 0, "ok", 1.0, 1.0)]))], ignore_index=True)
    assert regressions(REGRESSION_ROWS, after, ["cost:+1%"]) == [f"{I0} {BNB}: status ok -> error"]
    assert regressions(after, REGRESSION_ROWS, ["cost:+1%"]) == []  # error -> ok is no regression
    assert unmatched(REGRESSION_ROWS, after) == ([f"{I2} {SUR}"], [f"{I0} {CIA}"])
    assert unmatched(REGRESSION_ROWS, REGRESSION_ROWS) == ([], [])


def _benchmarks(**means):
    return {
        "benchmarks": [
            {"fullname": name, "stats": {"min": m / 2, "max": 2 * m, "mean": m, "median": m, "stddev": 0.1}}
            for name, m in means.items()
        ]
    }


def test_benchmark_json_regressions():
    before = _benchmarks(a=1.0, b=0.001, gone=1.0)
    after = _benchmarks(a=1.25, b=0.00105, new=5.0)
    assert benchmark_json_regressions(before, after, ["mean:+10%"]) == ["a: mean 1 s -> 1.25 s (+25 %, limit +10 %)"]
    assert benchmark_json_regressions(before, after, ["mean:+30%", "median:+0.5"]) == []
    assert benchmark_json_regressions(before, before, ["min:+0", "max:+0"]) == []
    with pytest.raises(ValueError, match="unknown metric 'cost'"):
        benchmark_json_regressions(before, after, ["cost:+1%"])
    with pytest.raises(ValueError, match="no 'benchmarks' list"):
        benchmark_json_regressions({}, after, ["mean:+1%"])
