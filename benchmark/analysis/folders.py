"""Results folders (or two pytest-benchmark JSON files) in, the tables of ``miocp-bench compare`` out.

One folder: performance profiles of solve time and cost over its instances, a summary per
configuration (status counts, shifted geometric mean of solve_s, medians and IQRs, wins, the
virtual best; for solvers that record their search, the median time to a first incumbent and to a
1 % gap), statistics over seeds, and a paired Wilcoxon test of two configurations if asked.
Several folders: the same over all of them with each configuration labelled by its folder
(``before:cia``), and regression checks of every later folder against the first
(``--fail-on cost:+1%``), which leave out the runs whose problem changed between the folders
(:mod:`benchmark.analysis.problem_changes`) unless asked to compare them anyway. The computations
are :mod:`benchmark.analysis.statistics`; this module loads, checks, and writes the tables (CSV,
Markdown, LaTeX) and the metadata; the command's arguments and output are
:mod:`miocp_bench.compare`, the figures are drawn above this layer (:mod:`reports.profiles`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

import solvers
from formulations.errors import MiocpBenchError

from ..store.folder_files import remove_file
from ..store.metadata import now_iso
from ..store.storage import CorruptResults, atomic_write_text, check_folder, json_default, read_parquet
from ..tables import latex_grid, markdown_grid
from . import problem_changes, statistics

__all__ = [
    "CompareError",
    "Comparison",
    "anytime_traces",
    "compare_benchmark_files",
    "compare_folders",
    "with_anytime",
    "write_tables",
]


class CompareError(MiocpBenchError, ValueError):
    """A folder or file ``compare`` refuses (not a results folder, damaged, mismatched inputs)."""


@dataclass
class Comparison:
    """What ``compare`` found: the tables it writes and the regression lines it prints."""

    folders: list[str]
    rows: pd.DataFrame
    profiles: pd.DataFrame
    summary: pd.DataFrame
    seeds: pd.DataFrame
    paired: pd.DataFrame | None = None
    regressions: list[str] = field(default_factory=list)
    unmatched: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    """Problems that changed under one name (one line per scenario), the runs left out for it, and
    folders whose problems could not be checked (no fingerprints)."""


def _load(directory: Path) -> pd.DataFrame:
    """The rows of an intact results folder; a CompareError in one line otherwise."""
    if not (directory / "results.parquet").is_file():
        raise CompareError(f"compare: {directory} is not a results folder (no results.parquet)")
    try:
        rows = check_folder(directory)
    except CorruptResults as exc:
        raise CompareError(f"compare: {directory} fails the results-folder check: {exc}") from None
    if rows.empty:
        raise CompareError(f"compare: {directory} holds no runs")
    return rows


def _labels(directories: Sequence[Path]) -> list[str]:
    """A short label per folder (its name; its position where names repeat)."""
    names = [d.resolve().name or str(d) for d in directories]
    return names if len(set(names)) == len(names) else [f"{k + 1}:{name}" for k, name in enumerate(names)]


def _labelled(frame: pd.DataFrame, label: str) -> pd.DataFrame:
    """A folder's rows with solver and run id labelled ``folder:...`` (two folders of one suite share run ids)."""
    return frame.assign(
        solver=[f"{label}:{s}" for s in frame["solver"]], run_id=[f"{label}:{r}" for r in frame["run_id"]]
    )


def _pooled(frames: Sequence[pd.DataFrame], labels: Sequence[str]) -> pd.DataFrame:
    """The folders' rows together; with several folders each labelled by its folder (``folder:solver``)."""
    if len(frames) == 1:
        return frames[0]
    return pd.concat([_labelled(frame, label) for frame, label in zip(frames, labels)], ignore_index=True)


def _traces_of(paths: Sequence[Path], frames: Sequence[pd.DataFrame], labels: Sequence[str]) -> dict[str, list]:
    """The anytime traces of every folder's runs, by run id labelled as :func:`_pooled` labels it."""
    if len(frames) == 1:
        return anytime_traces(paths[0], frames[0])
    return {
        f"{label}:{run_id}": trace
        for path, frame, label in zip(paths, frames, labels)
        for run_id, trace in anytime_traces(path, frame).items()
    }


def _check_out(out: Path, inputs: Sequence[Path]) -> None:
    """Refuse an output folder that is a results folder or lies inside an input folder."""
    target = out.resolve()
    if (out / "results.parquet").exists() or any(p.resolve() in (target, *target.parents) for p in inputs):
        raise CompareError(f"compare: --out {out} is (inside) a results folder; give a folder of its own")


