"""How ``sur``'s defaults fare on problems nobody tuned: random switched instances, the library, a car.

``python -m tools.defaults_study --instances 30 --out docs/defaults_random.md`` runs, closed loop,
the default ``sur`` and its other configurations (:data:`CONFIGS`: ``nlp=fatrop``, ``nlp=ipopt``,
each also with ``jit=off``; ``decompose=false`` where the problem separates per agent) on

- K instances of :func:`formulations.library.random_switched.random_switched` (seeds 0..K-1, their sizes
  drawn by the seed),
- every shipped library scenario that runs closed loop (``--library``: all, none, or a list),
- ``vehicle_gears`` (``--no-vehicle`` leaves it out).

Per problem every configuration is compiled once, then the closed loops (``--steps`` samples) are
timed interleaved, round after round (:func:`interleaved`, as ``tests/benchmarks/test_bench_defaults.py``
does), each configuration's time its best round's mean step. It writes the Markdown table (per
problem the default's status and mean step, the fastest converged configuration and the ratio;
then the distribution: the share within 1.5 times of the fastest, the worst problems, and the
problems where the default did not converge but another configuration did) and the rows behind
it, one per problem and configuration, as CSV next to it (same name, ``.csv``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Collection, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import NoPlanError, closed_loop, worst_status
from benchmark.store.metadata import machine, now_iso
from benchmark.store.storage import atomic_write_text
from benchmark.tables import markdown_grid
from formulations import registry
from formulations.problem import Problem, ProblemError
from formulations.spec import SpecError, spec_label, split_top_level

DEFAULT = "sur"
CONFIGS = [
    "sur",
    "sur[nlp=fatrop]",
    "sur[nlp=ipopt]",
    "sur[jit=off]",
    "sur[nlp=fatrop,jit=off]",
    "sur[nlp=ipopt,jit=off]",
]
"""The default first."""
SEPARATED = "sur[decompose=false]"
"""Added on problems of several agents that separate (elsewhere the NLP is one anyway)."""
SLOW = 2.0
"""After a round, a configuration this many times slower than the best is not run again."""
WITHIN = 1.5
"""The default is meant to be within this factor of the fastest converged configuration."""
RANDOM = "random_switched"
VEHICLE = "vehicle_gears"
MODULES = {
    RANDOM: "formulations.library.random_switched:random_switched",
    VEHICLE: "formulations.library.vehicle:vehicle_gears",
}
"""The two by module path where the installed entry points do not have them yet."""
JIT_ENV = "MIOCP_BENCH_JIT"
SKIPPED = "skipped"
FREE = "free end time: open loop only"


# --------------------------------------------------------------------------- compile and time
def compile_config(config: str, problem: Problem):
    """``config`` (a solver spec) compiled for ``problem``, and the seconds it took."""
    name, options = solvers.parse_spec(config)
    start = time.perf_counter()
    compiled = solvers.create(name, **options).compile(problem)
    return compiled, time.perf_counter() - start


def interleaved(
    compiled: dict,
    run: Callable[[Any], tuple[float, dict]],
    rounds: int,
    slow: float = SLOW,
    keep: Collection[str] = (),
) -> tuple[dict[str, float], dict[str, dict]]:
    """Each configuration's best time (ms) over ``rounds`` interleaved rounds, and its last run's
    quality; after a round, one more than ``slow`` times the best is not run again (unless it is
    in ``keep``: the configuration under study gets every round)."""
    times: dict[str, list[float]] = {config: [] for config in compiled}
    quality: dict[str, dict] = {}
    for r in range(rounds):
        best = min((min(t) for t in times.values() if t), default=np.inf)
        for config, solver in compiled.items():
            if r and config not in keep and min(times[config]) > slow * best:
                continue
            time_ms, quality[config] = run(solver)
            times[config].append(time_ms)
    return {config: min(t) for config, t in times.items()}, quality


# --------------------------------------------------------------------------- what is studied
def scenario_name(name: str) -> str:
    """The registered name, or the module path while the installed entry points lack it."""
    return name if formulations.is_known(name) else MODULES[name]


def library_names() -> list[str]:
    """The shipped scenarios (templates at their listed instances), without the two studied apart."""
    return sorted(
        name
        for name, scenario in formulations.scenarios().items()
        if scenario.source == registry.BUILTIN_SOURCE and name not in MODULES
    )


def problems(
    n_instances: int, library: Sequence[str], vehicle: bool, random_options: dict | None = None
) -> Iterator[tuple[str, str, Callable[[], Problem]]]:
    """(family, label, builder) of every problem of the study, in order."""
    for seed in range(n_instances):
        options = {"seed": seed, **(random_options or {})}
        yield RANDOM, spec_label(RANDOM, options), lambda o=options: registry.build(scenario_name(RANDOM), o)
    for name in library:
        yield "library", name, lambda n=name: formulations.build(n)
    if vehicle:
        yield VEHICLE, VEHICLE, lambda: registry.build(scenario_name(VEHICLE))


def configs_for(problem: Problem, configs: Sequence[str]) -> list[str]:
    """``configs``, plus ``decompose=false`` where the problem separates per agent."""
    separates = problem.separability() == "" and problem.n_groups > 1
    return [*configs, SEPARATED] if separates and SEPARATED not in configs else list(configs)


def _closed_loop(problem: Problem, steps: int) -> Callable[[Any], tuple[float, dict]]:
    """One closed loop of ``steps`` samples: its mean step (ms) and quality; a failure is its status."""

    def run(compiled) -> tuple[float, dict]:
        try:
            traj = closed_loop(problem, compiled, t_final_s=steps * problem.dt_s)
        except NoPlanError as exc:
            return np.inf, {"status": exc.status, "message": str(exc)}
        except Exception as exc:  # noqa: BLE001 - any failure of a configuration is its row
            return np.inf, {"status": "error", "message": f"{type(exc).__name__}: {exc}"}
        row = metrics(problem, traj)
        status = worst_status(traj.step_status)
        message = next((m for s, m in zip(traj.step_status, traj.step_message) if s == status and m), "")
        return float(np.mean(traj.step_ms)), {
            "status": status,
            "message": message,
            "cost": row["cost"],
            "max_violation": row["max_violation"],
            "switches": row["switches"],
            "n_steps": traj.n_steps,
        }

    return run


def study_problem(
    family: str, label: str, problem: Problem, configs: Sequence[str], steps: int, rounds: int
) -> list[dict]:
    """The rows of one problem: each configuration compiled once, then timed interleaved."""
    base = {"family": family, "problem": label, "nx": problem.nx, "nw": problem.nw, "N": problem.n_intervals}
    rows: dict[str, dict] = {}
    compiled = {}
    for config in configs_for(problem, configs):
        try:
            compiled[config], compile_s = compile_config(config, problem)
        except Exception as exc:  # noqa: BLE001 - a configuration that does not compile is a row
            rows[config] = {"status": "error", "message": f"compile: {type(exc).__name__}: {exc}"}
            continue
        nlp = getattr(compiled[config], "nlp_solver", "")
        rows[config] = {"compile_s": compile_s, "nlp": nlp() if callable(nlp) else nlp}
    run = _closed_loop(problem, steps)
    times, quality = interleaved(compiled, run, rounds, keep={DEFAULT}) if compiled else ({}, {})
    out = []
    for config, row in rows.items():
        ms = times.get(config, np.inf)
        out.append({**base, "config": config, **row, **quality.get(config, {}), "mean_step_ms": ms})
    return out


def run_study(
    items: Sequence[tuple[str, str, Callable[[], Problem]]],
    configs: Sequence[str],
    steps: int,
    rounds: int,
    progress: Callable[[str], None] = print,
) -> pd.DataFrame:
    """All rows, one per problem and configuration (a problem that does not build is one error row,
    one that cannot run closed loop one ``skipped`` row)."""
    rows: list[dict] = []
    for family, label, build in items:
        start = time.perf_counter()
        try:
            problem = build()
        except ProblemError as exc:
            rows.append({"family": family, "problem": label, "config": DEFAULT, "status": "error", "message": str(exc)})
            progress(f"{label}: does not build: {exc}")
            continue
        if problem.free_end_time is not None:
            rows.append({"family": family, "problem": label, "config": DEFAULT, "status": SKIPPED, "message": FREE})
            progress(f"{label}: skipped ({FREE})")
            continue
        found = study_problem(family, label, problem, configs, steps, rounds)
        rows += found
        default = next(r for r in found if r["config"] == DEFAULT)
        progress(
            f"{label}: default {default['status']} {default['mean_step_ms']:.3g} ms "
            f"({default.get('nlp', '')}), {time.perf_counter() - start:.0f} s"
        )
    frame = pd.DataFrame(rows)
    for column in ("nlp", "message"):
        if column not in frame:
            frame[column] = ""
    frame[["nlp", "message"]] = frame[["nlp", "message"]].fillna("")
    return frame


# --------------------------------------------------------------------------- the table
def per_problem(rows: pd.DataFrame) -> pd.DataFrame:
    """Per problem: the default's status, NLP and mean step, the fastest converged configuration
    (status ok, finite time), its mean step, and the default's ratio to it (NaN unless both exist)."""
    out = []
    for label, group in rows[rows["status"] != SKIPPED].groupby("problem", sort=False):
        by_config = group.set_index("config")
        default = by_config.loc[DEFAULT] if DEFAULT in by_config.index else None
        converged = group[(group["status"] == "ok") & np.isfinite(group["mean_step_ms"].astype(float))]
        fastest = converged.loc[converged["mean_step_ms"].astype(float).idxmin()] if len(converged) else None
        default_ok = default is not None and default["status"] == "ok"
        out.append(
            {
                "family": group["family"].iloc[0],
                "problem": label,
                "default_status": "missing" if default is None else default["status"],
                "default_nlp": "" if default is None else default["nlp"],
                "default_ms": np.nan if default is None else float(default["mean_step_ms"]),
                "default_compile_s": np.nan if default is None else float(default.get("compile_s", np.nan)),
                "fastest": "" if fastest is None else fastest["config"],
                "fastest_ms": np.nan if fastest is None else float(fastest["mean_step_ms"]),
                "ratio": float(default["mean_step_ms"]) / float(fastest["mean_step_ms"])
                if default_ok and fastest is not None
                else np.nan,
                "default_failed_other_converged": not default_ok and fastest is not None,
            }
        )
    columns = ["family", "problem", "default_status", "default_nlp", "default_ms", "default_compile_s", "fastest"]
    return pd.DataFrame(out, columns=[*columns, "fastest_ms", "ratio", "default_failed_other_converged"])


