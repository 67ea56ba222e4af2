"""NSB beyond the paper: group tasks, h = 3 composites, the crossing generator and sensors,
the finite-state supervisor, and short closed loops of the new scenarios."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import closed_loop
from formulations.library.nsb import SCENARIOS as NSB_SCENARIOS
from formulations.library.nsb.crossing import CrossingParams, build_crossing, crossing_reference_run, generate_crossing
from formulations.library.nsb.field import FieldWorld, reference_run
from formulations.library.nsb.paper import Obstacle
from formulations.nsb import (
    NullSpaceProjector,
    augmented_projector,
    centroid_task,
    clik_task,
    collision_task,
    composite_tasks,
    composite_velocity,
    distance,
    formation_task,
)
from formulations.nsb_supervisor import SAFE, FiniteStateSupervisor, Threat, threat_function
from formulations.problem import ProblemError
from solvers.backends.logic import rule_takes_memory

N_ROBOTS = 4
SQUARE = ((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))


# ---------------------------------------------------------------------------
# the formation's three team tasks, built like nsb_formation builds them
# ---------------------------------------------------------------------------


class TeamTasks:
    """Obstacle (one-hot selected robot), rigid formation and centroid tasks of four robots in the plane."""

    def __init__(self, projection: str = "augmented"):
        n = N_ROBOTS
        self.x = ca.SX.sym("x", 2 * n)
        self.t = ca.SX.sym("t")
        self.sel = ca.SX.sym("sel", n)
        self.p_o = ca.SX.sym("p_o", 2 * n)
        self.seen = ca.SX.sym("seen", n)
        self.c0 = ca.SX.sym("c0", 2)
        self.c1 = ca.SX.sym("c1", 2)
        positions = [self.x[2 * i : 2 * i + 2] for i in range(n)]
        team_distance = sum(self.sel[i] * distance(positions[i], self.p_o[2 * i : 2 * i + 2]) for i in range(n))
        activation = ca.dot(self.sel, self.seen)
        self.obstacle = clik_task("obstacle", team_distance, self.x, 1.0, 0.0, 15.0, activation)
        self.formation = formation_task(positions, self.x, SQUARE, 10.0)
        self.centroid = centroid_task(positions, self.x, self.c0 + self.c1 * self.t, self.t, 13.0)
        self.tasks = {t.name: t for t in (self.obstacle, self.formation, self.centroid)}
        self.composites = composite_tasks(list(self.tasks.values()), projection)
        self.inputs = [self.x, self.t, self.sel, self.p_o, self.seen, self.c0, self.c1]

    def function(self, outputs: list[ca.SX]) -> ca.Function:
        return ca.Function("team", self.inputs, outputs)


@pytest.fixture(scope="module")
def team() -> TeamTasks:
    return TeamTasks()


def team_points(seed: int, n: int = 60, seen_all: bool = True) -> list[list[np.ndarray]]:
    rng = np.random.default_rng(seed)
    points = []
    for _ in range(n):
        x = rng.uniform(-10, 10, 2 * N_ROBOTS)
        sel = np.eye(N_ROBOTS)[rng.integers(N_ROBOTS)]
        p_o = x + rng.normal(size=2 * N_ROBOTS) * 10.0 ** rng.uniform(-1, 1)
        seen = np.ones(N_ROBOTS) if seen_all else (rng.random(N_ROBOTS) < 0.5).astype(float)
        points.append([x, rng.uniform(0, 12), sel, p_o, seen, rng.uniform(-5, 5, 2), rng.uniform(-2, 2, 2)])
    return points


def test_h3_gives_six_composites_with_distinct_orders(team):
    orders = [order for order, _ in team.composites]
    assert len(orders) == 6 == math.factorial(3) and len(set(orders)) == 6


def test_null_space_property_of_every_composite(team):
    # For each composite (t1, t2, t3): J_t1 (c2 + c3) = 0 and J_t2 c3 = 0, with c_k the velocity
    # contribution of the k-th task: c1 + ... + ck is the composite of the first k tasks.
    outputs = []
    for order, velocity in team.composites:
        tasks = [team.tasks[name] for name in order]
        prefix1 = composite_velocity(tasks[:1], "augmented")
        prefix2 = composite_velocity(tasks[:2], "augmented")
        act = [t.activation for t in tasks]
        outputs += [
            act[0] * ca.mtimes(tasks[0].jacobian, velocity - prefix1),
            act[1] * ca.mtimes(tasks[1].jacobian, velocity - prefix2),
            ca.norm_2(velocity),
        ]
    fn = team.function(outputs)
    worst = 0.0
    for seen_all in (True, False):
        for point in team_points(seed=1 if seen_all else 2, seen_all=seen_all):
            values = [np.asarray(v, float) for v in fn(*point)]
            for k in range(6):
                top, second, size = values[3 * k], values[3 * k + 1], float(values[3 * k + 2].item())
                worst = max(worst, np.abs(top).max() / (1 + size), np.abs(second).max() / (1 + size))
    assert worst < 1e-10, worst


def test_nested_projection_disturbs_the_second_task():
    # Why the formation uses augmented projectors: with the paper's nested eq. (5), the third task
    # leaks into the second one's task space (N_1 N_2 != N_2 N_1), while the top task stays exact.
    nested = TeamTasks("nested")
    order = ("obstacle", "formation", "centroid")
    velocity = dict(nested.composites)[order]
    tasks = [nested.tasks[name] for name in order]
    second = ca.mtimes(tasks[1].jacobian, velocity - composite_velocity(tasks[:2], "nested"))
    top = ca.mtimes(tasks[0].jacobian, velocity - composite_velocity(tasks[:1], "nested"))
    fn = nested.function([second, top])
    leaks = [np.abs(np.asarray(fn(*pt)[0])).max() for pt in team_points(seed=3, n=20)]
    tops = [np.abs(np.asarray(fn(*pt)[1])).max() for pt in team_points(seed=3, n=20)]
    assert max(leaks) > 1e-2 and max(tops) < 1e-9


def test_augmented_projector_matches_numpy_pinv(team):
    # Independent computation: numpy's SVD pseudo-inverse of the stacked active Jacobians.
    pairs = [("obstacle", "formation"), ("obstacle", "centroid"), ("formation", "centroid")]
    outs = [augmented_projector([team.tasks[a], team.tasks[b]]) for a, b in pairs]
    outs += [team.tasks[name].jacobian for name in ("obstacle", "formation", "centroid")]
    fn = team.function(outs)
    for point in team_points(seed=4, n=25):
        values = [np.asarray(v, float) for v in fn(*point)]
        jac = dict(zip(("obstacle", "formation", "centroid"), values[3:]))
        for (a, b), projector in zip(pairs, values[:3]):
            stacked = np.vstack([jac[a], jac[b]])
            expected = np.eye(2 * N_ROBOTS) - np.linalg.pinv(stacked) @ stacked
            np.testing.assert_allclose(projector, expected, atol=1e-10)
            np.testing.assert_allclose(projector @ projector, projector, atol=1e-10)


def test_inactive_obstacle_leaves_the_projector_of_the_other_task(team):
    fn = team.function([augmented_projector([team.obstacle, team.centroid]), team.centroid.projector])
    point = team_points(seed=5, n=1)[0]
    point[4] = np.zeros(N_ROBOTS)  # nothing sensed
    got, expected = (np.asarray(v, float) for v in fn(*point))
    np.testing.assert_allclose(got, expected, atol=1e-14)


def test_formation_and_centroid_leave_no_null_space(team):
    # 2(n - 1) formation rows + 2 centroid rows span R^2n: the lowest task of F > C > O does nothing.
    projector = NullSpaceProjector([team.formation, team.centroid]).matrix
    assert np.abs(np.asarray(ca.evalf(projector))).max() < 1e-12


def test_formation_and_centroid_commute(team):
    # Orthogonal tasks: F > C > O and C > F > O are the same velocity (hence the tie-break cost).
    velocities = dict(team.composites)
    fn = team.function(
        [velocities[("formation", "centroid", "obstacle")], velocities[("centroid", "formation", "obstacle")]]
    )
    for point in team_points(seed=6, n=10):
        a, b = (np.asarray(v, float) for v in fn(*point))
        np.testing.assert_allclose(a, b, atol=1e-10)


# ---------------------------------------------------------------------------
# task functions: Jacobians against finite differences, CLIK velocities
# ---------------------------------------------------------------------------


def finite_difference_jacobian(fn: ca.Function, q: np.ndarray, args: list, step: float = 1e-6) -> np.ndarray:
    columns = []
    for k in range(len(q)):
        dq = np.zeros_like(q)
        dq[k] = step
        columns.append((np.asarray(fn(q + dq, *args)) - np.asarray(fn(q - dq, *args))).reshape(-1) / (2 * step))
    return np.array(columns).T


@pytest.mark.parametrize("name", ["obstacle", "formation", "centroid"])
def test_team_task_jacobians_against_finite_differences(team, name):
    task = team.tasks[name]
    sigma = ca.Function("s", team.inputs, [task.sigma])
    jac = ca.Function("j", team.inputs, [task.jacobian])
    for point in team_points(seed=7, n=10):
        fd = finite_difference_jacobian(sigma, point[0], point[1:])
        np.testing.assert_allclose(np.asarray(jac(*point)), fd, rtol=1e-6, atol=1e-6)


def test_collision_task_jacobian_and_velocity():
    p_i, p_j = ca.SX.sym("p_i", 2), ca.SX.sym("p_j", 2)
    both = ca.vertcat(p_i, p_j)
    own = collision_task(p_i, p_j, p_i, 1.0, 15.0)
    mutual = collision_task(p_i, p_j, both, 1.0, 15.0)
    f = ca.Function("f", [both], [own.sigma, own.jacobian, mutual.jacobian, own.velocity, mutual.velocity])
    rng = np.random.default_rng(8)
    for _ in range(20):
        q = rng.uniform(-3, 3, 4)
        sigma, j_own, j_both, v_own, v_both = (np.asarray(v, float) for v in f(q))
        diff = q[:2] - q[2:]
        r = diff / np.linalg.norm(diff)
        np.testing.assert_allclose(sigma.item(), np.linalg.norm(diff), rtol=1e-10)
        np.testing.assert_allclose(j_own.reshape(-1), r, rtol=1e-9)
        np.testing.assert_allclose(j_both.reshape(-1), np.concatenate([r, -r]), rtol=1e-9)
        fd = finite_difference_jacobian(ca.Function("s", [both], [mutual.sigma]), q, [])
        np.testing.assert_allclose(j_both, fd, rtol=1e-6, atol=1e-7)
        # CLIK: J v = Lambda (d - sigma); the mutual task moves both robots apart symmetrically
        np.testing.assert_allclose((j_own @ v_own).item(), 15.0 * (1.0 - np.linalg.norm(diff)), rtol=1e-9)
        np.testing.assert_allclose(v_both[:2], -v_both[2:], rtol=1e-9)


def test_centroid_and_formation_velocities_are_clik(team):
    outs = [team.centroid.sigma, team.centroid.velocity, team.formation.sigma, team.formation.velocity]
    fn = team.function(outs)
    offsets = np.array(SQUARE)
    for point in team_points(seed=9, n=10):
        x, t, *_, c0, c1 = point
        c_sigma, c_vel, f_sigma, f_vel = (np.asarray(v, float).reshape(-1) for v in fn(*point))
        pos = x.reshape(N_ROBOTS, 2)
        np.testing.assert_allclose(c_sigma, pos.mean(axis=0), rtol=1e-12)
        # every robot moves by c' + Lambda_c (c_d - c): the group translates
        expected = c1 + 13.0 * (c0 + c1 * t - pos.mean(axis=0))
        np.testing.assert_allclose(c_vel.reshape(N_ROBOTS, 2), np.tile(expected, (N_ROBOTS, 1)), rtol=1e-10)
        # the formation velocity restores every offset at rate Lambda_f, without moving the centroid
        error = offsets - (pos - pos.mean(axis=0))
        np.testing.assert_allclose(f_vel.reshape(N_ROBOTS, 2), 10.0 * error, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(f_sigma.reshape(-1, 2), (pos - pos.mean(axis=0))[:-1], atol=1e-12)


def test_formation_task_rejects_bad_offsets():
    q = ca.SX.sym("q", 4)
    with pytest.raises(ValueError, match="offsets_m"):
        formation_task([q[0:2], q[2:4]], q, [(0.0, 0.0)], 1.0)


# ---------------------------------------------------------------------------
# scenarios: registration, separability, generator, sensors
# ---------------------------------------------------------------------------


def test_scenarios_registered():
    names = formulations.scenarios()
    for name in NSB_SCENARIOS:
        assert name in names and names[name].problem == "nsb"
    assert {name for name, scenario in names.items() if scenario.problem == "nsb"} == set(NSB_SCENARIOS)


def test_crossing_separates_per_robot_formation_does_not():
    crossing = formulations.build("nsb_crossing_3")
    assert crossing.separability() == ""
    assert crossing.n_groups == 3 and all(len(g.modes) == 2 for g in crossing.mode_groups)
    coupled = formulations.build("nsb_crossing_h3_3")
    assert "depend on another agent" in coupled.separability()
    assert all(len(g.modes) == 6 for g in coupled.mode_groups)
    formation = formulations.build("nsb_formation")
    assert formation.separability() != ""
    assert formation.n_groups == 1 and len(formation.mode_groups[0].modes) == 6


def test_crossing_size_scales_with_n():
    problem = formulations.build("nsb_crossing_30")
    assert problem.nx == 60 and problem.n_groups == 30 and problem.separability() == ""
    assert build_crossing(7).nx == 14


def test_generator_is_seeded():
    a = generate_crossing(CrossingParams(n_robots=10, seed=3))
    b = generate_crossing(CrossingParams(n_robots=10, seed=3))
    c = generate_crossing(CrossingParams(n_robots=10, seed=4))
    assert a == b
    assert a.obstacles != c.obstacles


def lane_offsets_m(y_m: np.ndarray, prm: CrossingParams) -> np.ndarray:
    """Distance of each y to the nearest lane's axis."""
    lanes = prm.lane_spacing_m * np.arange(prm.n_robots)
    return np.abs(np.asarray(y_m, float)[:, None] - lanes[None, :]).min(axis=1)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 30), seed=st.integers(0, 10_000))