def anytime_traces(directory: Path, rows: pd.DataFrame) -> dict[str, list]:
    """Per run whose trajectory holds an anytime trace (``solver_anytime`` of its first step: bnb,
    cia's branch-and-bound), the trace ``[[t_s, incumbent, bound], ...]``, by run id."""
    traces = {}
    for run_id in rows["run_id"]:
        path = directory / "trajectories" / f"{run_id}.parquet"
        try:
            column = read_parquet(path, columns=["solver_anytime"])["solver_anytime"]
        except (KeyError, ValueError, OSError):  # no such column: the solver records no search
            continue
        text = next((t for t in column if isinstance(t, str) and t), "")
        try:
            trace = json.loads(text) if text else []
        except ValueError:
            continue
        if isinstance(trace, list) and trace:
            traces[str(run_id)] = trace
    return traces


def with_anytime(summary: pd.DataFrame, rows: pd.DataFrame, traces: dict[str, list]) -> pd.DataFrame:
    """A summary (:func:`benchmark.analysis.statistics.summary` of ``rows``) with the median time to a first
    incumbent and to a 1 % gap per configuration, from the runs' anytime ``traces`` (by run id)."""
    if not traces:
        return summary
    times = [(run_id, *statistics.anytime_times(trace)) for run_id, trace in traces.items()]
    anytime = pd.DataFrame(times, columns=["run_id", *statistics.ANYTIME_COLUMNS])
    keyed = statistics.with_keys(rows)
    medians = (
        keyed[["run_id", "config"]]
        .merge(anytime, on="run_id")
        .groupby("config")[list(statistics.ANYTIME_COLUMNS)]
        .median()
    )
    merged = summary.merge(medians, left_on="config", right_index=True, how="left")
    merged.attrs = summary.attrs
    return merged


def _as_stored(label: str, present: set[str], folders: Sequence[str]) -> str:
    """A configuration label as the rows spell it: ``bnb[time_limit_s=5]`` names the stored
    ``bnb[time_limit_s=5.0]`` (the option is a float), in a folder's prefix too (``before:...``).
    A label that the solver's options do not explain is left as given (paired_test names it)."""
    if label in present:
        return label
    prefix = next((f for f in sorted(folders, key=len, reverse=True) if label.startswith(f + ":")), "")
    spec = label[len(prefix) + 1 :] if prefix else label
    try:
        parsed = solvers.SolverSpec.parse(spec)
    except solvers.SolverError:  # malformed: paired_test says which labels exist
        return label
    if parsed.error is not None:  # an unknown solver or option, likewise
        return label
    canonical = parsed.label
    return f"{prefix}:{canonical}" if prefix else canonical


def _left_out(what: str, n_runs: int, why: str, allow: bool) -> str:
    runs = f"{n_runs} run{'s' if n_runs > 1 else ''}"
    if allow:
        return f"compared anyway (--allow-problem-change): {runs} {why}"
    return f"left out of {what}: {runs} {why} (--allow-problem-change compares them anyway)"


def _regression_check(
    result: Comparison,
    frames: Sequence[pd.DataFrame],
    labels: Sequence[str],
    limits: Sequence[statistics.Threshold],
    allow: bool,
) -> None:
    """Every later folder against the first: regressions, runs in one folder only, changed problems."""
    for label, frame in zip(labels, frames):
        if not problem_changes.has_fingerprints(frame):
            result.problems.append(
                f"problem not checked: {label} has no problem fingerprints (written before they were "
                "recorded): its runs are compared as before"
            )
    for label, frame in zip(labels[1:], frames[1:]):
        changes = problem_changes.changed_runs(frames[0], frame)
        result.problems += problem_changes.change_lines(changes, frame, label, labels[0])
        if changes:
            why = f"of {label} whose problem is not the one of {labels[0]}"
            result.problems.append(_left_out("the regression check", len(changes), why, allow))
        checked = frame if allow else problem_changes.without(frame, changes)
        result.regressions += [f"{label}: {line}" for line in statistics.regressions(frames[0], checked, limits)]
        gone, new = statistics.unmatched(frames[0], frame)
        result.unmatched += [f"{label}: only in {labels[0]}: {key}" for key in gone]
        result.unmatched += [f"{label}: only in {label}: {key}" for key in new]


def _paired(result: Comparison, rows: pd.DataFrame, pair: tuple[str, str], labels: Sequence[str], allow: bool) -> None:
    """The paired test of two configurations, on the instances where both solved one problem (unless ``allow``)."""
    present = set(result.rows["config"])
    a, b = (_as_stored(label, present, labels) for label in pair)
    unpaired = problem_changes.unpaired(rows, a, b)
    if unpaired:
        n = len(unpaired)
        why = f"of {a} and {b} on {n} instance{'s' if n > 1 else ''} where they solved different problems"
        mask = (result.rows["instance"].isin(unpaired) & result.rows["config"].isin([a, b])).to_numpy()
        result.problems.append(_left_out("the paired test", int(mask.sum()), why, allow))
        if not allow:
            rows = rows[~mask]
    result.paired = statistics.paired_test(rows, a, b)


