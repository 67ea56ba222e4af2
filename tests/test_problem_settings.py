"""The settings beside a Problem (formulations.settings): discretisation, plant simulation, run length;
the Problem keywords of their former fields; the common options the registry gives builders; the
one type of every Problem attribute once built."""

from __future__ import annotations

import dataclasses
import inspect

import casadi as ca
import numpy as np
import pytest

import formulations
from formulations import Discretisation, PlantSimulation, Problem, ProblemError, ScenarioSettings, registry
from formulations.library.mintoc.egerstedt import egerstedt
from formulations.library.mintoc.fuller import fuller_soft
from formulations.library.mintoc.lotka_volterra import EULER_SUBSTEPS, lotka_volterra
from formulations.registry import DISCRETISATION_OPTIONS, builder
from tests.test_problem import tiny, tiny_kwargs

# --------------------------------------------------------------------------- the settings records


def test_defaults_are_the_former_problem_defaults():
    settings = ScenarioSettings()
    assert (settings.discretisation.integrator, settings.discretisation.substeps) == ("euler", 1)
    assert (settings.plant.integrator, settings.plant.substeps) == ("rk4", 4)
    assert settings.t_final_s is None
    assert settings.run_length_s(3.0) == 3.0
    assert ScenarioSettings(t_final_s=5).run_length_s(3.0) == 5.0


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: Discretisation("rk45"), "integrator"),
        (lambda: Discretisation("rk4", 0), "substeps"),
        (lambda: Discretisation("rk4", True), "substeps"),
        (lambda: Discretisation("rk4", 2.0), "substeps"),
        (lambda: PlantSimulation("midpoint"), "plant_integrator"),
        (lambda: PlantSimulation("rk4", -1), "plant_substeps"),
        (lambda: ScenarioSettings(t_final_s="long"), "t_final_s"),
        (lambda: ScenarioSettings(discretisation=PlantSimulation()), "discretisation"),
    ],
)
def test_a_bad_value_names_its_field(build, field):
    with pytest.raises(ProblemError, match=f"^{field}: "):
        build()


def test_settings_are_frozen_and_typed():
    settings = ScenarioSettings(Discretisation("rk4", np.int64(3)), t_final_s=np.int64(2))
    assert type(settings.discretisation.substeps) is int and type(settings.t_final_s) is float
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.discretisation.substeps = 4  # type: ignore[misc]
    assert str(settings.discretisation) == "rk4 x 3"


def test_override_replaces_only_what_is_given():
    base = ScenarioSettings(Discretisation("rk4", 2), PlantSimulation("euler", 3), 4.0)
    assert base.override() == base
    assert base.override(substeps=5, plant_integrator="rk4") == ScenarioSettings(
        Discretisation("rk4", 5), PlantSimulation("rk4", 3), 4.0
    )


# --------------------------------------------------------------------------- on a Problem


def test_the_former_keywords_go_into_the_settings_and_read_back():
    problem = tiny(integrator="rk4", substeps=3, plant_integrator="euler", plant_substeps=2, t_final_s=0.5)
    assert problem.settings == ScenarioSettings(Discretisation("rk4", 3), PlantSimulation("euler", 2), 0.5)
    assert (problem.integrator, problem.substeps, problem.plant_integrator, problem.plant_substeps) == (
        "rk4",
        3,
        "euler",
        2,
    )
    assert problem.t_final_s == 0.5


def test_a_keyword_overrides_the_settings_given():
    settings = ScenarioSettings(Discretisation("rk4", 3), t_final_s=0.5)
    problem = tiny(settings=settings, plant_substeps=7)
    assert problem.settings == ScenarioSettings(Discretisation("rk4", 3), PlantSimulation("rk4", 7), 0.5)


def test_settings_are_one_field_copied_by_with_changes_and_replace():
    problem = tiny(settings=ScenarioSettings(Discretisation("rk4", 3), t_final_s=0.5))
    names = [f.name for f in dataclasses.fields(problem)]
    assert "settings" in names and not {"integrator", "substeps", "t_final_s"} & set(names)
    assert problem.with_changes(n_intervals=20).settings == problem.settings
    assert dataclasses.replace(problem, description="copy").settings == problem.settings
    finer = problem.with_changes(plant_substeps=8)
    assert finer.settings.plant.substeps == 8 and finer.settings.discretisation == problem.settings.discretisation


def test_the_run_length_is_checked_against_the_grid():
    with pytest.raises(ProblemError, match=r"^t_final_s: must be at least one sample \(0.1 s\)"):
        tiny(t_final_s=0.05)
    with pytest.raises(ProblemError, match="^settings: expected a ScenarioSettings"):
        tiny(settings={"t_final_s": 1.0})


def test_with_settings_shares_the_ocp_and_checks_the_grid():
    problem = tiny()
    other = problem.with_settings(ScenarioSettings(Discretisation("rk4", 2), t_final_s=2.0))
    assert other is not problem and other.settings.discretisation.substeps == 2 and problem.substeps == 1
    assert other.xdot_function is problem.xdot_function  # compiled once, not rebuilt
    with pytest.raises(ProblemError, match="^t_final_s"):
        problem.with_settings(ScenarioSettings(t_final_s=0.01))
    with pytest.raises(ProblemError, match="^substeps: 20,000 exceeds"):
        problem.with_settings(ScenarioSettings(Discretisation("rk4", 20_000)))


