"""A run plan: the suite and its cases, bound to a results folder (``DIR/plan.json``).

``miocp-bench run`` writes the plan before the first run, so that ``--resume DIR`` alone knows
which cases the interrupted run was going to do. A plan read back is checked like a suite file
(it may come from another machine): every case's scenario, options and solver spec as ``run``
checks them, names and seeds of the types the run id needs, sizes within the limits.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from formulations.spec import spec_label

from .inputs import InputError, loads_json, read_text
from .runner import Case, suite_cases
from .storage import atomic_write_text
from .suite import (
    Suite,
    SuiteError,
    check_repetitions,
    check_solver_spec,
    check_timeout,
    plain_value,
    scenario_entry,
    solver_spec,
)

PLAN_FILE = "plan.json"
MAX_CASES = 100_000
"""Most cases a plan (or a suite) may hold."""
MAX_TEXT_CHARS = 10_000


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
        return cls(suite, directory, suite_cases(suite), resume, list(argv or []))

    def write(self) -> None:
        data = {
            "suite": self.suite.name,
            "description": self.suite.description,
            "source": self.suite.source,
            "timeout_s": self.suite.timeout_s,
            "repetitions": self.suite.repetitions,
            "cases": [asdict(c) for c in self.cases],
        }
        atomic_write_text(self.directory / PLAN_FILE, json.dumps(data, indent=1) + "\n")

    @classmethod
    def read(cls, directory: Path, argv: list[str] | None = None) -> RunPlan:
        """The plan stored in ``directory`` (for ``--resume DIR`` with no new selection), checked
        like a suite file: a plan written elsewhere is input (:func:`check_plan`)."""
        path = directory / PLAN_FILE
        if not path.exists():
            raise SuiteError(f"--resume: {directory} has no {PLAN_FILE}; give the suite or selection again")
        try:
            data = loads_json(read_text(path, "plan", folder=directory), str(path))
        except InputError as exc:
            raise SuiteError(f"--resume: {exc}") from None
        suite, cases = check_plan(data, str(path))
        return cls(suite, directory, cases, True, list(argv or []))


_PLAN_KEYS = {"suite", "description", "source", "timeout_s", "repetitions", "cases"}
_CASE_KEYS = {f.name for f in fields(Case)}


def _text(data: dict, key: str, where: str, required: bool = False) -> str:
    value = data.get(key, None if required else "")
    if not isinstance(value, str) or len(value) > MAX_TEXT_CHARS:
        raise SuiteError(f"{where}: {key}: must be a string of at most {MAX_TEXT_CHARS} characters, got {value!r:.80}")
    return value


def _case(entry: Any, where: str, checked: set[str]) -> Case:
    """One stored case, with the checks a suite's entries get: the scenario and its options
    against the builder, the solver spec as ``--solver`` checks it."""
    if not isinstance(entry, dict) or set(entry) - _CASE_KEYS or not {"scenario", "solver"} <= set(entry):
        raise SuiteError(
            f"{where}: must be an object with scenario, solver and some of "
            f"{', '.join(sorted(_CASE_KEYS))}, got {entry!r:.120}"
        )
    try:
        case = Case(**entry)
    except (TypeError, ValueError) as exc:
        raise SuiteError(f"{where}: {exc}") from None
    for key in ("options", "scenario_options"):
        if not all(isinstance(k, str) and plain_value(v) for k, v in getattr(case, key).items()):
            raise SuiteError(f"{where}: {key}: option values must be strings, numbers, booleans or arrays of them")
    scenario = "scenario " + spec_label(case.scenario, case.scenario_options)
    if scenario not in checked:  # each distinct scenario and solver spec is checked once
        scenario_entry(case.scenario, case.scenario_options, f"{where}: scenario")
        checked.add(scenario)
    spec = solver_spec(case.solver, case.options)
    if "solver " + spec not in checked:
        check_solver_spec(spec, f"{where}: solver")
        checked.add("solver " + spec)
    return case


def check_plan(data: Any, where: str) -> tuple[Suite, list[Case]]:
    """The suite and cases of a plan's JSON, every field checked (SuiteError naming it)."""
    if not isinstance(data, dict):
        raise SuiteError(f"--resume: {where}: must be a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - _PLAN_KEYS)
    if unknown:
        raise SuiteError(f"--resume: {where}: unknown key {unknown[0]!r:.80} (known: {', '.join(sorted(_PLAN_KEYS))})")
    where = f"--resume: {where}"
    name = _text(data, "suite", where, required=True)
    if not name.strip():
        raise SuiteError(f"{where}: suite: must be a non-empty name")
    timeout = data.get("timeout_s")
    timeout = None if timeout is None else check_timeout(timeout, f"{where}: timeout_s")
    repetitions = check_repetitions(data.get("repetitions", 1), f"{where}: repetitions")
    listed = data.get("cases")
    if not isinstance(listed, list) or len(listed) > MAX_CASES:
        raise SuiteError(f"{where}: cases: must be a list of at most {MAX_CASES:,} cases")
    checked: set[str] = set()
    cases = [_case(entry, f"{where}: cases[{i}]", checked) for i, entry in enumerate(listed)]
    suite = Suite(name, (), _text(data, "description", where), repetitions, timeout, _text(data, "source", where))
    return suite, cases