def test_generated_layouts_respect_their_rules(n, seed):
    prm = CrossingParams(n_robots=n, seed=seed)
    layout = generate_crossing(prm)
    static = np.array([o.position_m for o in layout.static_obstacles])
    assert len(static) == max(1, round(prm.static_per_robot * n))
    assert len(layout.moving_obstacles) == max(1, round(prm.moving_per_robot * n))
    gaps = [np.linalg.norm(a - b) for k, a in enumerate(static) for b in static[k + 1 :]]
    assert min(gaps, default=np.inf) >= prm.min_obstacle_gap_m
    y_low, y_high = -0.5 * prm.lane_spacing_m, (n - 0.5) * prm.lane_spacing_m
    assert ((static[:, 0] >= 4) & (static[:, 0] <= prm.field_length_m - 4)).all()
    assert ((static[:, 1] >= y_low) & (static[:, 1] <= y_high)).all()
    assert (lane_offsets_m(static[:, 1], prm) >= prm.head_on_offset_m).all()
    for obstacle in layout.moving_obstacles:
        assert obstacle.velocity_mps[0] == 0.0
        assert prm.moving_speed_mps[0] <= abs(obstacle.velocity_mps[1]) <= prm.moving_speed_mps[1]
        assert abs(obstacle.velocity_mps[1]) <= prm.dodge_speed_mps
        arrival_s = (obstacle.position_m[0] - 1.0) / prm.speed_mps  # reference reaches its line
        assert y_low <= obstacle.at(arrival_s)[1] <= y_high
        assert lane_offsets_m([obstacle.at(arrival_s)[1]], prm)[0] >= prm.head_on_offset_m - 1e-9
    run = crossing_reference_run(prm, layout)  # the layout passes its own check
    assert layout.avoidable and run.clearance_m.min() >= -prm.avoid_tolerance_m
    assert layout.reference_violation_m == pytest.approx(max(0.0, -run.clearance_m.min()))


