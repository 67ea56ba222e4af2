"""The option groups that backends share (solvers/options.py): None is the problem's own, the
spellings of earlier versions still work, and every backend runs every inherited check."""

from __future__ import annotations

import dataclasses
import json

import pytest

import solvers
from solvers.options import DiscretisationOptions, IpoptOptions, MipGapOptions, TimeLimitOptions

GROUPS = {
    DiscretisationOptions: [("substeps", -1, "substeps"), ("integrator", "leapfrog", "integrator")],
    TimeLimitOptions: [("time_limit_s", 0.0, "time_limit_s"), ("time_limit_s", float("nan"), "time_limit_s")],
    IpoptOptions: [("max_iter", 0, "max_iter"), ("tol", 1.5, "tol")],
    MipGapOptions: [("gap", -1e-3, "gap"), ("abs_gap", float("nan"), "abs_gap")],
}
"""Per option group: (field, a bad value, a word the error names)."""


def _grouped_solvers() -> list[tuple[str, type, tuple]]:
    out = []
    for name in ("sur", "cia", "bnb", "bonmin", "scip", "highs", "greedy"):
        try:
            cls = solvers.get(name)
        except Exception:  # noqa: BLE001 - greedy is only there once the example plugin is installed
            continue
        for group, cases in GROUPS.items():
            if issubclass(cls.Options, group):
                out += [(name, group, case) for case in cases]
    return out


@pytest.mark.parametrize("name, group, case", _grouped_solvers(), ids=lambda v: getattr(v, "__name__", str(v)))
def test_every_backend_runs_the_checks_of_the_groups_it_inherits(name, group, case):
    field, bad, word = case
    with pytest.raises(solvers.SolverError, match=word):
        solvers.create(name, **{field: bad})


def test_the_built_in_backends_share_the_groups():
    """The fields are written once: every backend with a discretisation inherits it."""
    for name in ("sur", "cia", "bnb", "bonmin", "scip", "highs"):
        options = solvers.get(name).Options
        assert issubclass(options, DiscretisationOptions), name
        assert issubclass(options, TimeLimitOptions), name
        fields = {f.name: f for f in dataclasses.fields(options)}
        assert fields["integrator"].default is None and fields["substeps"].default is None


@pytest.mark.parametrize("name", ["sur", "cia", "bnb", "highs"])
def test_none_and_the_old_spellings_mean_the_problems_own(name):
    for given in (
        {},
        {"integrator": "", "substeps": 0},
        {"integrator": "none", "substeps": "none"},
        {"integrator": "", "substeps": "0"},
    ):
        solver = solvers.create(name, **given)
        assert solver.options.integrator is None and solver.options.substeps is None, given
        assert json.loads(solver.options_json()) == {}, given  # the options column as before
    chosen = solvers.create(name, integrator="rk4", substeps="2")
    assert (chosen.options.integrator, chosen.options.substeps) == ("rk4", 2)
    assert json.loads(chosen.options_json()) == {"integrator": "rk4", "substeps": 2}


def test_a_backend_built_on_the_relaxed_nlp_uses_the_options_discretisation():
    import formulations

    problem = formulations.build("lotka_volterra")
    own = solvers.create("cia").compile(problem).nlp
    finer = solvers.create("cia", integrator="rk4", substeps=3).compile(problem).nlp
    assert own._phi.name() == f"phi_{problem.integrator}{problem.substeps}"  # the problem's own
    assert finer._phi.name() == "phi_rk43"
    assert own.expressions["g"].numel() == finer.expressions["g"].numel()  # the same rows


def _sur_option_table() -> list[list[str]]:
    """The rows of docs/fast_mpc.md's table of sur's options: option names, default, paper, meaning."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "fast_mpc.md").read_text(encoding="utf-8")
    section = text.split("## Options of `sur`", 1)[1].split("\n## ", 1)[0]
    rows = [line.strip().strip("|").split(" | ") for line in section.splitlines() if line.startswith("| `")]
    return [[cell.strip() for cell in row] for row in rows]


def test_the_docs_table_of_surs_options_is_its_options_dataclass():
    """Every field of SurOptions once in docs/fast_mpc.md, with its default and the paper preset's
    value as the dataclass and PRESETS have them (a new option fails here until it is documented)."""
    from formulations.spec import canonical_text
    from solvers.backends.sur import SurOptions, SurSolver

    default, paper = SurOptions(), SurSolver.typed_options({"preset": "paper"})
    named: list[str] = []
    for names, fast, preset, meaning in _sur_option_table():
        fields = [n.strip().strip("`") for n in names.split(",")]
        named += fields
        assert meaning, names
        if len(fields) > 1:  # the inherited ones, the same in both presets
            assert (fast, preset) == ("as before", "as before"), names
            continue
        assert fast == canonical_text(getattr(default, fields[0])), fields[0]
        assert preset in ("–", canonical_text(getattr(paper, fields[0]))), fields[0]
    assert sorted(named) == sorted(f.name for f in dataclasses.fields(SurOptions))
