"""Tests for the NSB core (formulations.nsb) and the paper's scenarios (formulations.library.nsb.paper)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import formulations
from formulations.library.nsb.paper import MODE_NAMES, UNSEEN_OFFSET_M, NsbParams
from formulations.nsb import (
    DISTANCE_EPS_M2,
    clik_task,
    composite_tasks,
    composite_velocity,
    motion_task,
    obstacle_task,
    pseudo_inverse,
)

N_POINTS = 300


# ---------------------------------------------------------------------------
# composite tasks A and B of the paper, built by the generic construction
# ---------------------------------------------------------------------------


class PaperTasks:
    """Symbols and the composite tasks of eqs. (19)-(20) with a quadratic reference rho_d(t)."""

    def __init__(self):
        self.p = ca.SX.sym("p", 2)
        self.p_o = ca.SX.sym("p_o", 2)
        self.t = ca.SX.sym("t")
        self.c0 = ca.SX.sym("c0", 2)  # rho_d(t) = c0 + c1 t + c2 t^2
        self.c1 = ca.SX.sym("c1", 2)
        self.c2 = ca.SX.sym("c2", 2)
        self.d = ca.SX.sym("d")
        self.lam_a = ca.SX.sym("lam_a")
        self.lam_b = ca.SX.sym("lam_b")
        self.a = ca.SX.sym("a")  # activation of the obstacle task
        ref = self.c0 + self.c1 * self.t + self.c2 * self.t**2
        self.obstacle = obstacle_task(self.p, self.p_o, self.d, self.lam_a, activation=self.a)
        self.motion = motion_task(self.p, ref, self.t, self.lam_b)
        self.composites = composite_tasks([self.obstacle, self.motion])
        inputs = [self.p, self.p_o, self.t, self.c0, self.c1, self.c2, self.d, self.lam_a, self.lam_b, self.a]
        self.fn = ca.Function(
            "nsb",
            inputs,
            [
                self.composites[0][1],
                self.composites[1][1],
                self.obstacle.jacobian,
                self.obstacle.velocity,
                self.motion.velocity,
            ],
        )

    def __call__(self, pt: dict) -> tuple[np.ndarray, ...]:
        out = self.fn(
            pt["p"], pt["p_o"], pt["t"], pt["c0"], pt["c1"], pt["c2"], pt["d"], pt["lam_a"], pt["lam_b"], pt["a"]
        )
        return tuple(np.asarray(o, float) for o in out)


@pytest.fixture(scope="module")
def paper_tasks() -> PaperTasks:
    return PaperTasks()


def random_points(seed: int, n: int = N_POINTS, activation: float = 1.0, min_distance: float = 1e-3):
    """Random robot/obstacle/reference configurations with ||p - p_O|| > min_distance."""
    rng = np.random.default_rng(seed)
    points = []
    while len(points) < n:
        p = rng.uniform(-20.0, 20.0, 2)
        # mix far obstacles with very close ones (down to the 1e-3 m exclusion)
        scale = 10.0 ** rng.uniform(-3.0, 1.3)
        p_o = p + scale * rng.normal(size=2)
        if np.linalg.norm(p - p_o) <= min_distance:
            continue
        points.append(
            dict(
                p=p,
                p_o=p_o,
                t=rng.uniform(0.0, 12.0),
                c0=rng.uniform(-5.0, 5.0, 2),
                c1=rng.uniform(-3.0, 3.0, 2),
                c2=rng.uniform(-0.5, 0.5, 2),
                d=rng.uniform(0.2, 3.0),
                lam_a=rng.uniform(0.5, 30.0),
                lam_b=rng.uniform(0.5, 30.0),
                a=activation,
            )
        )
    return points


def hand_written(pt: dict) -> dict:
    """Eqs. (15)-(20) of the paper in numpy, with no smoothing of the distance."""
    diff = pt["p"] - pt["p_o"]
    dist = np.linalg.norm(diff)
    r = diff / dist
    v_a = r * pt["lam_a"] * (pt["d"] - dist)
    ref = pt["c0"] + pt["c1"] * pt["t"] + pt["c2"] * pt["t"] ** 2
    ref_dot = pt["c1"] + 2.0 * pt["c2"] * pt["t"]
    v_b = ref_dot + pt["lam_b"] * (ref - pt["p"])
    a_vel = v_a + (np.eye(2) - np.outer(r, r)) @ v_b
    return dict(r=r, dist=dist, v_a=v_a, v_b=v_b, A=a_vel, B=v_b)


def assert_close_rel(got, expected, scale, rtol=1e-10, what=""):
    """||got - expected|| <= rtol * scale, scale being the size of the terms that were summed."""
    err = float(np.linalg.norm(np.asarray(got).reshape(-1) - np.asarray(expected).reshape(-1)))
    assert err <= rtol * scale, f"{what}: error {err:.3e} > {rtol:.0e} * {scale:.3e}"


def _term_scale(pt, ref) -> float:
    # sizes of the summands: the obstacle term lam_a * (d + dist) and the motion term
    return 1.0 + pt["lam_a"] * (pt["d"] + ref["dist"]) + float(np.linalg.norm(ref["v_b"]))


def test_composite_order_names(paper_tasks):
    assert [order for order, _ in paper_tasks.composites] == [("obstacle", "motion"), ("motion", "obstacle")]
    assert MODE_NAMES[("obstacle", "motion")] == "A"
    assert MODE_NAMES[("motion", "obstacle")] == "B"


def test_composites_reproduce_paper_eqs_19_20(paper_tasks):
    # The 1e-12 m^2 smoothing under the square root (DISTANCE_EPS_M2) changes the distance
    # by a relative 0.5e-12 / ||p - p_O||^2, i.e. up to 5e-7 at the 1e-3 m exclusion: above
    # 1e-10 for ||p - p_O|| < ~0.07 m. The paper's formulas are hence compared with relative
    # tolerance 1e-10 plus that documented, deliberate deviation.
    for pt in random_points(seed=19):
        ref = hand_written(pt)
        comp_a, comp_b, _, v_a, v_b = paper_tasks(pt)
        scale = _term_scale(pt, ref)
        rtol = 1e-10 + DISTANCE_EPS_M2 / ref["dist"] ** 2
        assert_close_rel(v_a, ref["v_a"], scale, rtol, "v_A (eq. 18)")
        assert_close_rel(v_b, ref["v_b"], 1.0 + np.linalg.norm(ref["v_b"]), 1e-10, "v_B (eq. 16)")
        assert_close_rel(comp_a, ref["A"], scale, rtol, "composite A (eq. 19)")
        assert_close_rel(comp_b, ref["B"], scale, 1e-10, "composite B (eq. 20)")


def test_composites_reproduce_paper_to_1e10_away_from_the_obstacle(paper_tasks):
    # Plain 1e-10 relative tolerance where the smoothing is below it (||p - p_O|| > 0.1 m).
    for pt in random_points(seed=20, min_distance=0.1):
        ref = hand_written(pt)
        comp_a, comp_b, jac_a, _, _ = paper_tasks(pt)
        scale = _term_scale(pt, ref)
        assert_close_rel(jac_a, ref["r"], 1.0, 1e-10, "J_A = r^T (eq. 18)")
        assert_close_rel(comp_a, ref["A"], scale, 1e-10, "composite A (eq. 19)")
        assert_close_rel(comp_b, ref["B"], scale, 1e-10, "composite B (eq. 20)")


def test_composite_a_differs_from_b_in_general(paper_tasks):
    pts = random_points(seed=21, n=50, min_distance=0.1)
    differs = [np.linalg.norm(paper_tasks(pt)[0] - paper_tasks(pt)[1]) > 1e-6 for pt in pts]
    assert sum(differs) >= 45


def test_null_space_property_h2(paper_tasks):
    # The lower task does not disturb the higher one: J_A v = J_A v_A for composite A.
    for pt in random_points(seed=5):
        comp_a, _, jac_a, v_a, _ = paper_tasks(pt)
        lhs = float((jac_a @ comp_a).item())
        rhs = float((jac_a @ v_a).item())
        scale = 1.0 + _term_scale(pt, hand_written(pt))
        assert abs(lhs - rhs) <= 1e-10 * scale, (lhs, rhs)


def test_null_space_property_for_higher_task_in_3d():
    # A 1-D task on top of a 2-D task in R^3: the top task's velocity is kept exactly.
    q = ca.SX.sym("q", 3)
    top = clik_task("top", ca.dot(q, q), q, 4.0, 0.0, 2.0)
    low = clik_task("low", ca.vertcat(q[0] + q[2], q[1]), q, ca.vertcat(1.0, -1.0), 0.0, 3.0)
    fn = ca.Function("f", [q], [composite_velocity([top, low]), top.jacobian, top.velocity])
    rng = np.random.default_rng(3)
    for _ in range(200):
        qv = rng.normal(size=3) * 2.0
        v, jac, v_top = (np.asarray(o, float) for o in fn(qv))
        assert abs((jac @ v).item() - (jac @ v_top).item()) <= 1e-10 * (1.0 + np.abs(v).sum() * np.abs(jac).sum())


def test_activation_zero_makes_obstacle_task_inert(paper_tasks):
    for pt in random_points(seed=11, activation=0.0):
        ref = hand_written(pt)
        comp_a, comp_b, _, _, v_b = paper_tasks(pt)
        np.testing.assert_allclose(comp_a, comp_b, rtol=1e-12, atol=1e-12)
        assert_close_rel(comp_a.reshape(-1), ref["v_b"], 1.0 + np.linalg.norm(ref["v_b"]), 1e-10, "A with a = 0")
        np.testing.assert_allclose(v_b.reshape(-1), ref["v_b"], rtol=1e-10, atol=1e-10)


def test_activation_one_changes_composite_a(paper_tasks):
    pts = random_points(seed=12, n=50, min_distance=0.1)
    n_diff = 0
    for pt in pts:
        on = paper_tasks(pt)[0]
        off = paper_tasks(dict(pt, a=0.0))[0]
        n_diff += np.linalg.norm(on - off) > 1e-6
    assert n_diff >= 45


# ---------------------------------------------------------------------------
# M = h! composite tasks
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("h", "expected"), [(1, 1), (2, 2), (3, 6), (4, 24)])
def test_number_of_composites_is_h_factorial(h, expected):
    q = ca.SX.sym("q", 4)
    tasks = [clik_task(f"task{i}", q[i], q, float(i), 0.0, 1.0) for i in range(h)]
    composites = composite_tasks(tasks)
    assert len(composites) == expected == math.factorial(h)
    orders = [order for order, _ in composites]
    assert len(set(orders)) == expected
    for order in orders:
        assert sorted(order) == sorted(t.name for t in tasks)
    for _, velocity in composites:
        assert velocity.shape == (4, 1)


def test_composite_velocity_of_decoupled_tasks():
    # Tasks on distinct components of q do not interact: every order gives the same velocity.
    q = ca.SX.sym("q", 4)
    tasks = [clik_task(f"task{i}", q[i], q, float(i), 0.0, 1.0 + i) for i in range(4)]
    fn = ca.Function("f", [q], [v for _, v in composite_tasks(tasks)])
    qv = np.array([0.3, -1.0, 2.5, 7.0])
    expected = [(1.0 + i) * (float(i) - qv[i]) for i in range(4)]
    for v in fn(qv):
        np.testing.assert_allclose(np.asarray(v).reshape(-1), expected, rtol=1e-14, atol=1e-14)


def test_composite_velocity_needs_a_task():
    with pytest.raises(ValueError, match="tasks"):
        composite_velocity([])


# ---------------------------------------------------------------------------
# pseudo-inverse
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(2, 4), (1, 2), (3, 3)])
def test_pseudo_inverse_is_right_inverse(shape):
    jac = ca.SX.sym("J", *shape)
    fn = ca.Function("pinv", [jac], [pseudo_inverse(jac)])
    rng = np.random.default_rng(shape[0] * 10 + shape[1])
    checked = 0
    while checked < 50:
        jv = rng.normal(size=shape)
        if np.linalg.cond(jv) > 1e6:
            continue
        pinv = np.asarray(fn(jv), float)
        assert pinv.shape == (shape[1], shape[0])
        np.testing.assert_allclose(jv @ pinv, np.eye(shape[0]), atol=1e-10)
        np.testing.assert_allclose(pinv, np.linalg.pinv(jv), atol=1e-10 * np.abs(pinv).max())
        checked += 1


# ---------------------------------------------------------------------------
# the paper's scenarios
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def static_problem():
    return formulations.build("nsb_static")


@pytest.fixture(scope="module")
def dynamic_problem():
    return formulations.build("nsb_dynamic")


def references(t: float) -> np.ndarray:
    """The three robots' references of eqs. (21)-(23), 0.9 read as 1.9."""
    s = 1.9 * t
    return np.array([1.0 + s, 1.0 + s, -4.0 + s, 1.0 + s, 1.0 + s, -4.0 + s])