def test_sensing_radius_covers_the_reaction_distance():
    prm = CrossingParams()
    dt_s = prm.horizon_s / prm.n_intervals
    reaction_m = (prm.speed_mps + prm.moving_speed_mps[1]) * (dt_s + 1.0 / prm.lambda_obstacle)
    assert prm.reaction_distance_m == pytest.approx(reaction_m) == pytest.approx(2.75 * (0.05 + 1.0 / 15.0))
    assert prm.effective_sensing_radius_m == pytest.approx(prm.safe_distance_m + reaction_m)
    assert CrossingParams(speed_mps=3.0).effective_sensing_radius_m > prm.effective_sensing_radius_m
    assert CrossingParams(lambda_obstacle=30.0).effective_sensing_radius_m < prm.effective_sensing_radius_m
    assert CrossingParams(sensing_radius_m=1.5).effective_sensing_radius_m == 1.5  # given: kept
    problem = formulations.build("nsb_crossing_3", speed_mps=3.0)  # derived from the overrides
    expected = 1.0 + (3.0 + 0.75) * (0.05 + 1.0 / 15.0)
    assert problem.environment.sensing_radius_m == pytest.approx(expected)
    assert problem.metadata["sensing_radius_m"] == pytest.approx(expected)
    with pytest.raises(ProblemError, match="^sensing_radius_m"):
        CrossingParams(sensing_radius_m=0.0)


