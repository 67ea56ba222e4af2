"""Run cases (scenario x solver x options x mode x seed) and store one results row per run.

A failing run never stops the others: a build, compile or solve error becomes a row with
``status = error`` and the message in ``error``; a crashed or hung worker process becomes an
``error`` or ``timeout`` row (:mod:`benchmark.executor`, which runs many cases).
"""

from __future__ import annotations

import functools
import hashlib
import json
import random
import re
import time
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from datetime import UTC, datetime
from typing import Any

import numpy as np
import pandas as pd

import formulations
import solvers
from formulations.errors import LimitError
from formulations.fingerprint import problem_fingerprint
from formulations.limits import check_nlp_memory
from formulations.problem import Problem, ProblemError
from formulations.registry import ProblemPluginError
from formulations.spec import ScenarioSpec, canonical_text, options_json
from solvers import SolverSpec

from ..contract import ResultRow
from ..store.inputs import MAX_NAME_CHARS
from ..store.metadata import package_version
from .metrics import metrics
from .simulate import MODES, NoPlanError, PlantStateError, Trajectory, closed_loop, open_loop, worst_status

_FILE_SAFE = re.compile(r"[^A-Za-z0-9_.\-]")


def _digest(options: dict) -> str:
    return hashlib.sha1(json.dumps(options, sort_keys=True, default=str).encode()).hexdigest()[:8]


def file_name_part(name: str) -> str:
    """``name`` with what a file name must not hold replaced (``:`` by ``.``, anything else
    outside ``[A-Za-z0-9_.-]`` and a leading dot by ``_``, plus a digest of the original so two
    names stay two). Such a part never holds a separator or is ``..``."""
    plain = name.replace(":", ".")
    safe = _FILE_SAFE.sub("_", plain)
    safe = "_" + safe[1:] if safe.startswith(".") else safe
    return safe if safe == plain else f"{safe[:100]}.{_digest({'name': name})[:6]}"