def compare_folders(
    directories: Sequence[str | Path],
    thresholds: Sequence[str] = (),
    pair: tuple[str, str] | None = None,
    shift_s: float = 1.0,
    out: str | Path | None = None,
    allow_problem_change: bool = False,
) -> Comparison:
    """Load and check the folders, then profile, summarise, test and check them for regressions;
    ``out``, where the tables will go, must not be (inside) a results folder. Runs whose problem
    changed (:mod:`benchmark.problem_changes`) are left out of the regression check and the paired
    test unless ``allow_problem_change``; ``Comparison.problems`` says which, and why."""
    paths = [Path(d) for d in directories]
    if out is not None:
        _check_out(Path(out), paths)
    frames = [_load(path) for path in paths]
    labels = _labels(paths)
    try:
        limits = [statistics.parse_threshold(text) for text in thresholds]
        rows = _pooled(frames, labels)
        ratios = {metric: statistics.performance_ratios(rows, metric) for metric in ("time", "cost")}
        keyed = statistics.with_keys(rows)
        traces = _traces_of(paths, frames, labels)
        result = Comparison(
            folders=[str(p) for p in paths],
            rows=keyed,
            profiles=pd.concat([statistics.profile(r, m) for m, r in ratios.items()], ignore_index=True),
            summary=with_anytime(statistics.summary(rows, shift_s), rows, traces),
            seeds=statistics.seed_statistics(rows),
        )
        for label, frame in zip(labels, frames):
            result.problems += problem_changes.mixed_lines(frame, label)
        if len(frames) > 1:
            _regression_check(result, frames, labels, limits, allow_problem_change)
        if pair is not None:
            _paired(result, rows, pair, labels, allow_problem_change)
    except ValueError as exc:
        raise CompareError(f"compare: {exc}") from None
    return result


def compare_benchmark_files(before: str | Path, after: str | Path, thresholds: Sequence[str]) -> list[str]:
    """Regression lines between two pytest-benchmark JSON files (``pytest --benchmark-json``)."""
    documents = []
    for path in (Path(before), Path(after)):
        try:
            documents.append(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            raise CompareError(f"compare: {path}: not a readable pytest-benchmark JSON file ({exc})") from None
    try:
        limits = [statistics.parse_threshold(text, statistics.BENCHMARK_METRICS) for text in thresholds]
        return statistics.benchmark_json_regressions(documents[0], documents[1], limits)
    except ValueError as exc:
        raise CompareError(f"compare: {exc}") from None


def _cell(value: object) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.4g}"
    return "" if value is None or value is pd.NA else str(value)


def _grid(frame: pd.DataFrame, columns: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    columns = [c for c in columns if c in frame.columns]
    return columns, [[_cell(row[c]) for c in columns] for _, row in frame.iterrows()]


def summary_markdown(result: Comparison) -> str:
    """The summary table as Markdown (the shift of the geometric mean in a line under it)."""
    columns, cells = _grid(result.summary, statistics.SUMMARY_COLUMNS)
    escaped = [[c.replace("|", "\\|") for c in row] for row in cells]
    shift = result.summary.attrs.get("shift_s", float("nan"))
    return markdown_grid(columns, escaped) + f"\n\nsgm_solve_s: shifted geometric mean of solve_s, shift {shift:g} s."


def write_tables(result: Comparison, out: str | Path, command: str = "") -> list[Path]:
    """``profiles.csv``, ``summary.csv`` / ``.md`` / ``.tex``, ``seeds.csv``, ``paired.csv`` (if
    asked), ``regressions.txt`` (with several folders) and ``compare.json`` (what was compared) in ``out``;
    a ``paired.csv`` or ``regressions.txt`` of an earlier comparison that this one does not write goes."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    texts = {
        "profiles.csv": result.profiles.to_csv(index=False),
        "summary.csv": result.summary.to_csv(index=False),
        "summary.md": summary_markdown(result) + "\n",
        "summary.tex": latex_grid(*_grid(result.summary, statistics.SUMMARY_COLUMNS)) + "\n",
        "seeds.csv": result.seeds.to_csv(index=False),
    }
    if result.paired is not None:
        texts["paired.csv"] = result.paired.to_csv(index=False)
    if len(result.folders) > 1:
        texts["regressions.txt"] = "".join(
            f"{line}\n" for line in result.problems + result.regressions + result.unmatched
        )
    metadata = {
        "folders": result.folders,
        "command": command,
        "written_at": now_iso(),
        "shift_s": result.summary.attrs.get("shift_s"),
        "instances": int(result.rows["instance"].nunique()),
        "configs": sorted(result.rows["config"].unique()),
        "problems": result.problems,
    }
    texts["compare.json"] = json.dumps(metadata, indent=2, default=json_default) + "\n"
    for stale in ("paired.csv", "regressions.txt"):
        if stale not in texts:
            remove_file(out / stale)
    for name, text in texts.items():
        atomic_write_text(out / name, text)
    return [out / name for name in texts]
