"""The ``miocp-bench`` command line: ``list``, ``show``, ``run``, ``solve``, ``compare`` and ``report``.

Bad input (an unknown scenario, solver or option) ends with exit code 2 and a one-line message
on stderr, never a traceback: every error the project raises on purpose derives from
:class:`~formulations.errors.MiocpBenchError`, and :func:`main` turns it into that line in one
place (a command only rewords one where the context says more, "corrupted results folder: ...").
A run that fails inside a solver is a row with ``status = error``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from pyarrow import ArrowException

import formulations
import solvers
from benchmark.contract import SOLVE_COLUMNS
from benchmark.planning.plan import PLAN_FILE, RunPlan
from benchmark.planning.suite import (
    builtin_suite,
    builtin_suites,
    check_solver_spec,
    load_suite,
    reading_once,
    scenario_entries,
    scenario_entry,
    scenarios_of_problems,
)
from benchmark.run.executor import DaskExecutor, LocalExecutor, run_cases
from benchmark.run.progress import Progress
from benchmark.run.runner import Case, build_problem, file_name_part, run_case, stored_identities
from benchmark.run.scenario_record import built_records
from benchmark.run.simulate import MODES
from benchmark.store.folder_files import check_file, open_file
from benchmark.store.lock import FolderLock
from benchmark.store.metadata import invocation, now_iso, problem_fingerprints, record
from benchmark.store.storage import (
    CorruptResults,
    ResultsStore,
    atomic_write_text,
    check_folder,
    json_default,
    normalise,
)
from benchmark.tables import markdown_table
from formulations.errors import MiocpBenchError
from formulations.registry import ProblemPluginError
from formulations.spec import ScenarioSpec

from . import compare
from .errors import PROG, UsageError
from .show import describe


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, like every other usage error here
        raise UsageError(message)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG, description="Benchmark mixed-integer optimal control methods on one problem definition."
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="list problems, scenarios, solvers and suites")
    show = sub.add_parser("show", help="what a scenario or solver is: options, structure, capabilities")
    show.add_argument("name", help="a scenario (NAME or NAME[key=value,...], module:function) or a solver")
    run = sub.add_parser("run", help="run a benchmark suite (default: the paper's) and write results and the report")
    run.add_argument("--suite", help=f"built-in suite: {', '.join(builtin_suites())} (default: paper)")
    run.add_argument("--config", metavar="FILE.toml", help="a suite file of your own (see benchmark/suites/*.toml)")
    run.add_argument(
        "--problem", action="append", help="every scenario of this problem, NAME or NAME[key=value,...] (repeatable)"
    )
    run.add_argument(
        "--scenario",
        action="append",
        help="NAME, NAME[key=value,...] or module:function[key=value,...] (repeatable; default: the suite's)",
    )
    run.add_argument("--solver", action="append", help="NAME or NAME[key=value,...] (repeatable; default: the suite's)")
    run.add_argument("--mode", choices=MODES, help="closed loop (MPC) or one open-loop solve (default: the suite's)")
    run.add_argument("--repetitions", type=int, help="runs per case, seeds 0..n-1 (default: the suite's, else 1)")
    run.add_argument("--timeout", type=float, metavar="SECONDS", help="wall-clock limit per run: a status timeout row")
    run.add_argument("--jobs", type=int, default=1, help="runs at a time in local worker processes (default: 1)")
    run.add_argument("--scheduler", metavar="tcp://HOST:PORT|local", help="run on a Dask cluster (local: start one)")
    run.add_argument("--resume", metavar="DIR", help="continue the run stored in DIR: skip the runs already there")
    run.add_argument("--out", help="results folder (default: results, or the --resume folder)")
    run.add_argument("--json", action="store_true", help="print one JSON object per row on stdout instead of the table")
    run.add_argument("--quiet", action="store_true", help="print nothing but usage errors and the count of failed runs")
    run.add_argument("--no-report", action="store_true", help="do not write report.html")
    solve = sub.add_parser("solve", help="solve one OCP open loop and print its results row")
    solve.add_argument("--problem", help="problem family (see list); its first scenario unless --scenario")
    solve.add_argument("--scenario", help="NAME, NAME[key=value,...] or module:function[key=value,...]")
    solve.add_argument("--solver", required=True, help="NAME or NAME[key=value,...]")
    solve.add_argument("--N", type=int, dest="n_intervals", help="number of intervals")
    solve.add_argument("--integrator", choices=("euler", "rk4"), help="discretisation of the problem")
    solve.add_argument("--json", action="store_true", help="print the row as one JSON object")
    compare.add_parser(sub)
    report = sub.add_parser("report", help="render report.html from a results folder or a pytest-benchmark JSON")
    report.add_argument("directory", nargs="?", help="results folder")
    report.add_argument("-o", "--output", help="output file (default: DIR/report.html)")
    report.add_argument(
        "--from-pytest-benchmark",
        metavar="FILE.json",
        dest="pytest_benchmark",
        help="render a pytest-benchmark JSON file (pytest --benchmark-json) instead",
    )
    return parser


def _cmd_list() -> int:
    scenarios, broken = formulations.registry.load_all()
    templates = formulations.registry.templates()
    rows = [
        (
            name,
            spec.problem,
            spec.summary + ("" if spec.source == formulations.registry.BUILTIN_SOURCE else f" [from {spec.source}]"),
        )
        for name, spec in scenarios.items()
    ]
    rows += [
        (name, spec.problem, f"template: any {', '.join(formulations.registry.placeholders(name))}")
        for name, spec in templates.items()
    ]
    width = max((len(r[0]) for r in rows), default=10)
    family = max((len(r[1]) for r in rows), default=7)
    print("scenarios (name, problem, summary):")
    for name, problem, summary in rows:
        print(f"  {name:{width}s}  {problem:{family}s}  {summary}")
    for name, message in sorted(broken.items()):
        print(f"  {name:{width}s}  [failed to load] {message}")
    print("solvers:")
    loaded, errors = solvers.load_all()
    for name, cls in sorted(loaded.items()):
        availability = cls.available()
        note = "" if availability else f" [unavailable: {availability.value}]"
        print(f"  {name:14s} {cls.summary}{note}")
    for name, message in sorted(errors.items()):
        print(f"  {name:14s} [failed to load] {message}")
    print("suites (run --suite NAME):")
    for name in builtin_suites():
        print(f"  {name:14s} {builtin_suite(name).description}")
    print(f"details: {PROG} show NAME")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    print(describe(args.name))
    return 0


def _json_row(row: dict) -> str:
    """One results row as JSON with every contract column, in contract order (NaN as null)."""
    full = normalise(pd.DataFrame([row])).iloc[0].to_dict()
    finite = {
        k: None if (isinstance(v, (float, np.floating)) and not math.isfinite(v)) or v is pd.NA else v
        for k, v in full.items()
    }
    return json.dumps(finite, default=json_default)


SELECTION_SUITE = "selection"
"""The suite name (and log file stem) of a run chosen by --scenario / --problem / --solver alone."""
SELECTION = ("suite", "config", "problem", "scenario", "solver", "mode", "repetitions")
"""Arguments that choose cases; ``--resume DIR`` without any of them re-reads DIR's plan."""