def test_moving_obstacles_are_no_faster_than_the_obstacle_task_follows():
    prm = CrossingParams()
    assert prm.dodge_speed_mps == pytest.approx(prm.lambda_obstacle * prm.avoid_tolerance_m) == pytest.approx(0.75)
    with pytest.raises(ProblemError, match="^moving_speed_mps: an obstacle faster than .* 0.75 m/s"):
        CrossingParams(moving_speed_mps=(0.8, 2.0))
    fast = CrossingParams(moving_speed_mps=[0.8, 2.0], require_avoidable=False)  # allowed, only labelled
    assert fast.moving_speed_mps == (0.8, 2.0)  # stored as a tuple: the parameters stay hashable
    with pytest.raises(ProblemError, match="^head_on_offset_m"):
        CrossingParams(head_on_offset_m=1.0)  # half the lane spacing: no room left in the lanes


def test_the_reference_supervisor_finds_the_unavoidable_layouts_of_the_unchecked_generator():
    """The earlier generator (moving obstacles at 0.8-2 m/s, 1.5 m sensing, obstacles anywhere, no
    check) drew nsb_crossing_30 (seed 0) on which every supervisor ended 0.64 m inside the safe
    distance (robot 17 pushed by a 1.8 m/s obstacle into its neighbour's lane, then back into the
    obstacle when the neighbour became the closest object): the reference run finds the same 0.64 m.
    """
    unchecked = {"moving_speed_mps": (0.8, 2.0), "sensing_radius_m": 1.5, "head_on_offset_m": 0.0}
    old = build_crossing(30, require_avoidable=False, **unchecked)
    assert old.metadata["avoidable"] is False
    assert old.metadata["reference_violation_m"] == pytest.approx(0.641, abs=1e-3)
    run = crossing_reference_run(old.metadata["params"], old.metadata["layout"])
    assert int(np.argmin(run.clearance_m)) == 16  # robot 17
    new = formulations.build("nsb_crossing_30")
    assert new.metadata["avoidable"] is True and new.metadata["reference_violation_m"] <= 0.05


