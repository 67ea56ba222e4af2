"""A seeded family of random nonlinear switched problems, for testing defaults on problems nobody tuned.

``random_switched(seed)`` draws a problem of n states (2..4), M modes (2..4) and N intervals
(20..40) of ``dt_s`` = 0.1 s, unless the options fix them:

    x_i' = -a_i x_i + b_i tanh(x_{i+1})                           (drift, stable)
           + sum_j w_j (v_ji + g_ji phi_ji(x_k))                   (mode j, k another state)
           [+ beta u on the last state, u in [-1, 1]]              (controls=True)
    minimise  int (x_1 - r_1 - rho sin(omega t))^2 q_1 + sum_{i>1} q_i (x_i - r_i)^2 [+ q_u u^2] dt,
    |x_i| <= B_i,    c - x_1 >= 0 while mode m0 is on     [x_2 - d >= 0 while m1 is on, M >= 3].

phi_ji is tanh, sin or s^2 / (1 + s^2) (all bounded by 1), which one by (i + j) mod 3; the state it
reads is ``k = (i + 1 + j mod (n - 1)) mod n``, never i. Every number is a fraction of a_i B_i:

- the last mode, ``safe``, has |b_i| + |v_ji| + |g_ji| (+ |beta|) <= 0.9 a_i B_i and drives x_1
  down, so the box |x_i| <= max(|x0_i|, 0.9 B_i) is invariant under it (x_i' points inwards on its
  faces; explicit Euler keeps it while a_i dt <= 1): from x0 (|x0_i| <= 0.6 B_i) the safe mode
  alone is feasible for ever, and every instance is feasible by construction;
- mode m0 pushes x_1 up by 1.8..2.4 a_1 B_1: held a few seconds it leaves x_1's bound (its
  equilibrium is above 1.3 B_1), so it is allowed only while x_1 <= c (c in 0.2..0.5 B_1), and
  the reference of x_1 lies above c: the vanishing constraint is what the plan must respect; with
  M >= 3, mode m1 pushes x_2 down the same way and is allowed only while x_2 >= d;
- the other modes push with 0.3..1.3 a_i B_i: some of them break a bound if held, others do not.

The NLP integrates with one explicit Euler step per interval (the Problem's default, and a tenth
of RK4's NLP: about 40 000 instructions of C against 390 000 for 4 states and 3 modes at N = 30);
the plant with RK4, 4 steps per interval.

Compile sharing: with ``n_states``, ``n_modes``, ``n_intervals`` and ``controls`` given, every seed
gives the same sequence of CasADi operations (which term goes where depends on the structure
only); the seed draws numbers only, from ranges away from 0 and +-1 so that CasADi simplifies
none of them away. The seed's structure draws come first, so ``random_switched(seed=3)`` and
``random_switched(seed=3, n_states=..., ...)`` with the values it drew are the same instance
(NumPy's PCG64 generator: the same on every machine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ProblemError
from ..limits import MAX_INTERVALS
from ..problem import ModeGroup, PathConstraint, Problem
from ..registry import builder
from ..settings import Discretisation, ScenarioSettings

__all__ = ["RandomSwitched", "draw", "draw_structure", "random_switched"]

STATES_DRAWN = (2, 4)
MODES_DRAWN = (2, 4)
INTERVALS_DRAWN = (20, 40)
"""Inclusive ranges the seed draws the sizes from when they are not given."""
MAX_STATES = 20
MAX_MODES = 20
MAX_DT_S = 0.5
"""dt_s * a_i <= 0.7 (a_i <= 1.4 / s): explicit Euler keeps the safe mode's box invariant."""
SAFE_BUDGET = 0.9
"""|b_i| + |v_safe,i| + |g_safe,i| + |beta| <= SAFE_BUDGET a_i B_i: the safe mode's invariant box."""


@dataclass(frozen=True)
class RandomSwitched:
    """The numbers of one instance (n states, M modes): rates ``a`` (1/s), bounds ``bound`` (B),
    coupling ``b``, mode constants ``v`` and nonlinear coefficients ``g`` (M x n), control gain
    ``beta`` (0 without control), weights ``q`` and ``q_u``, references ``r``, the x_1 reference's
    amplitude ``rho`` and frequency ``omega`` (rad/s), thresholds ``c`` (x_1 under m0) and ``d``
    (x_2 under m1, NaN for M = 2), the initial state ``x0``."""

    a: np.ndarray
    bound: np.ndarray
    b: np.ndarray
    v: np.ndarray
    g: np.ndarray
    beta: float
    q: np.ndarray
    q_u: float
    r: np.ndarray
    rho: float
    omega: float
    c: float
    d: float
    x0: np.ndarray