def _ms(value: float) -> str:
    return "—" if not np.isfinite(value) else f"{value:.3g}"


def distribution(table: pd.DataFrame, worst: int = 3) -> list[str]:
    """The summary lines: share within WITHIN, the worst problems, the default's failures."""
    rated = table[np.isfinite(table["ratio"].astype(float))]
    within = int((rated["ratio"] <= WITHIN).sum())
    lines = [
        f"- problems: {len(table)}; the default converged on {int((table['default_status'] == 'ok').sum())}",
        f"- default within {WITHIN}x of the fastest converged configuration: {within} of {len(rated)}"
        + (f" ({within / len(rated):.0%})" if len(rated) else ""),
    ]
    if len(rated):
        top = rated.sort_values("ratio", ascending=False).head(worst)
        named = ", ".join(f"`{r.problem}` {r.ratio:.2f} (`{r.fastest}`)" for r in top.itertuples())
        lines.append(f"- worst ratios: {named}")
    failed = table[table["default_failed_other_converged"].astype(bool)]
    names = ", ".join(f"`{p}` ({s})" for p, s in zip(failed["problem"], failed["default_status"]))
    lines.append(f"- the default did not converge (limit or worse) while another configuration did: {len(failed)}")
    if len(failed):
        lines[-1] += f": {names}"
    return lines


