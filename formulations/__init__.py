"""Problem definitions: the :class:`Problem` type, the NSB task core, and the problem library.

``formulations.build("nsb_static")`` returns a validated :class:`Problem` (the optimal control
problem, with its :class:`ScenarioSettings`: discretisation, plant simulation, run length);
``scenarios()`` lists what is registered. Scenarios, built-in ones included, are found through the entry-point group
``miocp_bench.problems`` (:mod:`formulations.registry`), so a package of your own adds its
problems without touching this one; ``module:function`` works without registering anything.
"""

from __future__ import annotations

from . import registry
from .mode_rules import ModeRules
from .parts import RuleSupervisor
from .problem import Agent, ModeGroup, PathConstraint, Problem, ProblemError
from .registry import ProblemPluginError, Scenario, builder, keyword_options
from .settings import Discretisation, PlantSimulation, ScenarioSettings

__all__ = [
    "Agent",
    "Discretisation",
    "ModeRules",
    "ModeGroup",
    "PathConstraint",
    "PlantSimulation",
    "Problem",
    "ProblemError",
    "ProblemPluginError",
    "RuleSupervisor",
    "Scenario",
    "ScenarioSettings",
    "build",
    "builder",
    "get",
    "is_known",
    "is_seeded",
    "keyword_options",
    "scenarios",
]


def scenarios() -> dict[str, Scenario]:
    """Every registered scenario that loads, by name (templates expanded to their listed instances;
    a broken plugin is a warning, see :func:`formulations.registry.load_all`)."""
    return registry.load_all()[0]


def get(scenario: str) -> Scenario:
    """The :class:`Scenario` of a registered name, template instance or ``module:function``."""
    return registry.get(scenario)


def build(scenario: str, **options) -> Problem:
    """Build a scenario's problem with keyword options (checked against its builder's parameters);
    unknown names and options raise ProblemError naming them."""
    return get(scenario).build(options)


def is_seeded(scenario: str) -> bool:
    """Whether the scenario is generated from a seed (the harness then builds it with the run's seed)."""
    return get(scenario).seeded


def is_known(scenario: str) -> bool:
    """A registered name, a template's instance (``nsb_crossing_<n>``) or a ``module:function`` that imports."""
    try:
        registry.get(scenario)
    except ProblemPluginError:
        return True  # it exists, broken: asking for it gives the error
    except ProblemError:
        return False
    return True