def _int_option(name: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ProblemError(f"{name}: expected an integer in [{low}, {high}], got {value!r}")
    return int(value)


def draw_structure(
    seed: int, n_states: int | None = None, n_modes: int | None = None, n_intervals: int | None = None
) -> tuple[int, int, int, np.random.Generator]:
    """(n, M, N) of ``seed`` where not given, and the generator the instance's numbers come from
    (the three sizes are always drawn first, so giving them does not change the numbers)."""
    seed = _int_option("seed", seed, 0, 2**32 - 1)
    rng = np.random.default_rng(seed)
    drawn = [int(rng.integers(lo, hi + 1)) for lo, hi in (STATES_DRAWN, MODES_DRAWN, INTERVALS_DRAWN)]
    n = drawn[0] if n_states is None else _int_option("n_states", n_states, 2, MAX_STATES)
    m = drawn[1] if n_modes is None else _int_option("n_modes", n_modes, 2, MAX_MODES)
    if n_intervals is not None:
        n_intervals = _int_option("n_intervals", n_intervals, 1, MAX_INTERVALS)
    return n, m, drawn[2] if n_intervals is None else n_intervals, rng


def _magnitude(rng: np.random.Generator, low: float, high: float, size, signed: bool = True) -> np.ndarray:
    """Uniform in [low, high], times a random sign where ``signed``."""
    value = rng.uniform(low, high, size)
    return value * rng.choice((-1.0, 1.0), size) if signed else value


def draw(n_states: int, n_modes: int, controls: bool, rng: np.random.Generator) -> RandomSwitched:
    """The numbers of an instance with this structure, from ``rng`` (see the module docstring)."""
    n, m = n_states, n_modes
    a = rng.uniform(0.6, 1.4, n)
    bound = rng.uniform(1.0, 2.0, n)
    scale = a * bound  # every push is a fraction of a_i B_i
    b = _magnitude(rng, 0.1, 0.2, n) * scale
    v = _magnitude(rng, 0.3, 1.3, (m, n)) * scale
    g = _magnitude(rng, 0.1, 0.3, (m, n)) * scale
    v[0] = _magnitude(rng, 0.15, 0.5, n) * scale
    v[0, 0] = rng.uniform(1.8, 2.4) * scale[0]  # m0 raises x_1 beyond its bound
    if m >= 3:
        v[1, 1] = -rng.uniform(1.8, 2.4) * scale[1]  # m1 lowers x_2 beyond its bound
    v[-1] = _magnitude(rng, 0.15, 0.3, n) * scale  # safe: within the budget
    v[-1, 0] = -abs(v[-1, 0])  # and drives x_1 down
    g[-1] = _magnitude(rng, 0.1, 0.2, n) * scale
    beta = float(rng.uniform(0.1, 0.2) * scale[-1]) if controls else 0.0
    c = float(rng.uniform(0.2, 0.5) * bound[0])
    d = float(-rng.uniform(0.2, 0.5) * bound[1]) if m >= 3 else math.nan
    x0 = _magnitude(rng, 0.05, 0.6, n) * bound
    x0[0] = -rng.uniform(0.05, 0.6) * bound[0]  # below c: m0 may start
    if m >= 3:
        x0[1] = rng.uniform(0.05, 0.6) * bound[1]  # above d: m1 may start
    return RandomSwitched(
        a=a,
        bound=bound,
        b=b,
        v=v,
        g=g,
        beta=beta,
        q=rng.uniform(0.5, 2.0, n),
        q_u=float(rng.uniform(0.05, 0.2)),
        r=np.r_[c + rng.uniform(0.1, 0.3) * bound[0], _magnitude(rng, 0.1, 0.5, n - 1) * bound[1:]],
        rho=float(rng.uniform(0.1, 0.3) * bound[0]),
        omega=float(rng.uniform(0.5, 1.5)),
        c=c,
        d=d,
        x0=x0,
    )


def _term(kind: int, s: ca.SX) -> ca.SX:
    """The bounded nonlinearity of a kind: tanh, sin, or s^2 / (1 + s^2)."""
    if kind == 0:
        return ca.tanh(s)
    if kind == 1:
        return ca.sin(s)
    return s**2 / (1 + s**2)


def _dynamics(numbers: RandomSwitched, x: ca.SX, u: ca.SX) -> tuple[ca.SX, list[ca.SX]]:
    """Drift and mode vector fields; which term reads which state depends on (n, M) only."""
    n, m = len(numbers.a), len(numbers.v)
    drift = [-numbers.a[i] * x[i] + numbers.b[i] * ca.tanh(x[(i + 1) % n]) for i in range(n)]
    if u.numel():
        drift[-1] = drift[-1] + numbers.beta * u[0]
    fields = []
    for j in range(m):
        reads = [(i + 1 + j % (n - 1)) % n for i in range(n)]
        fields.append(
            ca.vertcat(*[numbers.v[j, i] + numbers.g[j, i] * _term((i + j) % 3, x[reads[i]]) for i in range(n)])
        )
    return ca.vertcat(*drift), fields


def _cost(numbers: RandomSwitched, x: ca.SX, u: ca.SX, t: ca.SX) -> ca.SX:
    reference = numbers.r[0] + numbers.rho * ca.sin(numbers.omega * t)
    cost = numbers.q[0] * (x[0] - reference) ** 2
    for i in range(1, x.numel()):
        cost = cost + numbers.q[i] * (x[i] - numbers.r[i]) ** 2
    if u.numel():
        cost = cost + numbers.q_u * u[0] ** 2
    return cost


@builder("random_switched", "seeded random nonlinear switched problems (2-4 states, 2-4 modes), vanishing constraints")
def random_switched(
    seed: int = 0,
    n_states: int | None = None,
    n_modes: int | None = None,
    n_intervals: int | None = None,
    controls: bool = False,
    dt_s: float = 0.1,
    t_final_s: float | None = None,
    integrator: str = "euler",
) -> Problem:
    """One instance of the family (see the module docstring). ``n_states``, ``n_modes``,
    ``n_intervals``: None draws them from the seed; ``controls``: one continuous control u in
    [-1, 1] on the last state; ``dt_s``: interval length (s); ``t_final_s``: closed-loop run length
    (default the horizon, N dt_s); ``integrator``: the NLP's (the plant integrates with RK4, 4 steps
    per interval)."""
    if not isinstance(controls, (bool, np.bool_)):
        raise ProblemError(f"controls: expected true or false, got {controls!r}")
    if isinstance(dt_s, bool) or not isinstance(dt_s, (int, float)) or not 0 < dt_s <= MAX_DT_S:
        raise ProblemError(f"dt_s: expected a number in (0, {MAX_DT_S}] s, got {dt_s!r}")
    n, m, n_int, rng = draw_structure(seed, n_states, n_modes, n_intervals)
    numbers = draw(n, m, bool(controls), rng)
    x, w, t = ca.SX.sym("x", n), ca.SX.sym("w", m), ca.SX.sym("t")
    u = ca.SX.sym("u", 1) if controls else ca.SX(0, 1)
    drift, fields = _dynamics(numbers, x, u)
    modes = ("m0", *(f"m{j}" for j in range(1, m - 1)), "safe")
    constraints = [PathConstraint("m0_x1_max", numbers.c - x[0], mode="m0")]
    if m >= 3:
        constraints.append(PathConstraint("m1_x2_min", x[1] - numbers.d, mode="m1"))
    horizon_s = n_int * float(dt_s)
    described = ["raises x1; only while x1 <= c", *(["lowers x2; only while x2 >= d"] if m >= 3 else [])]
    described += ["random push"] * (m - 1 - len(described)) + ["keeps every state within its bounds"]
    return Problem(
        name="random_switched",
        scenario="random_switched",
        x=x,
        w=w,
        t=t,
        u=u,
        drift=drift,
        mode_dynamics=fields,
        mode_groups=[ModeGroup("mode", modes, tuple(described))],
        state_names=[f"x{i + 1}" for i in range(n)],
        control_names=["u"] if controls else (),
        x0=numbers.x0,
        x_lb=-numbers.bound,
        x_ub=numbers.bound,
        u_lb=-1.0,
        u_ub=1.0,
        horizon_s=horizon_s,
        n_intervals=n_int,
        stage_cost=_cost(numbers, x, u, t),
        path_constraints=constraints,
        settings=ScenarioSettings(Discretisation(integrator), t_final_s=horizon_s if t_final_s is None else t_final_s),
        description=f"random switched, {n} states, {m} modes{', a control' if controls else ''} (seed {seed})",
        metadata={"seed": seed, "numbers": numbers, "safe_mode": "safe"},
    )