def markdown(rows: pd.DataFrame, command: str, steps: int, rounds: int) -> str:
    """The document: how it was made, the per-problem table, the distribution (all, and per family)."""
    table = per_problem(rows)
    info = machine()
    cells = (
        [
            f"`{r.problem}`",
            r.family,
            r.default_status,
            r.default_nlp,
            _ms(r.default_ms),
            _ms(r.default_compile_s),
            f"`{r.fastest}`" if r.fastest else "—",
            _ms(r.fastest_ms),
            "—" if not np.isfinite(r.ratio) else f"{r.ratio:.2f}",
        ]
        for r in table.itertuples()
    )
    columns = [
        "problem",
        "family",
        "default status",
        "NLP chosen",
        "default ms",
        "default compile s",
        "fastest converged",
        "ms",
        "ratio",
    ]
    parts = [
        "# `sur`'s defaults on random and shipped problems (closed loop)\n",
        f"Made by `{command}` on {now_iso()} ({info['cpu']}, {info['cores']} cores): closed loops of "
        f"{steps} samples, configurations {', '.join(f'`{c}`' for c in sorted(set(rows['config'])))} "
        f"compiled once per problem and timed interleaved ({rounds} round{'s' * (rounds != 1)}, each "
        "configuration's best; "
        f"one other than the default more than {SLOW:g} times the best after a round is not run again). "
        "Times are mean ms per step; `fastest converged` is the fastest configuration whose steps were "
        "all `ok`. The default's compile time includes `nlp=auto`'s warm-up and the C compiler for "
        "libraries not yet in the cache (which the configurations after it may then load).\n",
        markdown_grid(columns, cells) + "\n",
    ]
    skipped = rows[rows["status"] == SKIPPED]
    if len(skipped):
        named = ", ".join(f"`{p}` ({m})" for p, m in zip(skipped["problem"], skipped["message"]))
        parts.append(f"Not run: {named}.\n")
    parts += [
        "## Distribution\n",
        "All problems:\n",
        "\n".join(distribution(table)) + "\n",
    ]
    for family, group in table.groupby("family", sort=False):
        if len(group) < len(table):
            parts += [f"`{family}` only:\n", "\n".join(distribution(group)) + "\n"]
    return "\n".join(parts)