def test_every_attribute_has_its_one_type_once_built():
    x, w, t = ca.SX.sym("x", 2), ca.SX.sym("w", 2), ca.SX.sym("t")
    kwargs = tiny_kwargs(_symbols=(x, w, t), x_lb=-5, u_init=None, max_switches=3, terminal_cost=1.0)
    kwargs["mode_dynamics"] = [ca.DM([1.0, 0.0]), ca.vertcat(-1.0, x[0])]
    problem = Problem(**kwargs)
    for name in ("x0", "x_lb", "x_ub", "u_lb", "u_ub", "u_init", "p_default"):
        value = getattr(problem, name)
        assert isinstance(value, np.ndarray) and value.dtype == float, name
    np.testing.assert_array_equal(problem.x_lb, [-5.0, -5.0])
    assert problem.max_switches == (3,)
    assert all(isinstance(f, ca.SX) for f in problem.mode_dynamics) and isinstance(problem.mode_dynamics, list)
    for name in ("stage_cost", "terminal_cost", "drift", "u", "p"):
        assert isinstance(getattr(problem, name), ca.SX), name
    assert isinstance(problem.mode_costs, list) and len(problem.mode_costs) == 2
    assert problem.outputs == {} and problem.metadata == {}


# --------------------------------------------------------------------------- the registry's common options


def test_mintoc_builders_keep_their_options_in_order_with_their_defaults():
    expected = {
        lotka_volterra: ("euler", EULER_SUBSTEPS, "euler", EULER_SUBSTEPS),
        egerstedt: ("rk4", 4, "rk4", 10),
        fuller_soft: ("rk4", 1, "rk4", 4),
    }
    for fn, defaults in expected.items():
        parameters = list(inspect.signature(fn).parameters.values())
        assert [p.name for p in parameters[:5]] == ["n_intervals", *DISCRETISATION_OPTIONS], fn.__name__
        assert tuple(p.default for p in parameters[1:5]) == defaults, fn.__name__


def test_the_options_reach_the_settings_through_the_registry_and_direct_calls():
    built = formulations.build("lotka_volterra", n_intervals="10", integrator="rk4", substeps="4")
    assert built.settings == ScenarioSettings(Discretisation("rk4", 4), PlantSimulation("euler", 120), 12.0)
    direct = lotka_volterra(10, "rk4", 4, plant_substeps=6)
    assert direct.settings == ScenarioSettings(Discretisation("rk4", 4), PlantSimulation("euler", 6), 12.0)
    dwell = formulations.build("lotka_volterra_dwell", substeps=10)  # through **options to lotka_volterra
    assert dwell.settings.discretisation == Discretisation("euler", 10) and dwell.mode_rules is not None


def _decorated(calls: list):
    @builder("probe", "a probe", discretisation=Discretisation("rk4", 2))
    def probe(n_intervals: int = 10, scale: float = 1.0) -> Problem:
        calls.append(scale)
        return tiny(n_intervals=n_intervals, settings=ScenarioSettings(t_final_s=0.5))

    return probe


def test_the_decorator_adds_the_options_and_keeps_the_builders_run_length():
    calls: list = []
    probe = _decorated(calls)
    assert list(inspect.signature(probe).parameters) == ["n_intervals", *DISCRETISATION_OPTIONS, "scale"]
    problem = probe(plant_integrator="euler", scale=2.0)
    assert problem.settings == ScenarioSettings(Discretisation("rk4", 2), PlantSimulation("euler", 4), 0.5)
    assert calls == [2.0] and probe.summary == "a probe"  # type: ignore[attr-defined]


def test_a_bad_option_is_refused_before_the_builder_runs():
    calls: list = []
    with pytest.raises(ProblemError, match="^integrator: unknown integrator 'rk45'"):
        _decorated(calls)(integrator="rk45")
    assert calls == []


def test_a_builder_that_takes_an_option_itself_is_refused():
    with pytest.raises(TypeError, match="'substeps'"):

        @builder("probe", discretisation=Discretisation())
        def probe(n_intervals: int = 10, substeps: int = 1) -> Problem:
            raise AssertionError("not called")


def test_a_forwarding_builder_takes_typed_options_from_a_spec():
    # lotka_volterra_dwell forwards **options to lotka_volterra: its signature is that one's, so a
    # spec's text values are converted (they reached the Discretisation as the text "10" before)
    name, options = registry.parse("lotka_volterra_dwell[substeps=10,n_intervals=50,min_dwell_s=1.2]")
    dwell = formulations.get(name).build(options)
    assert dwell.settings.discretisation == Discretisation("euler", 10) and dwell.n_intervals == 50
    assert dwell.mode_rules.min_up_s == 1.2 and dwell.max_switches is None  # the dwell default, not lotka_volterra's 2
    with pytest.raises(ProblemError, match="bogus: unknown option of scenario lotka_volterra_dwell"):
        formulations.build("lotka_volterra_dwell", bogus="1")