@dataclass(frozen=True)
class Case:
    """One run: a scenario with its options, a solver with its options, open or closed loop, a seed."""

    scenario: str
    solver: str
    options: dict = field(default_factory=dict, hash=False)
    mode: str = "closed_loop"
    seed: int = 0
    scenario_options: dict = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        """Every field of the type the run id and the worker rely on (a case may come from a
        plan.json written elsewhere): a TypeError or ValueError naming the field."""
        for name in ("scenario", "solver"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip() or len(value) > MAX_NAME_CHARS:
                raise TypeError(f"{name}: expected a name of at most {MAX_NAME_CHARS} characters, got {value!r:.80}")
        for name in ("options", "scenario_options"):
            if not isinstance(getattr(self, name), dict):
                raise TypeError(f"{name}: expected a table of options, got {getattr(self, name)!r:.80}")
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {self.mode!r:.80}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**32:
            raise TypeError(f"seed: expected an integer in [0, 2**32), got {self.seed!r:.80}")

    @property
    def run_id(self) -> str:
        """The case's identity (and its trajectory's file name): every field of the case. Cases
        made by :func:`expand` hold their solver options in canonical form, so one configuration
        has one run id (``options`` is hashed as it is: a case of another spelling, e.g. from a
        plan an earlier version wrote, keeps the id that spelling had)."""
        scenario = file_name_part(self.scenario)
        if self.scenario_options:
            scenario += f"-{_digest(self.scenario_options)}"
        return f"{scenario}-{file_name_part(self.solver)}-{_digest(self.options)}-{self.mode}-s{self.seed}"

    @property
    def scenario_label(self) -> str:
        """``scenario[k=v,...]`` (keys sorted), plain ``scenario`` without options."""
        return self.scenario_spec.label

    @classmethod
    def of(cls, scenario: ScenarioSpec, solver: SolverSpec, mode: str = "closed_loop", seed: int = 0) -> Case:
        """The case of a scenario and a solver read at the edge (their canonical options), carrying both specs."""
        case = cls(scenario.name, solver.name, dict(solver.options), mode, seed, dict(scenario.options))
        return case.carrying(scenario, solver)

    def carrying(self, scenario: ScenarioSpec | None = None, solver: SolverSpec | None = None) -> Case:
        """This case with the specs it was read with (of its own fields: a stored plan's case, once
        checked), so that nothing reads them again; returns the case."""
        if scenario is not None:
            self.__dict__["scenario_spec"] = scenario
        if solver is not None:
            self.__dict__["solver_spec"] = solver
        return self

    @functools.cached_property
    def scenario_spec(self) -> ScenarioSpec:
        """The case's scenario with its options (made once, from the fields unless the case carries one)."""
        return ScenarioSpec(self.scenario, self.scenario_options)

    @functools.cached_property
    def solver_spec(self) -> SolverSpec:
        """The case's solver with its options, typed and canonical (made once: the solver is constructed
        once per process, see :meth:`~solvers.SolverSpec.solver`)."""
        return SolverSpec.of(self.solver, self.options)

    def __getstate__(self) -> dict[str, Any]:
        """A pickled case (sent to a Dask worker) holds its fields; the specs are made again there."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


ScenarioEntry = str | tuple[str, Mapping[str, Any]] | ScenarioSpec
"""A scenario as a name, or a name with its options (already checked: a ScenarioSpec)."""


def _scenario_spec(entry: ScenarioEntry) -> ScenarioSpec:
    if isinstance(entry, ScenarioSpec):
        return entry
    return ScenarioSpec(entry, {}) if isinstance(entry, str) else ScenarioSpec(entry[0], dict(entry[1]))


PROBLEMS: dict[tuple[str, str, int | None], Problem] = {}
"""The problems this process built, by scenario, options (canonical JSON) and seed (None: a
scenario that is not seeded), so that each is built once per process: the plan's expansion and an
in-process run share one; a run forked from the fork server starts from the server's (a copy). A
command is one process; a long-lived one that runs many scenarios in turn may clear it."""


def scenario_problem(scenario: formulations.Scenario, options: Mapping[str, Any], seed: int | None) -> Problem:
    """``scenario.build(options, seed)``, once per process (:data:`PROBLEMS`); a failed build is not kept."""
    key = (scenario.name, options_json(options), seed if scenario.seeded else None)
    problem = PROBLEMS.get(key)
    if problem is None:
        problem = PROBLEMS[key] = scenario.build(options, seed=seed)
    return problem


def _expansion_problem(spec: ScenarioSpec) -> Problem | None:
    """The problem solvers expand their options on (``fixed``: one run per mode); None for a
    scenario that does not build, a broken plugin or a builder whose problem fails its checks (its
    runs become error rows that say why, the other scenarios run). An unknown name, an unknown
    option, a value of the wrong type or a size over a limit is the user's: a ProblemError, raised."""
    try:
        scenario = formulations.get(spec.name)
    except ProblemPluginError:
        return None
    scenario.check_options(spec.options)
    try:
        return scenario_problem(scenario, spec.options, 0)
    except LimitError:
        raise
    except ProblemError:
        return None


spec_text = canonical_text
"""An option value as the canonical spec writes it (:func:`formulations.spec.canonical_text`)."""


def canonical_options(solver: str | type[solvers.Solver], options: Mapping[str, Any]) -> dict[str, Any]:
    """One configuration, one spelling: the canonical options of :class:`~solvers.SolverSpec`
    (``sur``, ``sur[preset=fast]`` and ``sur[max_iter=3000]`` are all ``{}``; ``sur[preset=paper]``
    stays ``{"preset": "paper"}``; options the solver refuses are kept as given)."""
    return dict(SolverSpec.of(solver, options).options)


def options_column(solver: str, options: Mapping[str, Any]) -> str:
    """The ``options`` column of a run of ``solver`` with ``options`` (:attr:`~solvers.SolverSpec.options_json`)."""
    return SolverSpec.of(solver, options).options_json


def _int_or_none(text: Any) -> int | None:
    try:
        return int(text) or None
    except (TypeError, ValueError):
        return None  # not a number: the solver's own check names it


def _solver_spec(spec: str | SolverSpec) -> SolverSpec:
    """A SolverSpec as it is, or read from ``NAME[k=v,...]``; an unknown name or a malformed spec
    raises SolverError (a broken plugin and refused options become error rows)."""
    spec = spec if isinstance(spec, SolverSpec) else SolverSpec.parse(spec)
    if spec.solver_class is None and spec.error is not None and not spec.broken:
        raise spec.error
    return spec


def _variants(spec: SolverSpec, problem: Problem | None) -> list[SolverSpec]:
    """The configurations one solver spec stands for on ``problem`` (:meth:`~solvers.Solver.expand_options`)."""
    if spec.solver_class is None or problem is None:
        return [spec]
    given = dict(spec.given)
    options = spec.solver_class.expand_options(problem, given)
    return [spec if dict(v) == given else SolverSpec.of(spec.name, v) for v in options]


def expand(
    scenarios: Sequence[ScenarioEntry],
    solver_specs: Sequence[str | SolverSpec],
    mode: str = "closed_loop",
    seeds: Iterable[int] = (0,),
) -> list[Case]:
    """All cases of a matrix, each solver's options in canonical form (:class:`~solvers.SolverSpec`:
    one configuration however it is spelled is one case); unknown scenario or solver names raise
    (ProblemError / SolverError)."""
    if mode not in MODES:
        raise ProblemError(f"mode: unknown mode {mode!r} (known: {', '.join(MODES)})")
    specs = [_solver_spec(spec) for spec in solver_specs]
    seeds = list(seeds)
    cases = []
    for entry in scenarios:
        scenario = _scenario_spec(entry)
        problem = _expansion_problem(scenario)
        for spec in specs:
            if problem is not None:  # a graph this machine cannot hold: refused before any run
                check_nlp_memory(problem, _int_or_none(spec.given.get("substeps")))
            cases += [Case.of(scenario, v, mode, seed) for v in _variants(spec, problem) for seed in seeds]
    unique = {c.run_id: c for c in cases}  # a case asked for twice runs once
    return list(unique.values())


def _row_case(row: Mapping[Hashable, Any]) -> Case | None:
    """The case a stored row is a run of, with the options of its ``options`` column (the canonical
    JSON of :func:`options_column`); None for a row that does not describe one."""
    try:
        options, scenario_options = json.loads(row["options"] or "{}"), json.loads(row["scenario_options"] or "{}")
        if not isinstance(options, dict):
            return None
        seed = int(row["seed"])
        return Case(row["scenario"], row["solver"], options, row["mode"], seed, scenario_options)
    except (KeyError, TypeError, ValueError):
        return None


def stored_identities(rows: pd.DataFrame, run_ids: set[str]) -> set[str]:
    """``run_ids`` (of stored runs that are complete) and the canonical run id of each of their
    rows: a row that an earlier version stored under its options as written (``sur[max_iter=3000]``)
    is recognised as the canonical case (``sur``) by ``--resume``."""
    found, canonical = set(run_ids), {}
    for row in rows[rows["run_id"].isin(run_ids)].to_dict("records"):
        case = _row_case(row)
        if case is None:
            continue
        key = (case.solver, row["options"])
        if key not in canonical:
            canonical[key] = canonical_options(case.solver, case.options)
        found.add(Case(case.scenario, case.solver, canonical[key], case.mode, case.seed, case.scenario_options).run_id)
    return found


def build_problem(case: Case) -> Problem:
    """The case's problem with its options, built once per process (:func:`scenario_problem`); a
    seeded scenario (a generated one) is built with the case's seed unless its options give one. A
    ProblemError names the scenario and its options."""
    try:
        return scenario_problem(formulations.get(case.scenario), case.scenario_options, case.seed)
    except ProblemPluginError:
        raise  # it names the scenario, its options and where it comes from
    except ProblemError as exc:
        raise ProblemError(f"scenario {case.scenario_label} does not build: {exc}") from None


def _family(scenario: str) -> str:
    try:
        return formulations.get(scenario).problem
    except ProblemError:
        return ""


def new_row(case: Case) -> ResultRow:
    """A case's row before (or without) any result: its identifying columns set, the others missing."""
    return ResultRow(
        problem=_family(case.scenario),
        scenario=case.scenario,
        scenario_options=case.scenario_spec.options_json,
        solver=case.solver,
        options=case.solver_spec.options_json,
        mode=case.mode,
        seed=case.seed,
        version=package_version(),
        started_at=datetime.now(UTC).isoformat(timespec="seconds"),
        run_id=case.run_id,
    )


def base_row(case: Case) -> dict:
    """:func:`new_row` as the dict a store appends (every column of the contract)."""
    return new_row(case).to_dict()


def seed_everything(solver: solvers.Solver, seed: int) -> None:
    """The run's seed for the solver: ``solver.seed`` (read it in ``compile``), and Python's and
    NumPy's global generators, so that a randomized plugin gives one reproducible row per
    repetition even if it draws from them."""
    solver.seed = int(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)


def _record(row: ResultRow, problem: Problem, traj: Trajectory) -> pd.DataFrame:
    """The run's metrics, status (the worst of its steps) and first failed step into ``row``;
    returns its trajectory as a frame."""
    row.update(metrics(problem, traj))
    row.status = worst_status(traj.step_status)
    failed = [(t, s, m) for t, s, m in zip(traj.t_s, traj.step_status, traj.step_message) if s != "ok"]
    if failed:
        t, s, m = failed[0]
        row.error = f"{len(failed)} of {traj.n_steps} steps not ok; first at t = {t:.2f} s: {s} {m}".strip()
    return traj.to_frame(problem)


def run_case(case: Case, problem: Problem | None = None) -> tuple[dict, pd.DataFrame | None]:
    """Run one case in this process; always returns a row (status error with the message if
    anything failed), every column of the contract (:class:`~benchmark.contract.ResultRow`). The
    harness calls it inside a worker process (:mod:`benchmark.executor`)."""
    row = new_row(case)
    frame = None
    try:
        problem = problem or build_problem(case)
        row.problem = problem.name
        row.problem_fingerprint = problem_fingerprint(problem)
        availability = solvers.availability(case.solver)  # PluginError if it fails to load or available() raises
        if not availability:
            raise solvers.SolverError(f"{case.solver} is unavailable here: {availability.value}")
        solver = case.solver_spec.solver()  # PluginError if its __init__ raised
        if not getattr(solver.capabilities, case.mode):
            raise solvers.SolverError(f"{case.solver} does not run {case.mode.replace('_', ' ')} (its capabilities)")
        if problem.free_end_time is not None and not solver.capabilities.free_end_time:
            raise solvers.SolverError(f"{case.solver} does not optimise a free end time (its capabilities)")
        row.options = solver.options_json()
        seed_everything(solver, case.seed)
        start = time.perf_counter()
        compiled = solver.compile(problem)
        compile_s = row.compile_s = time.perf_counter() - start
        try:
            traj = (closed_loop if case.mode == "closed_loop" else open_loop)(problem, compiled, compile_s=compile_s)
        except PlantStateError as exc:  # stopped: the steps before are the run's
            frame = _record(row, problem, exc.trajectory)
            row.status = "error"
            row.error = "; ".join(filter(None, [str(exc), row.error]))
        else:
            frame = _record(row, problem, traj)
    except NoPlanError as exc:  # e.g. infeasible or timed out on the first step: the solver's verdict
        row.status = exc.status
        row.error = str(exc)
    except Exception as exc:  # noqa: BLE001 - every failure becomes a visible row
        row.status = "error"
        row.error = f"{type(exc).__name__}: {exc}"
    return row.to_dict(), frame
