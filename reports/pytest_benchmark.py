"""A report page from a pytest-benchmark JSON file (``pytest --benchmark-json FILE``).

One table row per benchmark: name, parameters, the run's quality from its ``extra_info`` (status,
cost, switches, max_violation: next to the name, so that a fast but wrong entry is seen), mean /
min / max / stddev / median time in ms, rounds and iterations, then the other ``extra_info`` keys;
a row whose status is not ``ok`` (limit, timeout, ...) is shaded as in the results report; plus
the file's ``machine_info`` and ``commit_info``, and a
figure of the mean time with its min-max range.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from benchmark.contract import BENCHMARK_COLUMNS
from benchmark.store.storage import atomic_write_text
from formulations.errors import MiocpBenchError

from .svg import label, new_figure, styled, to_svg
from .templating import environment

STATS_MS = ("mean", "min", "max", "stddev", "median")
"""pytest-benchmark's statistics in seconds, shown in milliseconds."""
EXTRA_FIRST = BENCHMARK_COLUMNS
"""``extra_info`` keys shown first, as quality columns: the results columns a benchmark records."""


class ReportError(MiocpBenchError, ValueError):
    """A report cannot be rendered from its input; the message names the file and the field."""


def _object(data: dict, key: str) -> dict:
    """``data[key]`` when it is a JSON object, else {} (a file may lack it or hold something else)."""
    value = data.get(key)
    return value if isinstance(value, dict) else {}


@dataclass(frozen=True)
class BenchmarkRow:
    name: str
    group: str
    params: str
    stats: list[str]
    rounds: str
    iterations: str
    quality: list[str]
    extra: list[str]
    status: str = ""