# --------------------------------------------------------------------------- command line
@contextmanager
def _jit(mode: str) -> Iterator[None]:
    """``off``: sur's jit=auto stays interpreted (``$MIOCP_BENCH_JIT=off``) for the study's length."""
    saved = os.environ.get(JIT_ENV)
    if mode == "off":
        os.environ[JIT_ENV] = "off"
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop(JIT_ENV, None)
        else:
            os.environ[JIT_ENV] = saved


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m tools.defaults_study", description=__doc__.split("\n")[0])
    parser.add_argument("--instances", type=int, default=30, help="random_switched instances, seeds 0..K-1 (30)")
    parser.add_argument("--steps", type=_positive_int, default=10, help="closed-loop samples per run (10)")
    parser.add_argument("--rounds", type=_positive_int, default=3, help="interleaved timing rounds (3)")
    parser.add_argument("--library", default="all", help="shipped scenarios: all, none, or a comma-separated list")
    parser.add_argument("--vehicle", action=argparse.BooleanOptionalAction, default=True, help="include vehicle_gears")
    parser.add_argument("--configs", default=",".join(CONFIGS), help="sur configurations, the default `sur` first")
    parser.add_argument(
        "--jit", choices=("auto", "off"), default="auto", help="off: nothing compiled to C (jit=off variants dropped)"
    )
    parser.add_argument("--n-intervals", type=_positive_int, help="N of the random instances (default: the seed's)")
    parser.add_argument("--out", type=Path, default=Path("defaults_random.md"), help="the Markdown file (.csv beside)")
    return parser


def _options(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> tuple[argparse.Namespace, list[str]]:
    """The parsed arguments and the library scenarios, checked (parser.error: exit 2)."""
    args = parser.parse_args(argv)
    if args.instances < 0:
        parser.error(f"--instances: expected an integer >= 0, got {args.instances}")
    try:
        args.configs = [c.strip() for c in split_top_level(args.configs) if c.strip()]
    except SpecError as exc:
        parser.error(f"--configs: {exc}")
    if not args.configs or args.configs[0] != DEFAULT:
        parser.error(f"--configs: the first configuration must be the default {DEFAULT!r}, got {args.configs[:1]}")
    for config in args.configs:
        try:
            name, options = solvers.parse_spec(config)
            solvers.create(name, **options)
        except Exception as exc:  # noqa: BLE001 - any rejection of a spec is the usage error
            parser.error(f"--configs: {config!r}: {exc}")
    if args.jit == "off":
        args.configs = [c for c in args.configs if "jit=off" not in c.replace(" ", "")]
    known = library_names()
    library = known if args.library == "all" else [] if args.library == "none" else args.library.split(",")
    unknown = [name for name in library if name not in known]
    if unknown:
        parser.error(f"--library: unknown scenario {unknown[0]!r} (known: {', '.join(known)})")
    if not (args.instances or library or args.vehicle):
        parser.error("nothing to run: --instances 0, --library none and --no-vehicle")
    return args, library


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args, library = _options(parser, argv)
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"--out: cannot create {args.out.parent}: {exc}")
    random_options = {"n_intervals": args.n_intervals} if args.n_intervals else {}
    items = list(problems(args.instances, library, args.vehicle, random_options))
    with _jit(args.jit):
        rows = run_study(items, args.configs, args.steps, args.rounds, lambda s: print(s, file=sys.stderr, flush=True))
    command = "python -m tools.defaults_study " + " ".join(sys.argv[1:] if argv is None else argv)
    rows.to_csv(args.out.with_suffix(".csv"), index=False)
    text = markdown(rows, command, args.steps, args.rounds)
    atomic_write_text(args.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
