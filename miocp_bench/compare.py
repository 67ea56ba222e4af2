"""``miocp-bench compare``: its arguments, and what it prints; the comparison itself is
:mod:`benchmark.analysis.folders` (folders in, tables out), its figures :mod:`reports.profiles`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .errors import PROG, UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The ``compare`` subcommand's arguments."""
    cmp = sub.add_parser("compare", help="profiles, summary, seed statistics and regression checks of results folders")
    cmp.add_argument("inputs", nargs="+", metavar="DIR", help="results folders (or two pytest-benchmark JSON files)")
    cmp.add_argument("--out", default="compare", help="where the tables and figures go (default: compare)")
    cmp.add_argument(
        "--fail-on",
        action="append",
        default=[],
        metavar="METRIC:+X%",
        help="exit 1 if a later folder is worse than the first beyond this (cost:+1%%, switches:+0; repeatable)",
    )
    cmp.add_argument("--pair", nargs=2, metavar=("A", "B"), help="Wilcoxon signed-rank test of config B against A")
    cmp.add_argument(
        "--allow-problem-change",
        action="store_true",
        help="check runs whose problem changed under one name too (default: --fail-on and --pair leave them out)",
    )
    cmp.add_argument("--shift-s", type=float, default=1.0, help="shift of the geometric mean of solve_s (default: 1)")


def run(args: argparse.Namespace) -> int:
    """Compare the folders (or two pytest-benchmark files), write the tables and figures, print
    the summary and what was found; exit code 1 for a regression under ``--fail-on``."""
    from benchmark.analysis.folders import (  # scipy and the figures are loaded for this command only
        CompareError,
        compare_benchmark_files,
        compare_folders,
        summary_markdown,
        write_tables,
    )

    inputs = [Path(p) for p in args.inputs]
    if not args.shift_s >= 0:
        raise UsageError(f"--shift-s: must be >= 0, got {args.shift_s}")
    try:
        if all(p.suffix == ".json" and p.is_file() for p in inputs):
            if len(inputs) != 2:
                raise UsageError("compare: give two pytest-benchmark JSON files (before, after)")
            lines = compare_benchmark_files(inputs[0], inputs[1], args.fail_on)
            print("\n".join(lines) if lines else "no regressions")
            return 1 if lines and args.fail_on else 0
        pair = tuple(args.pair) if args.pair else None
        result = compare_folders(inputs, args.fail_on, pair, args.shift_s, args.out, args.allow_problem_change)
        written = write_tables(result, args.out, " ".join([PROG, *args.argv]))
    except CompareError as exc:  # its messages start with the command's name, which the error line has already
        raise UsageError(str(exc).removeprefix("compare: ")) from None
    import reports.profiles

    written += reports.profiles.write_profile_figures(result.profiles, Path(args.out) / "figures")
    print(summary_markdown(result))
    for line in result.problems:
        print(line)
    for line in result.unmatched:
        print(f"not compared: {line}")
    for line in result.regressions:
        print(f"regression: {line}")
    print(f"wrote {len(written)} files to {args.out}")
    return 1 if result.regressions and args.fail_on else 0
