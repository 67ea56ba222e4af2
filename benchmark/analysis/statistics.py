"""Comparison of results rows: performance profiles, summaries, seed statistics, paired tests, regressions.

Everything here reads results rows (the results contract of :mod:`benchmark.contract`) and returns
DataFrames, numbers or lines of text; nothing is drawn or written. The unit of comparison is an
*instance* (one problem, scenario with its options, mode and seed: the ``instance`` column of
:func:`with_keys`) solved by a *configuration* (a solver with the options that differ from its
defaults: the ``config`` column, e.g. ``cia[method=milp,tol=1e-12]``).

Performance ratios and profiles follow Dolan & Moré (2002), "Benchmarking optimization software
with performance profiles", Math. Program. 91: a configuration's ratio on an instance is how far it
is from the best configuration there (1 = best); its profile is the fraction of instances it
solves within a factor tau of the best.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from formulations.spec import spec_label

from ..contract import (
    KEY_COLUMNS,
    RATIO_COLUMNS,
    RESULT_METRICS,
    SEED_METRICS,
    SUMMARY_METRICS,
    SUMMARY_STATUSES,
)
from ..tables import scenario_labels

__all__ = [
    "config_label",
    "with_keys",
    "performance_ratios",
    "profile",
    "shifted_geometric_mean",
    "summary",
    "seed_statistics",
    "paired_test",
    "Threshold",
    "parse_threshold",
    "regressions",
    "unmatched",
    "benchmark_json_regressions",
    "anytime_times",
]

BENCHMARK_METRICS = ("min", "max", "mean", "median")
"""Keys of a pytest-benchmark entry's ``stats`` (seconds) a benchmark threshold may name."""
MIN_TIME_S = 1e-9
"""Solve times are floored here, so that a run timed at 0 s does not divide by zero."""
MIN_COST_SCALE = 1e-12
"""The smallest best cost magnitude a cost ratio is scaled by (a best cost of 0 is no division by zero)."""
WIN_TOLERANCE = 1e-9
"""A cost ratio within this of 1 is a win (ties are a win for every tied configuration)."""
VIRTUAL_BEST = "virtual best"
ANYTIME_COLUMNS = ("first_incumbent_s", "gap_1pct_s")
"""What a summary gains from the runs' anytime traces (:func:`benchmark.analysis.folders.with_anytime`):
the median time to a first incumbent and to a gap of :data:`ANYTIME_GAP`."""
SUMMARY_COLUMNS = (
    "config",
    "instances",
    *SUMMARY_STATUSES,
    "sgm_solve_s",
    *(f"{metric}_{stat}" for metric in SUMMARY_METRICS for stat in ("median", "iqr")),
    "wins",
    *ANYTIME_COLUMNS,
)
"""The columns of :func:`summary` (with :data:`ANYTIME_COLUMNS` where there are traces), in the order of its tables."""


# --------------------------------------------------------------------------- keys
def _options_dict(options: str | Mapping[str, Any] | None) -> dict[str, Any]:
    """The options of an ``options`` cell: a JSON object, ``""``/NaN/None (none) or a mapping."""
    if isinstance(options, Mapping):
        return dict(options)
    if not isinstance(options, str):
        if options is None or pd.isna(options):
            return {}
        raise ValueError(f"options {options!r}: expected the JSON text of the options column or a mapping")
    if not options.strip():
        return {}
    try:
        parsed = json.loads(options)
    except ValueError:
        raise ValueError(f"options {options!r}: not JSON (the options column holds a JSON object)") from None
    if not isinstance(parsed, dict):
        raise ValueError(f"options {options!r}: not a JSON object (the options column holds one)")
    return parsed


def config_label(solver: str, options: str | dict) -> str:
    """``solver[k=v,...]`` (keys sorted, booleans ``true``/``false``), plain ``solver`` without
    options: one name per configuration, the same however its options were ordered or written."""
    return spec_label(str(solver), _options_dict(options))


def _seed_text(seed: Any) -> str:
    if seed is None or seed is pd.NA or (isinstance(seed, float) and math.isnan(seed)):
        return "none"
    return str(int(seed))