def test_reference_run_on_hand_made_crossings():
    def one_robot(sensing_radius_m: float):
        """One robot from the origin along y = 0 at 2 m/s past an obstacle 0.3 m off its path."""
        start, reference = np.array([[0.0, 0.0]]), (np.array([[1.0, 0.0]]), np.array([2.0, 0.0]))
        return reference_run(
            [Obstacle((8.0, 0.3))], start, reference, (15.0, 13.0), (1.0, sensing_radius_m), (0.05, 12.0)
        )

    went_round = one_robot(1.32)
    assert -0.05 <= went_round.clearance_m[0] <= 0.05 and went_round.culprits[0, 0] == 0
    assert one_robot(0.5).clearance_m[0] < -0.5  # a sensing radius inside the safe distance sees too late
    crowded = {"lane_spacing_m": 0.8, "head_on_offset_m": 0.1, "min_obstacle_gap_m": 1.0}  # robots 0.8 m apart
    with pytest.raises(ProblemError, match="^require_avoidable: no layout found"):
        build_crossing(2, **crowded)
    labelled = build_crossing(2, require_avoidable=False, **crowded)
    assert labelled.metadata["avoidable"] is False and labelled.metadata["reference_violation_m"] >= 0.2


def make_world(noise_std_m: float, noise_seed: int = 0, **kwargs) -> FieldWorld:
    obstacles = (Obstacle((2.0, 0.0)), Obstacle((0.0, 1.2), (1.0, 0.0)))
    return FieldWorld(obstacles, 2, 1.5, noise_std_m=noise_std_m, noise_seed=noise_seed, **kwargs)