def _plan(args: argparse.Namespace) -> RunPlan:
    """The cases to run and where, from the arguments; every usage error is raised here, before
    anything is written."""
    argv = list(args.argv)
    if args.resume and args.out and Path(args.out) != Path(args.resume):
        raise UsageError("--out and --resume name different folders; --resume DIR continues in DIR")
    directory = Path(args.resume or args.out or "results")
    if args.resume and not directory.is_dir():
        raise UsageError(f"--resume: no results folder {directory}")
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"{'--resume' if args.resume else '--out'}: {directory} is a file, not a results folder")
    for name, value in (("--jobs", args.jobs), ("--repetitions", args.repetitions)):
        if value is not None and value < 1:
            raise UsageError(f"{name}: must be >= 1, got {value}")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError(f"--timeout: must be a positive number of seconds, got {args.timeout}")
    with reading_once():  # a solver in the suite and in --solver is read once
        return _read_plan(args, directory, argv)


def _read_plan(args: argparse.Namespace, directory: Path, argv: list[str]) -> RunPlan:
    """The plan of the arguments, once they are checked (:func:`_plan`)."""
    if args.resume and not any(getattr(args, k) for k in SELECTION):
        plan = RunPlan.read(directory, argv)
        if args.timeout is not None:
            plan.suite = plan.suite.select(timeout_s=args.timeout)
        return plan
    if args.suite and args.config:
        raise UsageError("--suite and --config both choose the suite; give one")
    suite = load_suite(args.config) if args.config else builtin_suite(args.suite or "paper")
    scenarios = [
        *scenario_entries(args.scenario or [], "--scenario"),
        *scenarios_of_problems(args.problem or [], "--problem"),
    ]
    solver_specs = [check_solver_spec(spec, "--solver") for spec in args.solver or []]
    suite = suite.select(scenarios, solver_specs, args.mode, args.repetitions, args.timeout)
    if not (args.suite or args.config) and (scenarios or args.solver):
        suite = replace(suite, name=SELECTION_SUITE, description="a selection on the command line")
    return RunPlan.of_suite(suite, directory, bool(args.resume), argv)


