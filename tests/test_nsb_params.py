"""The paper scenarios' own parameters are validated by name, and the paper problem is separable."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import formulations
from formulations import Agent, ProblemError
from formulations.library.nsb.paper import Obstacle


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"n_intervals": 0}, "n_intervals"),
        ({"n_intervals": 2.5}, "n_intervals"),
        ({"horizon_s": -3.0}, "horizon_s"),
        ({"safe_distance_m": -1.0}, "safe_distance_m"),
        ({"safe_distance_m": float("nan")}, "safe_distance_m"),
        ({"tracking_weight": float("nan")}, "tracking_weight"),
        ({"tracking_weight": -1.0}, "tracking_weight"),
        ({"tracking_weight": (1.0, 2.0)}, "tracking_weight"),  # three robots, two weights
        ({"slack_weight": -5.0}, "slack_weight"),
        ({"sensing_radius_m": 0.0}, "sensing_radius_m"),
        ({"starts_m": ((0.0, 1.0, 2.0), (0.0, 1.0), (0.0, 1.0))}, "starts_m"),
        ({"reference_offsets_m": ((1.0, 1.0, 1.0), (1.0, 1.0), (1.0, 1.0))}, "reference_offsets_m"),
        ({"obstacles": (Obstacle((1.0, 2.0, 3.0)),)}, r"obstacles\[0\].position_m"),
        ({"obstacles": (Obstacle((float("nan"), 0.0)),)}, r"obstacles\[0\].position_m"),
        ({"moving_obstacle": Obstacle((10.0, 0.0), (0.0, float("inf")))}, r"obstacles\[3\].velocity_mps"),
        ({"predictor": "oracle"}, "predictor"),
        ({"lambda_a": 0.0}, "lambda_a"),
    ],
)
def test_bad_scenario_parameters_fail_naming_the_field(overrides, field):
    with pytest.raises(ProblemError, match=f"^{field}"):
        formulations.build("nsb_static", **overrides)


def test_per_robot_weights_enter_the_cost():
    """K_i per robot: a robot with weight 0 contributes nothing to the stage cost."""
    problem = formulations.build("nsb_static", tracking_weight=(0.0, 1.0, 2.0))
    x = np.zeros(6)
    refs = np.array([[1.0, 1.0], [-4.0, 1.0], [1.0, -4.0]])
    expected = 1.0 * (refs[1] ** 2).sum() + 2.0 * (refs[2] ** 2).sum()
    assert float(problem.stage_cost_function(x, [], problem.p_default, 0.0)) == pytest.approx(expected)


def test_paper_problem_is_separable_and_a_coupling_is_detected():
    problem = formulations.build("nsb_static")
    assert problem.separability() == ""
    # a global task (robot 1 follows robot 2) couples the agents: no longer separable
    coupled = problem.with_changes(stage_cost=problem.stage_cost + ca.sumsqr(problem.x[0:2] - problem.x[2:4]))
    assert "couples agents robot1, robot2" in coupled.separability()
    shared = problem.with_changes(agents=[Agent("a", (0, 1, 2), 0), *problem.agents[1:]])
    assert "shares states" in shared.separability()
    assert formulations.build("lotka_volterra").separability() == "no agents declared"


def test_no_obstacle_in_the_world_means_infinite_distance_and_no_violation():
    import solvers
    from benchmark.run.metrics import metrics
    from benchmark.run.simulate import closed_loop

    problem = formulations.build("nsb_static", obstacles=(), t_final_s=0.2)
    row = metrics(problem, closed_loop(problem, solvers.get("logic")().compile(problem)))
    assert row["min_distance"] == np.inf
    assert row["max_violation"] == 0.0 and str(row["max_violation"]) == "0.0"