def test_noise_is_reproducible_and_seeded():
    x = np.array([1.0, 0.0, 10.0, 10.0])
    world = make_world(0.05, noise_seed=7)
    first = world.measure(0.35, x, {})
    again = make_world(0.05, noise_seed=7).measure(0.35, x, {"anything": 1})
    other_seed = make_world(0.05, noise_seed=8).measure(0.35, x, {})
    other_time = world.measure(0.40, x, {})
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first[:2], other_seed[:2])
    assert not np.allclose(first[:2], other_time[:2] - [0.0, 0.0])


def test_noise_has_the_requested_spread():
    x = np.array([1.0, 0.0, 10.0, 10.0])
    world = make_world(0.1, noise_seed=1)
    errors = np.array([world.measure(k * 0.05, x, {})[:2] - [2.0, 0.0] for k in range(400)])
    assert abs(errors.mean()) < 0.02
    assert 0.09 < errors.std() < 0.11
    np.testing.assert_array_equal(make_world(0.0).measure(0.3, x, {})[:2], [2.0, 0.0])


def test_sensing_picks_the_closest_object_and_the_truth_has_no_noise():
    world = make_world(0.0, robots_as_obstacles=True)
    x = np.array([1.0, 0.0, 1.0, 0.8])  # robot 2 is 0.8 m from robot 1, closer than the obstacle
    p = world.measure(0.0, x, {}).reshape(2, -1)
    np.testing.assert_allclose(p[0, :2], [1.0, 0.8])
    assert p[0, 4] == 1.0
    p_true = make_world(0.3, robots_as_obstacles=True).truth(0.0, x).reshape(2, -1)
    np.testing.assert_allclose(p_true[0, :2], [1.0, 0.8])  # truth: no noise
    far = world.measure(0.0, np.array([1.0, 0.0, 50.0, 50.0]), {}).reshape(2, -1)
    np.testing.assert_allclose(far[0, :2], [2.0, 0.0])  # the robot is beyond the sensing radius
    assert far[1, 4] == 0.0  # robot 2 senses nothing


def test_team_selection_and_neighbour_slots():
    team_world = make_world(0.0, team_selection=True)
    p = team_world.measure(0.0, np.array([1.0, 0.0, 0.0, 0.5]), {})
    # robot 1 is 1.0 m from (2, 0); robot 2 is 0.7 m from the moving obstacle at (0, 1.2)
    np.testing.assert_array_equal(p[-2:], [0.0, 1.0])
    nothing = team_world.measure(0.0, np.array([50.0, 0.0, 60.0, 0.0]), {})
    np.testing.assert_array_equal(nothing[-2:], [1.0, 0.0])  # robot 1 by default, inactive
    slots = make_world(0.0, neighbour_slots=True)
    q = slots.measure(0.0, np.array([1.0, 0.0, 1.0, 1.0]), {}).reshape(2, -1)
    assert q[0, 6] == 1.0 and q[0, 9:].tolist() == [0.0, 1.0]  # robot 1's neighbour is robot 2
    lonely = slots.measure(0.0, np.array([1.0, 0.0, 9.0, 9.0]), {}).reshape(2, -1)
    assert lonely[0, 6] == 0.0 and lonely[0, 7] > 100.0  # parked far away, inactive


def test_bad_parameters_name_the_field():
    with pytest.raises(ProblemError, match="noise_std_m"):
        formulations.build("nsb_crossing_3", noise_std_m=-1.0)
    with pytest.raises(ProblemError, match="n_robots"):
        build_crossing(0)
    with pytest.raises(ProblemError, match="bogus"):
        formulations.build("nsb_formation", bogus=1)
    with pytest.raises(ProblemError, match="offsets_m"):
        formulations.build("nsb_formation", offsets_m=((0.0, 0.0),))
    with pytest.raises(ProblemError, match="rule"):
        formulations.build("nsb_crossing_h3_3", rule="paper")