def _executor(args: argparse.Namespace) -> LocalExecutor | DaskExecutor:
    if args.scheduler is None:
        if args.jobs > (os.cpu_count() or 1):
            print(
                f"{PROG}: warning: --jobs {args.jobs} on {os.cpu_count()} cores: runs share cores, "
                "so their timings are not comparable",
                file=sys.stderr,
            )
        return LocalExecutor(args.jobs)
    if args.scheduler != "local" and not args.scheduler.startswith(("tcp://", "tls://")):
        raise UsageError(f"--scheduler: expected tcp://HOST:PORT or local, got {args.scheduler!r}")
    try:
        return DaskExecutor(args.scheduler, max(args.jobs, 2) if args.scheduler == "local" else args.jobs)
    except ImportError as exc:
        raise UsageError(str(exc)) from None


def log_path(directory: Path, suite: str) -> Path:
    """The suite's log file: its name made a safe file name, inside the folder."""
    return directory / f"{file_name_part(suite)}.log"


class _FolderLog(logging.FileHandler):
    """A log file of a results folder, opened like every file there (no link, no FIFO: CorruptResults)."""

    def _open(self):
        fd = open_file(self.baseFilename, os.O_WRONLY | os.O_APPEND | os.O_CREAT, what="log")
        return os.fdopen(fd, "a", encoding=self.encoding, errors=self.errors)