def _require(rows: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    missing = [c for c in columns if c not in rows.columns]
    if missing:
        raise ValueError(f"{what}: the rows have no column {', '.join(missing)} (results contract)")


def with_keys(rows: pd.DataFrame) -> pd.DataFrame:
    """A copy of the rows with ``instance`` (``problem/scenario/mode/seed``, the scenario with its
    options as ``scenario[k=v]`` when it has some) and ``config`` (:func:`config_label`) columns:
    the keys every comparison matches runs on."""
    _require(rows, KEY_COLUMNS, "with_keys")
    out = rows.copy()
    scenarios = scenario_labels(rows) if len(rows) else rows["scenario"].astype(str)
    out["instance"] = [
        f"{problem}/{scenario}/{mode}/{_seed_text(seed)}"
        for problem, scenario, mode, seed in zip(rows["problem"], scenarios, rows["mode"], rows["seed"])
    ]
    out["config"] = [config_label(s, o) for s, o in zip(rows["solver"], rows["options"])]
    return out


def _keyed(rows: pd.DataFrame) -> pd.DataFrame:
    """:func:`with_keys` plus ``_scenario`` (the scenario label) and ``_ok``; ValueError if a
    configuration has several runs on one instance (a comparison would have to pick one)."""
    keyed = with_keys(rows)
    _require(rows, ("status",), "comparison")
    keyed["_scenario"] = scenario_labels(rows) if len(rows) else rows["scenario"].astype(str)
    keyed["_ok"] = rows["status"].astype(str).eq("ok").to_numpy()
    duplicated = keyed.duplicated(["instance", "config"], keep=False).to_numpy()
    if duplicated.any():
        first = keyed[duplicated].iloc[0]
        n = int(((keyed["instance"] == first["instance"]) & (keyed["config"] == first["config"])).sum())
        raise ValueError(
            f"instance {first['instance']!r}, config {first['config']!r}: {n} runs, one expected per "
            "instance and configuration (the same case stored twice? merge only distinct runs)"
        )
    return keyed


def _floats(values: Any) -> np.ndarray:
    """Numbers as float64, NaN for a missing (``pd.NA``) or non-numeric value."""
    return pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(dtype="float64", na_value=np.nan)


def _number(value: Any) -> float:
    if value is None or value is pd.NA:
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


# --------------------------------------------------------------------------- performance profiles
def performance_ratios(rows: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Dolan-Moré performance ratios (index: instance, columns: config), so that configurations are
    compared on how far they are from the best one on each instance, not on raw numbers.

    ``metric="time"``: r = t / min t over the configurations' ok runs of the instance (t = solve_s,
    floored at :data:`MIN_TIME_S`). ``metric="cost"``: r = 1 + (cost - best) / max(abs(best),
    :data:`MIN_COST_SCALE`). A run that is not ok or has no value, a missing run, and every run of
    an instance where no configuration is ok have r = inf.
    """
    column = RATIO_COLUMNS.get(metric)
    if column is None:
        raise ValueError(f"performance ratio metric {metric!r}: expected one of {', '.join(RATIO_COLUMNS)}")
    keyed = _keyed(rows)
    _require(rows, (column,), "performance_ratios")
    values = _floats(keyed[column])
    usable = keyed["_ok"].to_numpy() & np.isfinite(values)
    if metric == "time":
        values = np.maximum(values, MIN_TIME_S)
    frame = pd.DataFrame({"instance": keyed["instance"], "config": keyed["config"], "value": values})
    frame.loc[~usable, "value"] = np.nan
    table = frame.pivot(index="instance", columns="config", values="value")
    table = table.reindex(index=sorted(table.index), columns=sorted(table.columns)).astype("float64")
    best = table.min(axis=1, skipna=True)
    if metric == "time":
        ratios = table.div(best, axis=0)
    else:
        ratios = 1.0 + table.sub(best, axis=0).div(np.maximum(best.abs(), MIN_COST_SCALE), axis=0)
    ratios = ratios.fillna(math.inf)
    ratios.index.name, ratios.columns.name = "instance", "config"
    return ratios


def profile(ratios: pd.DataFrame, metric: str) -> pd.DataFrame:
    """The performance profile of each configuration (a column of ``ratios``) as a step function:
    columns ``metric, config, tau, fraction``, a row at tau = 1 and at every distinct finite ratio
    of the configuration, fraction = (instances with r <= tau) / (instances). The last fraction of a
    configuration is the share of instances it solved at all; the first, the share where it was best.
    """
    values = ratios.to_numpy(dtype="float64")
    if np.isnan(values).any() or (values < 1.0).any():
        raise ValueError("profile: performance ratios are >= 1 or inf (a failed run), some here are below 1 or NaN")
    n_instances = len(ratios.index)
    parts = []
    for config in sorted(ratios.columns):
        r = np.sort(ratios[config].to_numpy(dtype="float64"))
        taus = np.unique(np.concatenate([[1.0], r[np.isfinite(r)]]))
        fraction = np.searchsorted(r, taus, side="right") / n_instances
        parts.append(pd.DataFrame({"metric": metric, "config": config, "tau": taus, "fraction": fraction}))
    if not parts or n_instances == 0:
        return pd.DataFrame({"metric": [], "config": [], "tau": [], "fraction": []}).astype(
            {"metric": object, "config": object, "tau": "float64", "fraction": "float64"}
        )
    return pd.concat(parts, ignore_index=True)


# --------------------------------------------------------------------------- summary
def shifted_geometric_mean(values: Iterable[float] | pd.Series | np.ndarray, shift: float = 1.0) -> float:
    """exp(mean(log(v + shift))) - shift over the finite values (NaN if there are none): a mean of
    times that is neither dominated by the slowest runs (arithmetic) nor by the fastest (geometric)."""
    x = _floats(list(values) if not isinstance(values, (pd.Series, np.ndarray)) else values)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan
    if (x + shift <= 0).any():
        raise ValueError(f"shifted geometric mean: value {x.min()!r} + shift {shift!r} is not positive")
    return float(np.exp(np.mean(np.log(x + shift))) - shift)


def _median_iqr(values: Any) -> tuple[float, float]:
    """Median and interquartile range (q75 - q25, numpy's linear percentiles) of the finite values."""
    x = _floats(values)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan
    q25, q50, q75 = np.percentile(x, [25, 50, 75])
    return float(q50), float(q75 - q25)


def _metric_stats(runs: pd.DataFrame) -> dict[str, float]:
    out = {}
    for metric in SUMMARY_METRICS:
        out[f"{metric}_median"], out[f"{metric}_iqr"] = _median_iqr(runs[metric])
    return out


def _virtual_best(keyed: pd.DataFrame, shift_s: float) -> dict[str, Any]:
    """The best ok run of every instance (min cost for the cost, switch and violation statistics,
    ties to the first configuration by name; min solve_s for the time), as if one solver picked it."""
    ok = keyed[keyed["_ok"]].assign(_cost=lambda f: _floats(f["cost"]), _time=lambda f: _floats(f["solve_s"]))
    by_cost = ok[np.isfinite(ok["_cost"])].sort_values(["instance", "_cost", "config"], kind="stable")
    cheapest = by_cost.drop_duplicates("instance", keep="first")
    fastest = ok[np.isfinite(ok["_time"])].groupby("instance")["_time"].min()
    return {
        "config": VIRTUAL_BEST,
        "instances": int(keyed["instance"].nunique()),
        **{status: int(ok["instance"].nunique()) if status == "ok" else 0 for status in SUMMARY_STATUSES},
        "sgm_solve_s": shifted_geometric_mean(fastest.to_numpy(), shift_s),
        **_metric_stats(cheapest),
        "wins": math.nan,
    }


def summary(rows: pd.DataFrame, shift_s: float = 1.0) -> pd.DataFrame:
    """One row per configuration (sorted by name) and a last ``virtual best`` row: instances run,
    counts per status, the shifted geometric mean of solve_s over all runs (shift ``shift_s``),
    median and interquartile range of cost, switches and max_violation over ok runs, and wins
    (instances where its cost ratio is 1 within :data:`WIN_TOLERANCE`; ties win for each).
    ``attrs["shift_s"]`` records the shift, which the time column depends on."""
    keyed = _keyed(rows)
    _require(rows, (*SUMMARY_METRICS, RATIO_COLUMNS["time"]), "summary")
    cost_ratios = performance_ratios(rows, "cost")
    records = []
    for config, runs in keyed.groupby("config", sort=True):
        status = runs["status"].astype(str)
        records.append(
            {
                "config": config,
                "instances": int(runs["instance"].nunique()),
                **{s: int((status == s).sum()) for s in SUMMARY_STATUSES},
                "sgm_solve_s": shifted_geometric_mean(_floats(runs["solve_s"]), shift_s),
                **_metric_stats(runs[runs["_ok"]]),
                "wins": float((cost_ratios[config] <= 1.0 + WIN_TOLERANCE).sum()),
            }
        )
    records.append(_virtual_best(keyed, shift_s))
    out = pd.DataFrame.from_records(records)
    out.attrs["shift_s"] = shift_s
    return out


# --------------------------------------------------------------------------- seeds
def _median_interval(values: Any, n_resamples: int, seed: int) -> tuple[float, float, float]:
    """Median and its percentile-bootstrap 95 % interval over the finite values; a generator of its
    own (``default_rng(seed)``), so that a group's interval does not depend on the other groups."""
    x = _floats(values)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    median = float(np.median(x))
    if x.size == 1:
        return median, median, median
    rng = np.random.default_rng(seed)
    medians = np.median(x[rng.integers(0, x.size, size=(n_resamples, x.size))], axis=1)
    low, high = np.percentile(medians, [2.5, 97.5])
    return median, float(low), float(high)


def seed_statistics(rows: pd.DataFrame, n_resamples: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Per (scenario, mode, config) over its seeds: ``runs`` and, for cost, switches, max_violation
    (ok runs) and mean_step_ms (all runs), ``<m>_median`` with a bootstrap 95 % interval
    ``<m>_low``/``<m>_high``: how much of a difference between configurations is seed noise."""
    if n_resamples < 1:
        raise ValueError(f"seed_statistics: n_resamples must be at least 1, got {n_resamples}")
    keyed = _keyed(rows)
    _require(rows, SEED_METRICS, "seed_statistics")
    records = []
    for (scenario, mode, config), runs in keyed.groupby(["_scenario", "mode", "config"], sort=True, dropna=False):
        record: dict[str, Any] = {"scenario": scenario, "mode": mode, "config": config, "runs": len(runs)}
        for metric in SEED_METRICS:
            source = runs if metric == "mean_step_ms" else runs[runs["_ok"]]
            stat = _median_interval(source[metric], n_resamples, seed)
            record.update(zip((f"{metric}_median", f"{metric}_low", f"{metric}_high"), stat))
        records.append(record)
    columns = ["scenario", "mode", "config", "runs"] + [
        f"{m}_{s}" for m in SEED_METRICS for s in ("median", "low", "high")
    ]
    return pd.DataFrame.from_records(records, columns=columns)


def _wilcoxon(differences: np.ndarray) -> tuple[float, float]:
    if differences.size < 2 or not np.any(differences != 0):
        return math.nan, math.nan
    result = stats.wilcoxon(differences, alternative="two-sided")
    return float(result.statistic), float(result.pvalue)


def paired_test(rows: pd.DataFrame, config_a: str, config_b: str, metric: str = "cost") -> pd.DataFrame:
    """Per (scenario, mode) where either configuration ran: its runs matched on seed (seeds where
    both are ok and have a value), ``pairs``, ``median_difference`` (b - a) and the two-sided
    Wilcoxon signed-rank test of the differences (``statistic``, ``p_value``; NaN with fewer than
    2 pairs or only zero differences): is b better or worse than a beyond the spread of seeds?"""
    keyed = _keyed(rows)
    configs = sorted(keyed["config"].unique())
    for name in (config_a, config_b):
        if name not in configs:
            raise ValueError(f"paired_test: no configuration {name!r} in the rows; present: {', '.join(configs)}")
    if config_a == config_b:
        raise ValueError(f"paired_test: config_a and config_b are both {config_a!r}; name two configurations")
    _require(rows, (metric,), "paired_test")
    keyed = keyed[keyed["config"].isin([config_a, config_b])].assign(_value=lambda f: _floats(f[metric]))
    records = []
    for (scenario, mode), runs in keyed.groupby(["_scenario", "mode"], sort=True, dropna=False):
        usable = runs[runs["_ok"] & np.isfinite(runs["_value"])]
        table = usable.pivot(index="instance", columns="config", values="_value")
        table = table.reindex(columns=[config_a, config_b]).dropna()
        differences = (table[config_b] - table[config_a]).to_numpy(dtype="float64")
        statistic, p_value = _wilcoxon(differences)
        records.append(
            {
                "scenario": scenario,
                "mode": mode,
                "pairs": int(differences.size),
                "median_difference": float(np.median(differences)) if differences.size else math.nan,
                "statistic": statistic,
                "p_value": p_value,
            }
        )
    columns = ["scenario", "mode", "pairs", "median_difference", "statistic", "p_value"]
    return pd.DataFrame.from_records(records, columns=columns)


# --------------------------------------------------------------------------- regressions
@dataclass(frozen=True)
class Threshold:
    """How much a metric may grow before it is a regression: ``amount`` is a fraction of the
    value before (``relative``, 0.01 for ``+1%``) or an absolute amount in the metric's unit."""

    metric: str
    amount: float
    relative: bool

    def __str__(self) -> str:
        return f"{self.metric}:+{self.amount * 100:g}%" if self.relative else f"{self.metric}:+{self.amount:g}"


_THRESHOLD = re.compile(
    r"\s*(?P<metric>[A-Za-z_]\w*)\s*:\s*\+?\s*(?P<amount>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(?P<percent>%)?\s*"
)


def parse_threshold(text: str, allowed: Iterable[str] = RESULT_METRICS) -> Threshold:
    """A :class:`Threshold` from ``METRIC:+X%`` (relative) or ``METRIC:+X`` (absolute), e.g.
    ``cost:+1%``, ``mean_step_ms:+20%``, ``switches:+0``; ``allowed`` are the metric names (default
    the results columns of :data:`RESULT_METRICS`). ValueError naming the text otherwise."""
    allowed = tuple(allowed)
    match = _THRESHOLD.fullmatch(text) if isinstance(text, str) else None
    if match is None:
        raise ValueError(
            f"threshold {text!r}: expected METRIC:+X% (relative) or METRIC:+X (absolute), e.g. "
            f"{allowed[0] if allowed else 'cost'}:+1%"
        )
    if match["metric"] not in allowed:
        raise ValueError(f"threshold {text!r}: unknown metric {match['metric']!r}; known: {', '.join(allowed)}")
    amount = float(match["amount"])
    relative = match["percent"] is not None
    return Threshold(match["metric"], amount / 100.0 if relative else amount, relative)


def _thresholds(thresholds: Iterable[Threshold | str], allowed: tuple[str, ...]) -> list[Threshold]:
    out = [t if isinstance(t, Threshold) else parse_threshold(t, allowed) for t in thresholds]
    unknown = [str(t) for t in out if t.metric not in allowed]
    if unknown:
        raise ValueError(f"thresholds {', '.join(unknown)}: unknown metric; known: {', '.join(allowed)}")
    return out


def _exceeds(label: str, threshold: Threshold, before: Any, after: Any, unit: str = "") -> str | None:
    """The regression line if ``after`` exceeds ``before`` by more than the threshold (None when it
    does not, or when either value is missing)."""
    x, y = _number(before), _number(after)
    if not (math.isfinite(x) and math.isfinite(y)):
        return None
    change = y - x
    limit = threshold.amount * abs(x) if threshold.relative else threshold.amount
    if not change > limit:
        return None
    if threshold.relative:
        percent = f"{change / abs(x) * 100:+.3g} %" if x != 0 else "+inf %"
        how = f"{percent}, limit +{threshold.amount * 100:g} %"
    else:
        how = f"{change:+.6g}{unit}, limit +{threshold.amount:g}{unit}"
    return f"{label}: {threshold.metric} {x:.6g}{unit} -> {y:.6g}{unit} ({how})"


def regressions(before: pd.DataFrame, after: pd.DataFrame, thresholds: Iterable[Threshold | str]) -> list[str]:
    """One line per regression between two sets of results rows, matched on (instance, config): a
    metric that grew beyond its threshold (both values present), or a run ok before and not ok
    after. Runs in one set only are not compared (:func:`unmatched` lists them). ``thresholds`` are
    Threshold objects or their text (:func:`parse_threshold`)."""
    limits = _thresholds(thresholds, RESULT_METRICS)
    for frame, which in ((before, "before"), (after, "after")):
        _require(frame, [t.metric for t in limits], f"regressions ({which})")
    old = _keyed(before).set_index(["instance", "config"])
    new = _keyed(after).set_index(["instance", "config"])
    lines = []
    for key in sorted(set(old.index) & set(new.index)):
        x, y = old.loc[key], new.loc[key]
        label = f"{key[0]} {key[1]}"
        if x["_ok"] and not y["_ok"]:
            lines.append(f"{label}: status ok -> {y['status']}")
        lines += [line for t in limits if (line := _exceeds(label, t, x[t.metric], y[t.metric])) is not None]
    return lines


def unmatched(before: pd.DataFrame, after: pd.DataFrame) -> tuple[list[str], list[str]]:
    """The runs (``"<instance> <config>"``, sorted) only in ``before`` and only in ``after``: what a
    regression check could not compare (a case dropped, renamed or added)."""
    old = set(zip(*(with_keys(before)[c] for c in ("instance", "config"))))
    new = set(zip(*(with_keys(after)[c] for c in ("instance", "config"))))
    return [f"{i} {c}" for i, c in sorted(old - new)], [f"{i} {c}" for i, c in sorted(new - old)]


def _benchmark_stats(document: Any, which: str, metrics: set[str]) -> dict[str, dict]:
    """``fullname -> stats`` of a pytest-benchmark JSON document; ValueError naming what is malformed."""
    entries = document.get("benchmarks") if isinstance(document, Mapping) else None
    if not isinstance(entries, list):
        raise ValueError(f"{which}: not a pytest-benchmark JSON document (no 'benchmarks' list)")
    out: dict[str, dict] = {}
    for i, entry in enumerate(entries):
        name = entry.get("fullname") if isinstance(entry, Mapping) else None
        if not isinstance(name, str) or not isinstance(entry.get("stats"), Mapping):
            raise ValueError(f"{which}: benchmarks[{i}] has no 'fullname' text and 'stats' object")
        if name in out:
            raise ValueError(f"{which}: benchmark {name!r} listed twice")
        missing = sorted(metrics - set(entry["stats"]))
        if missing:
            raise ValueError(f"{which}: benchmark {name!r} has no stats {', '.join(missing)}")
        out[name] = dict(entry["stats"])
    return out


def benchmark_json_regressions(
    before: dict, after: dict, thresholds: Iterable[Threshold | str], allowed: Iterable[str] = BENCHMARK_METRICS
) -> list[str]:
    """One line per regression between two pytest-benchmark JSON documents (loaded), matched on
    ``fullname``; thresholds name stats keys (``mean:+10%``, ``min:+0.001``, seconds). Benchmarks in
    one document only are not compared."""
    limits = _thresholds(thresholds, tuple(allowed))
    needed = {t.metric for t in limits}
    old = _benchmark_stats(before, "before", needed)
    new = _benchmark_stats(after, "after", needed)
    lines = []
    for name in sorted(old.keys() & new.keys()):
        for t in limits:
            line = _exceeds(name, t, old[name][t.metric], new[name][t.metric], unit=" s")
            if line is not None:
                lines.append(line)
    return lines


# --------------------------------------------------------------------------- anytime behaviour
ANYTIME_GAP = 0.01
"""The relative gap whose first time :func:`anytime_times` reports (1 %)."""


def anytime_times(trace: Iterable[Sequence[Any]], gap: float = ANYTIME_GAP) -> tuple[float, float]:
    """(time to the first incumbent, time to a relative gap (incumbent - bound) / max(abs(incumbent), 1e-12)
    of at most ``gap``) of a solver's anytime trace ``[[t_s, incumbent, bound], ...]`` (None or NaN:
    not known yet); NaN for what the trace never reaches."""
    first, closed = math.nan, math.nan
    for t_s, incumbent, bound in trace:
        if incumbent is None or not math.isfinite(float(incumbent)):
            continue
        if math.isnan(first):
            first = float(t_s)
        if bound is not None and math.isfinite(float(bound)):
            if (float(incumbent) - float(bound)) / max(abs(float(incumbent)), MIN_COST_SCALE) <= gap:
                closed = float(t_s)
                break
    return first, closed