def _load(json_path: Path) -> dict:
    try:
        data = json.loads(json_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ReportError(f"{json_path}: no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ReportError(f"{json_path}: not a pytest-benchmark JSON file ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("benchmarks"), list):
        raise ReportError(f"{json_path}: benchmarks: expected a list of benchmarks (is this a --benchmark-json file?)")
    return data


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def _text(value) -> str:
    """A JSON value as a cell: numbers with 4 significant digits, the rest as JSON or text."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True, default=str)


def _params(value) -> str:
    if isinstance(value, dict):
        return ", ".join(f"{k}={_text(v)}" for k, v in value.items())
    return _text(value)


def _ms(stats: dict, key: str) -> str:
    value = _number(stats.get(key))
    return "" if value is None else f"{1e3 * value:.4g}"


FIXED_COLUMNS = ("name", "group", "params", *(f"{k}_ms" for k in STATS_MS), "rounds", "iterations")


def _extra_keys(benchmarks: list[dict]) -> list[str]:
    keys = {k for b in benchmarks if isinstance(b.get("extra_info"), dict) for k in b["extra_info"]}
    return [k for k in EXTRA_FIRST if k in keys] + sorted(keys - set(EXTRA_FIRST))


def _extra_header(key: str) -> str:
    """An extra_info key as a column name; ``extra_info.<key>`` where it would read as a stats column."""
    return f"extra_info.{key}" if key in FIXED_COLUMNS else key


def _rows(benchmarks: list[dict], extra_keys: list[str]) -> list[BenchmarkRow]:
    """One row per benchmark; ``extra_keys`` in EXTRA_FIRST become its quality cells, the rest extra."""
    rows = []
    for bench in benchmarks:
        stats = _object(bench, "stats")
        extra = _object(bench, "extra_info")
        rows.append(
            BenchmarkRow(
                name=_text(bench.get("name") or bench.get("fullname")),
                group=_text(bench.get("group")),
                params=_params(bench.get("params")),
                stats=[_ms(stats, k) for k in STATS_MS],
                rounds=_text(stats.get("rounds")),
                iterations=_text(stats.get("iterations")),
                quality=[_text(extra.get(k)) for k in extra_keys if k in EXTRA_FIRST],
                extra=[_text(extra.get(k)) for k in extra_keys if k not in EXTRA_FIRST],
                status=_text(extra.get("status")),
            )
        )
    return rows


@styled
def _timing_figure(benchmarks: list[dict]) -> str:
    """Mean time per benchmark (ms, log scale) with its min-max range."""
    items = []
    for bench in benchmarks:
        stats = _object(bench, "stats")
        mean, low, high = (_number(stats.get(k)) for k in ("mean", "min", "max"))
        if mean is not None and mean > 0:
            low = low if low is not None and low > 0 else mean
            high = high if high is not None else mean
            params = _params(bench.get("params"))
            name = _text(bench.get("name"))
            named = not params or params in name or name.endswith("]")  # pytest's id already names the params
            items.append((label(name if named else f"{name} [{params}]"), mean, low, high))
    if not items:
        return ""
    fig, axes = new_figure(1, 1, height_in=0.42 * len(items) + 1.3)
    ax = axes[0, 0]
    y = np.arange(len(items))[::-1]
    mean_ms = np.array([1e3 * i[1] for i in items])
    err = np.array([[1e3 * (i[1] - i[2]) for i in items], [1e3 * (i[3] - i[1]) for i in items]])
    ax.errorbar(mean_ms, y, xerr=np.maximum(err, 0), fmt="o", color="C0", ecolor="0.4", capsize=3)
    for yk, m in zip(y, mean_ms):
        ax.annotate(f"{m:.3g} ms", (m, yk), xytext=(0, 7), textcoords="offset points", ha="center", fontsize=8)
    ax.set_yticks(y, [i[0] for i in items])
    ax.set_xscale("log")
    ax.set_xlabel("time per call (ms, log scale): mean, bar min to max")
    ax.set_ylim(-0.7, len(items) - 0.3)
    fig.tight_layout()
    return to_svg(fig)


def _machine(info: dict) -> list[tuple[str, str]]:
    cpu = _object(info, "cpu")
    pairs = [
        ("node", info.get("node")),
        ("CPU", cpu.get("brand_raw") or info.get("processor")),
        ("cores", cpu.get("count")),
        ("clock", cpu.get("hz_advertised_friendly")),
        ("system", " ".join(str(info.get(k, "")) for k in ("system", "release")).strip()),
        ("machine", info.get("machine")),
        ("Python", " ".join(str(info.get(k, "")) for k in ("python_implementation", "python_version")).strip()),
    ]
    return [(k, _text(v)) for k, v in pairs if v not in (None, "")]


def _commit(info: dict) -> list[tuple[str, str]]:
    keys = ("id", "branch", "dirty", "time", "author_time", "project")
    return [(k, _text(info.get(k))) for k in keys if info.get(k) not in (None, "")]


def render_pytest_benchmark(json_path: str | os.PathLike, output: str | os.PathLike | None = None) -> Path:
    """Write the report page of a pytest-benchmark JSON file; returns its path (default: the JSON
    file's name with ``.html``). A missing or malformed file raises ReportError."""
    json_path = Path(json_path)
    data = _load(json_path)
    benchmarks = [b for b in data["benchmarks"] if isinstance(b, dict)]
    extra_keys = _extra_keys(benchmarks)
    machine = _object(data, "machine_info")
    commit = _object(data, "commit_info")
    html = (
        environment()
        .get_template("pytest_benchmark.html.j2")
        .render(
            source=str(json_path),
            datetime=_text(data.get("datetime")),
            version=_text(data.get("version")),
            rendered_at=datetime.now(UTC).isoformat(timespec="seconds"),
            machine=_machine(machine),
            commit=_commit(commit),
            stats=[f"{k}_ms" for k in STATS_MS],
            quality_columns=[k for k in extra_keys if k in EXTRA_FIRST],
            extra_columns=[_extra_header(k) for k in extra_keys if k not in EXTRA_FIRST],
            rows=_rows(benchmarks, extra_keys),
            has_groups=any(b.get("group") for b in benchmarks),
            has_params=any(b.get("params") for b in benchmarks),
            figure=_timing_figure(benchmarks),
        )
    )
    path = Path(output) if output else json_path.with_suffix(".html")
    atomic_write_text(path, html)
    return path