def _suite_log(directory: Path, suite: str) -> logging.Logger:
    """The suite's log file in the results folder (appended to by every invocation)."""
    log = logging.getLogger(f"miocp_bench.suite.{directory.resolve()}.{suite}")
    log.setLevel(logging.INFO)
    log.propagate = False
    for handler in list(log.handlers):
        log.removeHandler(handler)
        handler.close()
    handler = _FolderLog(log_path(directory, suite), encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    log.addHandler(handler)
    return log


def _open_store(directory: Path, command: str) -> ResultsStore:
    """The folder's store: its lock taken (another live writer: a usage error naming it) and the
    folder checked, before anything is written."""
    try:
        return ResultsStore(directory, command)
    except CorruptResults as exc:
        raise UsageError(f"corrupted results folder: {exc}") from None


def _check_outputs(args: argparse.Namespace, plan: RunPlan) -> None:
    """The files a run writes besides the store's (which checks its own on opening: lock, results,
    trajectories) are each a regular file or not there yet (no link, FIFO or folder in their place),
    and the report can be written: checked before anything is written."""
    directory = plan.directory
    if not directory.is_dir():
        return
    try:
        for name in (PLAN_FILE, "metadata.json", "results.md", log_path(directory, plan.suite.name).name):
            check_file(directory / name, folder=directory)
        if not args.no_report:
            from reports import check_render

            check_render(directory)
    except CorruptResults as exc:  # the report's ReportError is the error line as it is
        raise UsageError(f"corrupted results folder: {exc}") from None


def _cmd_run(args: argparse.Namespace) -> int:
    plan = _plan(args)
    _check_outputs(args, plan)
    executor = _executor(args)
    command = " ".join([PROG, *plan.argv])
    # an existing folder is locked and checked before a cluster starts; a new one is made only
    # once the cluster answered (nothing is written before that)
    store = _open_store(plan.directory, command) if plan.directory.exists() else None
    try:
        with executor:  # Dask: started or reached here; SchedulerError before anything is written
            store = store or _open_store(plan.directory, command)
            if plan.resume and store.missing_trajectories:
                n = len(store.missing_trajectories)
                print(
                    f"{PROG}: {n} stored run{'s' if n > 1 else ''} lost {'their' if n > 1 else 'its'} trajectory "
                    f"file (first: {store.missing_trajectories[0]}): running {'them' if n > 1 else 'it'} again",
                    file=sys.stderr,
                )
            return _execute(args, plan, executor, store)
    finally:
        if store is not None:
            store.close()


def _execute(args: argparse.Namespace, plan: RunPlan, executor, store: ResultsStore) -> int:
    """Run the plan's missing cases into ``store``; write results.md, the report and metadata."""
    done = stored_identities(store.rows, store.run_ids) if plan.resume else set()
    todo = [c for c in plan.cases if c.run_id not in done]
    current = invocation(
        " ".join([PROG, *plan.argv]),
        plan.suite.name,
        None if args.scheduler not in (None, "local") else executor.jobs,  # a cluster's sharing is not known here
        args.scheduler,
        len(plan.cases),
        len(plan.cases) - len(todo),
    )
    plan.write()
    record(plan.directory, current, scenarios=built_records(plan.cases))  # the report reads them, builds nothing
    log = _suite_log(plan.directory, plan.suite.name)
    log.info(
        "%s: %d cases, %d already stored, %d to run on %s",
        current["command"],
        len(plan.cases),
        len(plan.cases) - len(todo),
        len(todo),
        executor.description,
    )
    progress = Progress(len(todo), quiet=args.quiet or args.json, log=log)

    def on_result(result) -> None:
        progress.update(result)
        if args.json:
            _out(_json_row(result.row))

    try:
        rows = run_cases(
            todo, store, on_result=on_result, executor=executor, timeout_s=plan.suite.timeout_s, on_notice=progress.note
        )
    finally:
        progress.close()
        current["finished_at"] = now_iso()
        record(plan.directory, current, problem_fingerprints(store.rows))
    atomic_write_text(plan.directory / "results.md", markdown_table(store.rows) + "\n")
    if not (args.json or args.quiet):
        _out(markdown_table(normalise(rows) if len(rows) else store.rows))
    report_failed = False
    if not args.no_report:
        try:
            from reports import render

            path = render(plan.directory)
        except Exception as exc:  # noqa: BLE001 - the runs are stored: say so, do not end in a traceback
            report_failed = True
            print(
                f"{PROG}: the report was not written ({type(exc).__name__}: {exc}); the results are stored, "
                f"`{PROG} report {plan.directory}` renders it again",
                file=sys.stderr,
            )
        else:
            if not args.quiet:
                print(
                    f"wrote {plan.directory / 'results.csv'}, results.parquet, results.md and {path}", file=sys.stderr
                )
    failed = int((rows["status"] == "error").sum()) if len(rows) else 0
    log.info("finished: %d runs, %d failed (status error)", len(rows), failed)
    if failed:
        print(
            f"{failed} of {len(rows)} runs failed (status error); see the error column and "
            f"{log_path(plan.directory, plan.suite.name)}",
            file=sys.stderr,
        )
        return 1
    return 1 if report_failed else 0


def _solve_scenario(args: argparse.Namespace) -> ScenarioSpec:
    """The scenario ``solve`` runs: ``--scenario`` (checked to belong to ``--problem`` if both are
    given), else the first scenario of the ``--problem`` family; options from the spec, --N and
    --integrator."""
    if not args.problem and not args.scenario:
        raise UsageError("solve: give --problem or --scenario")
    family = scenarios_of_problems([args.problem], "--problem") if args.problem else ()
    if args.scenario:
        spec = scenario_entries([args.scenario], "--scenario")[0]
        known = [s.name for s in family]
        if known and spec.name not in known:
            raise UsageError(f"unknown scenario {spec.name!r} of problem {args.problem!r} (known: {', '.join(known)})")
    else:
        spec = family[0]
    extra = {k: v for k, v in (("n_intervals", args.n_intervals), ("integrator", args.integrator)) if v is not None}
    return scenario_entry(spec.name, {**spec.options, **extra}, "--N/--integrator") if extra else spec


def _cmd_solve(args: argparse.Namespace) -> int:
    scenario = _solve_scenario(args)
    solver = check_solver_spec(args.solver, "--solver")
    case = Case.of(scenario, solver, "open_loop", 0)
    try:
        problem = build_problem(case)
    except ProblemPluginError:
        problem = (
            None  # a broken problem plugin: run_case below gives its error row; another ProblemError is the error line
        )
    row, _ = run_case(case, problem)
    if args.json:
        print(_json_row(row))
    else:
        print(markdown_table(normalise(pd.DataFrame([row])), SOLVE_COLUMNS))
    return 1 if row["status"] == "error" else 0


def _cmd_report(args: argparse.Namespace) -> int:
    import reports

    if args.pytest_benchmark:
        if args.directory:
            raise UsageError("give a results folder or --from-pytest-benchmark FILE.json, not both")
        try:
            print(reports.render_pytest_benchmark(args.pytest_benchmark, args.output))
        except (ValueError, KeyError) as exc:  # not a pytest-benchmark file
            raise UsageError(f"--from-pytest-benchmark: {exc}") from None
        return 0
    if not args.directory:
        raise UsageError("report: give a results folder (or --from-pytest-benchmark FILE.json)")
    directory = Path(args.directory)
    lock = FolderLock(directory, " ".join([PROG, *args.argv]))
    try:
        if not directory.is_dir() or not check_file(directory / "results.parquet", folder=directory):
            raise UsageError(f"report: no results.parquet in {directory}")
        output = reports.check_render(directory, args.output)  # before anything is written
        if directory.resolve() in output.resolve().parents:
            lock.acquire()  # it writes into the folder: not while a run writes there
        check_folder(directory)  # the folder check of --resume
        print(reports.render(directory, output))
    except CorruptResults as exc:
        raise UsageError(f"corrupted results folder: {exc}") from None
    finally:
        lock.release()
    return 0


def _out(text: str) -> None:
    """Print a line of ``run``'s output; once the reader of stdout has left (``| head``) the rest
    goes nowhere and the runs go on: every run is stored, the report written, the exit code kept."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        _quiet_stdout()


def _quiet_stdout() -> None:
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing left to flush at exit


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    command = None
    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        args = _parser().parse_args(argv)
        command = args.command
        args.argv = argv
        if args.command == "list":
            return _cmd_list()
        if args.command == "show":
            return _cmd_show(args)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "solve":
            return _cmd_solve(args)
        if args.command == "compare":
            return compare.run(args)
        return _cmd_report(args)
    except MiocpBenchError as exc:  # every refusal of the project (usage, problem, solver, suite, folder, cluster)
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader of stdout left (``miocp-bench list | head``): it had what it wanted
        _quiet_stdout()
        return 1 if command == "run" else 0  # run's own output goes through _out: this is unexpected there
    except (OSError, ArrowException) as exc:  # unwritable --out, unreadable or corrupt results files
        print(f"{PROG}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; finished runs are stored", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