@pytest.mark.parametrize("t", [0.0, 0.7, 3.3, 10.0])
def test_robot_references(static_problem, t):
    prob = static_problem
    x_ref = references(t)
    out = prob.output_function(x=x_ref, u=prob.u_init, p=prob.p_default, t=t)
    np.testing.assert_allclose(np.asarray(out["tracking_error"]).reshape(-1), 0.0, atol=1e-12)
    assert float(prob.stage_cost_function(x_ref, prob.u_init, prob.p_default, t)) == pytest.approx(0.0, abs=1e-20)
    # robot 1 moving at 0.9 m/s per axis (the text's literal reading) is off its reference
    x_slow = x_ref.copy()
    x_slow[0:2] = 1.0 + 0.9 * t
    err = np.asarray(prob.output_function(x=x_slow, u=prob.u_init, p=prob.p_default, t=t)["tracking_error"]).reshape(-1)
    np.testing.assert_allclose(err[0], math.sqrt(2.0) * 1.0 * t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(err[1:], 0.0, atol=1e-12)
    cost = float(prob.stage_cost_function(x_slow, prob.u_init, prob.p_default, t))
    assert cost == pytest.approx(2.0 * t**2, rel=1e-12, abs=1e-20)  # K_1 = 1


def test_dynamic_obstacle_of_robot_1(dynamic_problem, static_problem):
    for t in (0.0, 1.0, 4.3, 12.0):
        np.testing.assert_allclose(dynamic_problem.environment.positions(t)[0], [10.0, 2.14 * t], rtol=1e-15)
        # the other obstacles are the static ones
        np.testing.assert_array_equal(dynamic_problem.environment.positions(t)[1:], [[8.0, 12.5], [16.0, 11.5]])
    np.testing.assert_array_equal(static_problem.environment.positions(5.0)[0], [10.0, 10.5])


def _state_with_robot1_at(prob, position) -> np.ndarray:
    x = np.array(prob.x0, float)
    x[0:2] = position
    return x


def test_sensing_within_radius(static_problem):
    env = static_problem.environment
    assert env.sensing_radius_m == 1.5
    x = _state_with_robot1_at(static_problem, [9.0, 10.5])  # 1.0 m left of obstacle 1 (10, 10.5)
    p = env.measure(0.3, x, {}).reshape(3, 6)
    np.testing.assert_allclose(p[0], [10.0, 10.5, 0.0, 0.0, 1.0, 0.3])
    # robots 2 and 3 at their starts see nothing
    np.testing.assert_array_equal(p[1:, 4], [0.0, 0.0])


def test_sensing_beyond_radius(static_problem):
    env = static_problem.environment
    x = _state_with_robot1_at(static_problem, [8.4, 10.5])  # 1.6 m from (10, 10.5), 2.04 m from (8, 12.5)
    p = env.measure(0.3, x, {}).reshape(3, 6)
    assert p[0, 4] == 0.0
    np.testing.assert_allclose(p[0, 0:2], [8.4 + UNSEEN_OFFSET_M, 10.5])


def test_sensing_keeps_the_closest_obstacle(static_problem):
    env = static_problem.environment
    # 1.35 m from (10, 10.5) and 1.49 m from (8, 12.5): both within the radius
    x = _state_with_robot1_at(static_problem, [9.0, 11.4])
    dists = np.linalg.norm(env.positions(0.0) - x[0:2], axis=1)
    assert (dists[:2] <= 1.5).all()
    p = env.measure(0.0, x, {}).reshape(3, 6)
    np.testing.assert_allclose(p[0, 0:2], env.positions(0.0)[np.argmin(dists)])


def test_constant_velocity_predictor():
    prob = formulations.build("nsb_dynamic", predictor="constant_velocity")
    env = prob.environment
    memory: dict = {}
    x = _state_with_robot1_at(prob, [9.5, 2.14])  # 0.5 m from the moving obstacle at t = 1
    first = env.measure(1.0, x, memory).reshape(3, 6)
    np.testing.assert_allclose(first[0], [10.0, 2.14, 0.0, 0.0, 1.0, 1.0], rtol=1e-14)
    second = env.measure(1.05, x, memory).reshape(3, 6)
    np.testing.assert_allclose(second[0, 0:2], [10.0, 2.14 * 1.05], rtol=1e-14)
    np.testing.assert_allclose(second[0, 2:4], [0.0, 2.14], rtol=1e-9, atol=1e-12)
    assert second[0, 4] == 1.0 and second[0, 5] == 1.05
    # a fresh memory has no history: no velocity
    fresh = env.measure(1.05, x, {}).reshape(3, 6)
    np.testing.assert_array_equal(fresh[0, 2:4], [0.0, 0.0])


def test_static_predictor_gives_zero_velocity(dynamic_problem):
    env = dynamic_problem.environment
    assert env.predictor == "static"
    memory: dict = {}
    x = _state_with_robot1_at(dynamic_problem, [9.5, 2.14])
    env.measure(1.0, x, memory)
    second = env.measure(1.05, x, memory).reshape(3, 6)
    assert second[0, 4] == 1.0
    np.testing.assert_array_equal(second[0, 2:4], [0.0, 0.0])


def test_predicted_obstacle_moves_in_the_problem():
    # The measured velocity enters the OCP: obstacle = p_O + v_O (t - t_measured).
    prob = formulations.build("nsb_dynamic", predictor="constant_velocity")
    memory: dict = {}
    x = _state_with_robot1_at(prob, [9.5, 2.14])
    prob.environment.measure(1.0, x, memory)
    p = prob.environment.measure(1.05, x, memory)
    t_later = 2.0
    dist = np.asarray(prob.output_function(x=x, u=prob.u_init, p=p, t=t_later)["distance"]).reshape(-1)
    true_obstacle = np.array([10.0, 2.14 * t_later])
    assert dist[0] == pytest.approx(np.linalg.norm(x[0:2] - true_obstacle), rel=1e-8)


def test_truth_always_sees_the_nearest_obstacle(dynamic_problem):
    env = dynamic_problem.environment
    rng = np.random.default_rng(0)
    for _ in range(100):
        t = rng.uniform(0.0, 12.0)
        x = rng.uniform(-30.0, 40.0, 6)
        p = env.truth(t, x).reshape(3, 6)
        obstacles = env.positions(t)
        for i in range(3):
            nearest = obstacles[np.argmin(np.linalg.norm(obstacles - x[2 * i : 2 * i + 2], axis=1))]
            assert p[i, 4] == 1.0
            np.testing.assert_array_equal(p[i, 0:2], nearest)


def test_logic_rule(static_problem):
    prob = static_problem
    env = prob.environment
    a, b = prob.mode_index("A"), prob.mode_index("B")
    assert (a, b) == (0, 1)
    cases = [
        ([9.2, 10.5], a),  # sensed, 0.8 m < d = 1 m
        ([9.7, 10.9], a),  # sensed, 0.5 m
        ([8.8, 10.5], b),  # sensed, 1.2 m > d
        ([8.0, 10.5], b),  # not sensed (2 m)
    ]
    for position, expected in cases:
        x = _state_with_robot1_at(prob, position)
        p = env.measure(0.0, x, {})
        modes = np.asarray(prob.rule(prob, x, p, 0.0))
        assert modes.tolist() == [expected, b, b], (position, modes)
    # a near obstacle that is not sensed (seen = 0 in p) gives B
    x = _state_with_robot1_at(prob, [9.2, 10.5])
    p = env.measure(0.0, x, {}).reshape(3, 6)
    p[0, 4] = 0.0
    assert np.asarray(prob.rule(prob, x, p.reshape(-1), 0.0)).tolist() == [b, b, b]


def test_mode_cost_of_a_only_while_nothing_is_sensed(static_problem):
    prob = static_problem
    env = prob.environment
    weight = NsbParams().preference_weight
    assert weight > 0
    # nothing sensed: A carries the preference cost, B none
    x = np.array(prob.x0, float)
    p = env.measure(0.0, x, {})
    costs = np.asarray(prob.mode_cost_function(x, prob.u_init, p, 0.0)).reshape(-1)
    np.testing.assert_allclose(costs, [weight, 0.0] * 3)
    # robot 1 senses its obstacle: its A is free, the others are unchanged
    x = _state_with_robot1_at(prob, [9.0, 10.5])
    p = env.measure(0.0, x, {})
    costs = np.asarray(prob.mode_cost_function(x, prob.u_init, p, 0.0)).reshape(-1)
    np.testing.assert_allclose(costs, [0.0, 0.0, weight, 0.0, weight, 0.0])