def test_crossing_names_are_instances_of_two_templates():
    twelve = formulations.get("nsb_crossing_12")
    assert twelve.template == "nsb_crossing_<n_robots>" and twelve.fixed == {"n_robots": 12} and twelve.seeded
    h3 = formulations.get("nsb_crossing_h3_5")
    assert h3.template == "nsb_crossing_h3_<n_robots>" and h3.fixed == {"n_robots": 5}
    assert "n_robots" not in twelve.parameters and "robot_task" not in h3.parameters  # the name says them
    for name in ("nsb_crossing_", "nsb_crossing_03", "nsb_crossing_x", "nsb_crossing_h3_", "nsb_crossing_h3_x"):
        assert not formulations.is_known(name), name
    with pytest.raises(ProblemError, match="^n_robots: must be an integer >= 1"):
        formulations.build("nsb_crossing_0")
    problem = formulations.build("nsb_crossing_h3_4")
    assert problem.scenario == "nsb_crossing_h3_4" and problem.nx == 8 and len(problem.mode_groups[0].modes) == 6
    assert formulations.build("nsb_crossing_h3_3").scenario == "nsb_crossing_h3_3"
    with pytest.raises(ProblemError, match="unknown scenario 'nsb_crossing_many'"):
        formulations.build("nsb_crossing_many")


def test_tie_break_prefers_the_safe_mode():
    formation = formulations.build("nsb_formation")
    costs = np.asarray(formation.mode_cost_function(formation.x0, [], formation.p_default, 0.0)).reshape(-1)
    modes = formation.mode_groups[0].modes
    assert modes[int(np.argmin(costs))] == "FCO" and sorted(costs)[1] == costs[modes.index("OFC")]
    assert costs.max() <= 1e-3 + 1e-15


# ---------------------------------------------------------------------------
# the finite-state supervisor
# ---------------------------------------------------------------------------


def hand_fsm(hysteresis_m: float = 0.2) -> FiniteStateSupervisor:
    x, p, t = ca.SX.sym("x", 1), ca.SX.sym("p", 1), ca.SX.sym("t")
    fn = threat_function(x, p, t, ca.vertcat(x, x), ca.vertcat(1, 1), ca.SX(1.0))
    return FiniteStateSupervisor(
        "safe_mode", (Threat("obstacle near", "O"), Threat("robot near", "R")), fn, hysteresis_m
    )


def test_fsm_transitions_on_hand_made_states():
    fsm = hand_fsm(0.2)
    obstacle, robot = 1, 2
    seen, approaching, leaving = [1, 1], [-1.0, -1.0], [1.0, 1.0]
    assert fsm.transition(SAFE, [0.5, 0.5], seen, approaching) == SAFE  # outside both safe distances
    assert fsm.transition(SAFE, [-0.1, 0.5], seen, approaching) == obstacle  # inside and approaching
    assert fsm.transition(SAFE, [-0.1, 0.5], seen, leaving) == SAFE  # inside but leaving: no need
    assert fsm.transition(SAFE, [-0.1, -0.3], seen, approaching) == robot  # the most violated wins
    assert fsm.transition(SAFE, [-0.1, -0.1], seen, approaching) == obstacle  # ties: declaration order
    assert fsm.transition(SAFE, [-0.1, -0.3], [1, 0], approaching) == obstacle  # an unsensed threat is none
    assert fsm.transition(obstacle, [0.1, 0.5], seen, approaching) == obstacle  # held within the margin
    assert fsm.transition(obstacle, [0.25, 0.5], seen, approaching) == SAFE  # released beyond it
    assert fsm.transition(obstacle, [0.1, 0.5], seen, leaving) == SAFE  # released when leaving
    assert fsm.transition(obstacle, [0.1, 0.5], [0, 1], approaching) == SAFE  # released when lost
    assert fsm.transition(robot, [0.1, 0.1], seen, approaching) == robot  # holds its own threat
    assert fsm.transition(robot, [-0.05, 0.1], seen, approaching) == obstacle  # a new violation takes over
    assert hand_fsm(0.0).transition(obstacle, [0.0, 0.5], seen, approaching) == SAFE  # no margin


