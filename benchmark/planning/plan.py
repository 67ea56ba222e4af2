"""A run plan: the suite and its cases, bound to a results folder (``DIR/plan.json``).

``miocp-bench run`` writes the plan before the first run, so that ``--resume DIR`` alone knows
which cases the interrupted run was going to do. A plan read back is checked like a suite file
(it may come from another machine): every case's scenario, options and solver spec as ``run``
checks them, names and seeds of the types the run id needs, sizes within the limits.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ..run.runner import Case, expand
from ..store.inputs import InputError, loads_json, read_text
from ..store.storage import atomic_write_text
from .suite import Suite, SuiteError, check_repetitions, check_timeout, scenario_entry, table_solver_spec

PLAN_FILE = "plan.json"
MAX_CASES = 100_000
"""Most cases a suite may declare and expand to, and a plan hold: checked when the suite is
expanded (before anything is written or run) and when a plan is read."""
PLAN_CASE_BYTES = 1_000
"""Room per case in plan.json: a case is written on one line of 100 to 250 bytes."""
MAX_PLAN_BYTES = MAX_CASES * PLAN_CASE_BYTES
"""Largest plan.json read, sized from :data:`MAX_CASES`: a plan the harness writes is resumable."""
_RESUME_ROOM = 1_000
"""A plan is written only when it is this much below MAX_PLAN_BYTES: room for the ``--timeout``
a later ``--resume`` may store in it."""
MAX_TEXT_CHARS = 10_000


def suite_cases(suite: Suite) -> list[Case]:
    """Every case of a suite: each matrix expanded, times the repetitions (seeds 0 .. n-1), in order."""
    cases: dict[str, Case] = {}
    for matrix in suite.matrices:
        for case in expand(matrix.scenarios, matrix.solvers, matrix.mode, range(suite.repetitions)):
            cases.setdefault(case.run_id, case)
    return list(cases.values())


@dataclass
class RunPlan:
    """The cases one ``run`` invocation executes into ``directory``."""

    suite: Suite
    directory: Path
    cases: list[Case] = field(default_factory=list)
    resume: bool = False
    argv: list[str] = field(default_factory=list)

    @classmethod
    def of_suite(cls, suite: Suite, directory: Path, resume: bool = False, argv: list[str] | None = None) -> RunPlan:
        """The suite's cases, refused (SuiteError) unless ``--resume`` could read their plan back:
        at most :data:`MAX_CASES` cases (counted before the suite is expanded and after), a plan
        file within :data:`MAX_PLAN_BYTES`, names and texts that :func:`check_plan` takes."""
        where = f"suite {suite.name!r}" + (f" in {suite.source}" if suite.source[:6] not in ("", "suite ") else "")
        check_case_count(declared_cases(suite), f"{where} declares", "(scenarios x solvers x repetitions)")
        plan = cls(suite, directory, suite_cases(suite), resume, list(argv or []))
        check_case_count(len(plan.cases), f"{where} expands to", "(a solver such as fixed runs once per mode)")
        _check_header(plan._header(), where)
        size = len(plan.text().encode("utf-8"))
        if size > MAX_PLAN_BYTES - _RESUME_ROOM:
            raise SuiteError(
                f"{where}: its plan would be {size:,} bytes, more than --resume reads "
                f"({MAX_PLAN_BYTES:,}, benchmark.plan.MAX_PLAN_BYTES); split the suite"
            )
        return plan

    def _header(self) -> dict[str, Any]:
        return {
            "suite": self.suite.name,
            "description": self.suite.description,
            "source": self.suite.source,
            "timeout_s": self.suite.timeout_s,
            "repetitions": self.suite.repetitions,
        }

    def text(self) -> str:
        """plan.json's text: the suite's fields, then one case per line (the file grows by about
        a case's size per case, so :data:`MAX_CASES` cases stay within :data:`MAX_PLAN_BYTES`).
        No value is NaN (every source refuses it); inf, which only a ``FloatOrInf`` option takes,
        is written as Python's JSON writes it (``Infinity``) and read back the same."""
        try:
            head = "".join(f"{json.dumps(k)}: {json.dumps(v, allow_nan=False)},\n" for k, v in self._header().items())
            cases = ",\n".join(_case_json(c) for c in self.cases)
        except (TypeError, ValueError) as exc:  # not JSON: checked input never gets here
            raise SuiteError(f"suite {self.suite.name}: its plan is not JSON: {exc}") from None
        return "{\n" + head + '"cases": [\n' + cases + "\n]}\n"

    def write(self) -> None:
        atomic_write_text(self.directory / PLAN_FILE, self.text())

    @classmethod
    def read(cls, directory: Path, argv: list[str] | None = None) -> RunPlan:
        """The plan stored in ``directory`` (for ``--resume DIR`` with no new selection), checked
        like a suite file: a plan written elsewhere is input (:func:`check_plan`)."""
        path = directory / PLAN_FILE
        if not path.exists():
            raise SuiteError(f"--resume: {directory} has no {PLAN_FILE}; give the suite or selection again")
        try:
            text = read_text(
                path, "plan", folder=directory, limit=MAX_PLAN_BYTES, limit_name="benchmark.plan.MAX_PLAN_BYTES"
            )
            data = loads_json(text, str(path))
        except InputError as exc:
            raise SuiteError(f"--resume: {exc}") from None
        suite, cases = check_plan(data, str(path))
        return cls(suite, directory, cases, True, list(argv or []))


def declared_cases(suite: Suite) -> int:
    """The cases a suite declares, before it is expanded (nothing built): each distinct
    ``[[matrix]]`` block's scenarios x distinct solver specs, times the repetitions."""
    blocks = {(tuple(s.label for s in m.scenarios), tuple(dict.fromkeys(m.solvers)), m.mode) for m in suite.matrices}
    return sum(len(scenarios) * len(specs) for scenarios, specs, _ in blocks) * suite.repetitions


def check_case_count(count: int, what: str, why: str) -> None:
    """A SuiteError unless ``count`` is at most :data:`MAX_CASES` (``what`` and ``why`` start and end the message)."""
    if count > MAX_CASES:
        raise SuiteError(
            f"{what} {count:,} cases {why}, more than {MAX_CASES:,} (benchmark.plan.MAX_CASES); "
            "split the suite or lower --repetitions"
        )


_PLAN_KEYS = {"suite", "description", "source", "timeout_s", "repetitions", "cases"}
_CASE_FIELDS = tuple(f.name for f in fields(Case))
_CASE_KEYS = set(_CASE_FIELDS)


def _case_json(case: Case) -> str:
    """A case as one line of JSON (its fields in order; not ``asdict``, which copies every value)."""
    return json.dumps({k: getattr(case, k) for k in _CASE_FIELDS}, ensure_ascii=False)


def _text(data: dict, key: str, where: str, required: bool = False) -> str:
    value = data.get(key, None if required else "")
    if not isinstance(value, str) or len(value) > MAX_TEXT_CHARS:
        raise SuiteError(f"{where}: {key}: must be a string of at most {MAX_TEXT_CHARS} characters, got {value!r:.80}")
    return value


def _case(entry: Any, where: str, checked: dict[str, Any]) -> Case:
    """One stored case, with the checks a suite's entries get: the scenario and its options
    against the builder, the solver and its options as a suite's solver table; the case carries
    the solver spec read (each distinct one read once)."""
    if not isinstance(entry, dict) or set(entry) - _CASE_KEYS or not {"scenario", "solver"} <= set(entry):
        raise SuiteError(
            f"{where}: must be an object with scenario, solver and some of "
            f"{', '.join(sorted(_CASE_KEYS))}, got {entry!r:.120}"
        )
    try:
        case = Case(**entry)
    except (TypeError, ValueError) as exc:
        raise SuiteError(f"{where}: {exc}") from None
    scenario = "scenario " + _identity(case.scenario, case.scenario_options)
    if scenario not in checked:  # each distinct scenario and solver spec is checked once
        scenario_entry(case.scenario, case.scenario_options, f"{where}: scenario")
        checked[scenario] = None
    solver = "solver " + _identity(case.solver, case.options)
    if solver not in checked:
        checked[solver] = table_solver_spec(case.solver, case.options, f"{where}: solver")
    return case.carrying(solver=checked[solver])


def _identity(name: str, options: dict) -> str:
    """What a stored scenario or solver is, exactly as stored (two spellings are checked twice)."""
    return repr((name, sorted(options.items())))  # 1, 1.0, "1" and True stay apart


def _check_header(data: dict, where: str) -> Suite:
    """The suite of a plan's fields other than its cases (those a suite gives it), checked."""
    name = _text(data, "suite", where, required=True)
    if not name.strip():
        raise SuiteError(f"{where}: suite: must be a non-empty name")
    timeout = data.get("timeout_s")
    timeout = None if timeout is None else check_timeout(timeout, f"{where}: timeout_s")
    repetitions = check_repetitions(data.get("repetitions", 1), f"{where}: repetitions")
    return Suite(name, (), _text(data, "description", where), repetitions, timeout, _text(data, "source", where))


def check_plan(data: Any, where: str) -> tuple[Suite, list[Case]]:
    """The suite and cases of a plan's JSON, every field checked (SuiteError naming it)."""
    if not isinstance(data, dict):
        raise SuiteError(f"--resume: {where}: must be a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - _PLAN_KEYS)
    if unknown:
        raise SuiteError(f"--resume: {where}: unknown key {unknown[0]!r:.80} (known: {', '.join(sorted(_PLAN_KEYS))})")
    where = f"--resume: {where}"
    suite = _check_header(data, where)
    listed = data.get("cases")
    if not isinstance(listed, list) or len(listed) > MAX_CASES:
        raise SuiteError(f"{where}: cases: must be a list of at most {MAX_CASES:,} cases (benchmark.plan.MAX_CASES)")
    checked: dict[str, Any] = {}
    cases = [_case(entry, f"{where}: cases[{i}]", checked) for i, entry in enumerate(listed)]
    return suite, cases