def test_fsm_keeps_its_state_in_the_run_memory():
    problem = formulations.build("nsb_crossing_3")
    fsm = problem.rule
    assert isinstance(fsm, FiniteStateSupervisor) and rule_takes_memory(fsm)
    a, b = problem.mode_index("A"), problem.mode_index("B")
    # robot 1 0.1 m inside the safe distance of an obstacle straight ahead (the motion task approaches it)
    x = problem.x0.copy()
    p = problem.p_default.copy().reshape(3, -1)
    p[0, :6] = [x[0] + 0.9, x[1], 0.0, 0.0, 1.0, 0.0]
    memory: dict = {}
    assert fsm(problem, x, p.reshape(-1), 0.0, memory=memory).tolist() == [a, b, b]
    p[0, 0] = x[0] + 1.1  # now 0.1 m outside, still approaching: held by the hysteresis
    assert fsm(problem, x, p.reshape(-1), 0.0, memory=memory).tolist() == [a, b, b]
    assert fsm(problem, x, p.reshape(-1), 0.0).tolist() == [b, b, b]  # no memory: starts from safe
    compiled = solvers.create("logic").compile(problem)
    compiled.solve(x, 0.0, p.reshape(-1))  # the backend remembers ...
    p[0, 0] = x[0] + 0.9
    compiled.solve(x, 0.0, p.reshape(-1))
    p[0, 0] = x[0] + 1.1
    held = compiled.solve(x, 0.0, p.reshape(-1))
    assert problem.w_to_modes(held.w[0]).tolist() == [a, b, b]
    compiled.reset()  # ... until a new run
    fresh = compiled.solve(x, 0.0, p.reshape(-1))
    assert problem.w_to_modes(fresh.w[0]).tolist() == [b, b, b]


def test_stateless_rules_are_still_called_with_four_arguments():
    def rule(problem, x, p, t_s):
        return np.zeros(problem.n_groups, dtype=int)

    assert not rule_takes_memory(rule)
    problem = formulations.build("nsb_crossing_3", rule="paper").with_changes(rule=rule)
    solution = solvers.create("logic").compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert problem.w_to_modes(solution.w[0]).tolist() == [0, 0, 0]


# ---------------------------------------------------------------------------
# short closed loops
# ---------------------------------------------------------------------------


def run(problem, solver: str, t_final_s: float) -> dict:
    compiled = solvers.create(solver).compile(problem)
    traj = closed_loop(problem, compiled, t_final_s=t_final_s)
    row = metrics(problem, traj)
    row["status"] = set(traj.step_status)
    return row


@pytest.mark.parametrize("solver, violation_m", [("sur", 0.05), ("logic", 0.1)])
def test_crossing_closed_loop_smoke(solver, violation_m):
    # robot 1 of nsb_crossing_3 (seed 0) meets the obstacle at (9.1, 0.8) m at t = 3.7 s; the
    # logic rule acts only inside the safe distance (one sample late: below (2 + 0.75) m/s * 0.05 s)
    problem = formulations.build("nsb_crossing_3")
    row = run(problem, solver, t_final_s=5.0)
    assert row["status"] == {"ok"} and row["n_steps"] == 100
    assert row["switches"] >= 1  # robot 1 switches to A at its obstacle
    assert row["min_distance"] > 0.9 and row["max_violation"] < violation_m


def test_formation_closed_loop_smoke():
    problem = formulations.build("nsb_formation", n_intervals=10, horizon_s=0.5)
    for solver in ("sur", "logic"):
        row = run(problem, solver, t_final_s=2.5)
        assert row["status"] == {"ok"} and row["n_steps"] == 50
        assert np.isfinite(row["cost"]) and row["min_distance"] > 0.7
        assert row["switches"] >= 1  # the first obstacle is sensed at about t = 2 s


def test_noisy_crossing_is_reproducible():
    problem = formulations.build("nsb_crossing_3", noise_std_m=0.05, seed=2)
    first, second = run(problem, "logic", 3.0), run(problem, "logic", 3.0)
    assert first["cost"] == second["cost"] and first["switches_per_agent"] == second["switches_per_agent"]
    quiet = run(formulations.build("nsb_crossing_3", seed=2), "logic", 3.0)
    assert quiet["cost"] != first["cost"]
