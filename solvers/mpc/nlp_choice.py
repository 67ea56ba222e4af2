"""``nlp=auto``: fatrop or Ipopt for a relaxed NLP, chosen at compile time by a measured warm-up.

Fatrop and Ipopt run the same filter interior-point method; where fatrop does well it takes the
same iterations as Ipopt at a lower cost each (its Riccati recursion exploits the stages; on the
paper's robots 2-2.5 times cheaper per iteration). It does badly in two situations, both seen in
the library:

- the reduced Hessian is singular in the relaxed modes (singular arcs, or a mode that is a mix of
  others, as coast = (accelerate + brake) / 2): fatrop's inertia correction keeps regularizing
  and the steps stay tiny (egerstedt: 379 iterations at x0 against Ipopt's 18; a switched double
  integrator: 3000, not converged, against 17);
- every iteration is dominated by evaluating the NLP functions (fine integration grids, long
  horizons: Lotka-Volterra's 12 000 Euler steps, the F-8), where fatrop's cheaper linear algebra
  buys nothing and its warm-started solves take more iterations than Ipopt's (from its own
  solution fatrop takes 1 iteration, Ipopt 0; in Lotka-Volterra's closed loop 4.0 against 2.3
  on average); centralized h = 3 NSB problems have warm-started solves that fatrop needs 5-10
  times more iterations for.

So the choice is measured, on the solves a closed loop does: a cold solve at x0, then
``WARMUP_SAMPLES`` warm-started samples, each from the state the NLP's own integrator reaches
with the first interval's rounded modes (a closed loop's disturbance), each made as a closed loop
makes it (the warm solve, then the cold race where it stops at ``cold_race_iter``: on problems
with vanishing constraints fatrop's warm solves often stop there and its races take thousands of
iterations, which the warm solves alone do not show; fatrop within its budget and the other
solver as the fallback, ``fatrop_budget_iter`` and ``nlp_fallback``, as in the loop) and timed as
the best of ``WARMUP_REPEATS``.
Both solvers run it with the solvers they would use (nothing is built twice:
the loser's two solvers are the only extra cost of compiling, and its cold one is the fallback
below), Ipopt only when fatrop's warm-up leaves it something to win (:func:`clearly_fatrop`).
An agent-separable problem is measured on its first agent, and the choice used for every agent.
The estimate of a closed-loop run is the cold solve plus the mean warm-started solve for each
further sample of the problem's run.

A warm-up *fails* when its cold solve at x0 does not converge, the fallback's included (a status
other than ok: the iteration limit, infeasible, ...) or gives a non-finite iterate, or a
warm-started solve does; a sample the fallback solved counts its time and both solvers' iterations;
a cold solve that converges in more than ``AUTO_FATROP_BUDGET`` iterations is only *slow*: its
warm-started solves are measured as any other's, and a slow fatrop always has Ipopt measured
too. A solver that failed never wins over one that converged, however slowly: Ipopt is chosen
when fatrop failed and Ipopt did not, fatrop in the reverse case, and Ipopt when both failed
(it has a wall-time limit, ``time_limit_s``, and a restoration phase for infeasible iterates;
fatrop has neither). Between two converged solvers, Ipopt is chosen when fatrop's iterations
are not clearly cheaper (its cold solve's time per iteration above ``IPOPT_MARGIN`` of Ipopt's:
then Ipopt's better warm starts decide, and its cold solve is at most 1 / IPOPT_MARGIN times
slower), or when Ipopt's estimate is below ``IPOPT_MARGIN`` of fatrop's; otherwise fatrop. The
margin keeps the default where the two are close (either is then within 18 % of the other), so
that timing noise rarely changes the choice. The choice and what was measured (statuses,
iterations, times) are recorded in every step of the trajectory (``solver_nlp_choice``) and
shown by ``miocp-bench show``.

Whatever the choice, a sample the chosen solver still fails in closed loop (or open loop) is
solved once more by the other one (``nlp_fallback``, see
:meth:`~solvers.mpc.fast_mpc.WarmStartedNlp.solve`), and ``solver_nlp`` says per step which
solver produced it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the part types import this module
    from ..transcription.nlp import NlpResult
    from .fast_mpc import WarmStartedNlp
    from .settings import NlpSettings

AUTO_FATROP_BUDGET = 100
"""A converged solve at x0 in more iterations than this is slow (not failed): fatrop's warm-up is then
never clear enough to skip Ipopt's (:func:`clearly_fatrop`), and both are compared by their estimates."""
WARMUP_SAMPLES = 10
"""Warm-started solves after the cold one."""
WARMUP_REPEATS = 2
"""Each warm-started solve of the warm-up is timed as the best of this many (same inputs, same result)."""
WARMUP_LIMIT_S = 60.0
"""The wall time the warm-up may take (both solvers, both warm starts) before it is stopped and Ipopt
used: fatrop has no time limit of its own and does not return where an iterate evaluates to NaN."""
IPOPT_MARGIN = 0.85
"""Ipopt is chosen when its closed-loop estimate is below this fraction of fatrop's, or when
fatrop's iterations of the cold solve cost more than this fraction of Ipopt's."""


@dataclass
class Trial:
    """One solver's warm-up: statuses, iterations and times of the cold solve and the warm ones."""

    solver: str
    iterations: list[int] = field(default_factory=list)
    times_ms: list[float] = field(default_factory=list)
    samples: int = 1
    """Samples of the problem's closed-loop run (what the estimate extrapolates to)."""
    failed: str = ""
    """Why the solver failed here ("" if it did not): not stage-wise, its cold solve at x0 not
    converged (a status other than ok), or a non-finite iterate."""
    by_fallback: int = 0
    """Solves of the warm-up that the other solver produced (``nlp_fallback``: the solver failed, or
    fatrop went over its budget, and the other converged)."""

    @property
    def slow(self) -> bool:
        """Converged at x0, but in more than AUTO_FATROP_BUDGET iterations (not a failure)."""
        return not self.failed and bool(self.iterations) and self.iterations[0] > AUTO_FATROP_BUDGET

    @property
    def estimate_ms(self) -> float:
        """A closed-loop run's solve time: the cold solve, then the mean warm solve per sample."""
        warm = self.times_ms[1:]
        return self.times_ms[0] + (self.samples - 1) * (float(np.mean(warm)) if warm else self.times_ms[0])

    @property
    def ms_per_iteration(self) -> float:
        """Time per iteration of the cold solve (many iterations: a steady measure of their cost)."""
        return self.times_ms[0] / max(self.iterations[0], 1)

    def summary(self) -> str:
        warm = self.times_ms[1:]
        its = "+".join(str(i) for i in self.iterations)
        mean = f", warm {np.mean(warm):.2f} ms each" if warm else ""
        other = f", {self.by_fallback} of them by the fallback" if self.by_fallback else ""
        return f"cold {self.times_ms[0]:.1f} ms{mean} ({its} iterations{other})"

    def outcome(self) -> str:
        """What its warm-up measured, in words: how it failed, or its times and iterations."""
        return self.failed or f"converged: {self.summary()}"


def _timed(solve, repeats: int = 1) -> tuple[NlpResult, float]:
    """The last of ``repeats`` (at least one) solves, and the best time of them in ms."""
    start = time.perf_counter()
    result = solve()
    best_ms = 1e3 * (time.perf_counter() - start)
    for _ in range(repeats - 1):
        start = time.perf_counter()
        result = solve()
        best_ms = min(best_ms, 1e3 * (time.perf_counter() - start))
    return result, best_ms


def _disturbed_state(part: WarmStartedNlp, res: NlpResult, t_s: float, p: np.ndarray) -> np.ndarray:
    """The state after one interval with the first interval's modes rounded (argmax per group),
    by the NLP's own integrator: what a closed loop's next sample starts from."""
    pr = part.nlp.problem
    w = np.zeros(pr.nw)
    for sl in pr.group_slices:
        w[sl.start + int(np.argmax(res.w[0, sl]))] = 1.0
    return part.nlp.step(res.x[0], w, res.u[0], p, t_s)[0]


def _warm_samples(part: WarmStartedNlp, cold: NlpResult, p: np.ndarray, repeats: int = 1):
    """The warm-up's warm-started solves after ``cold``, with ``part``'s current settings: each
    from the state the last one reaches with its first interval's modes rounded
    (:func:`_disturbed_state`); yields (result, best time in ms of ``repeats`` solves)."""
    dt_s, res = part.nlp.problem.dt_s, cold
    for k in range(1, WARMUP_SAMPLES + 1):
        x, last = _disturbed_state(part, res, (k - 1) * dt_s, p), res
        res, ms = _timed(lambda x=x, k=k, last=last: part.solve_sample(x, k * dt_s, p, last), repeats)
        yield res, ms


def _warm_iterations(part: WarmStartedNlp, cold: NlpResult, p: np.ndarray) -> list[int]:
    """The iterations of the warm-up's warm-started solves after ``cold`` (:func:`_warm_samples`);
    a non-finite solve counts as the iteration limit for itself and every later sample."""
    iterations: list[int] = []
    for res, _ in _warm_samples(part, cold, p):
        if not np.isfinite(res.primal).all():
            return iterations + [part.settings.max_iter] * (WARMUP_SAMPLES - len(iterations))
        iterations.append(res.iterations)
    return iterations


def choose_warm_start(part: WarmStartedNlp, settings: NlpSettings) -> tuple[str, str]:
    """``warm_start=auto``: ``simulate`` or ``shift``, and why, for ``settings.nlp`` on ``part``.

    Both warm starts run the warm-up's warm-started solves (:func:`run_trial`'s, from one cold
    solve at x0); ``shift`` is chosen when its solves took fewer iterations in all, else
    ``simulate`` (ties included: from x0 the paper's robots converge in one iteration either way,
    and their hard samples, an obstacle coming into view, come later; there the simulated start
    saves iterations). When the cold solve does not converge there is nothing to compare, and on
    a free end time (:meth:`~solvers.transcription.nlp.RelaxedNlp.simulate` shifts only): ``shift``.
    Iterations, not times: for a given NLP solver the choice is the same on every run. Measured on the
    library (docs/fast_mpc.md): the simulated start is faster on the NSB problems and the double
    tank, slower where the plan must meet terminal constraints (Fuller's problem: the plan simulated
    from the measured state misses its end point) or the shifted plan is already optimal to within
    a step (Lotka-Volterra with Ipopt); the warm-up sees both."""
    pr = part.nlp.problem
    if part.nlp.idx_T is not None:
        return "shift", "shift: the NLP's horizon is free (a variable), so simulate is the shift there"
    x0, p = pr.x0.copy(), pr.p_default
    part.use_settings(replace(settings, warm_start="shift"))
    cold = part.solve_sample(x0, 0.0, p)
    if cold.status != "ok" or not np.isfinite(cold.primal).all():
        part.reset()
        return (
            "shift",
            f"shift: the warm-up's cold solve at x0 did not converge ({cold.return_status}), nothing to compare",
        )
    shift = _warm_iterations(part, cold, p)
    part.use_settings(replace(settings, warm_start="simulate"))
    simulate = _warm_iterations(part, cold, p)
    part.reset()
    counts = f"simulate {'+'.join(map(str, simulate))}, shift {'+'.join(map(str, shift))} iterations"
    if sum(shift) < sum(simulate):
        return "shift", f"shift: its warm-started solves took fewer iterations in the warm-up ({counts})"
    return "simulate", f"simulate: its warm-started solves took no more iterations in the warm-up ({counts})"


def run_trial(part: WarmStartedNlp, settings: NlpSettings) -> Trial:
    """The warm-up of one solver (``settings.nlp``) on ``part``, with the solvers it would use
    (its fallback and budget included: each solve is a sample as a closed loop makes it): a
    cold solve at x0 (timed once when it takes more than AUTO_FATROP_BUDGET iterations, else as
    the best of WARMUP_REPEATS), then (if it converged) the warm-started ones. A cold solve that does not
    converge, or any non-finite iterate, is a failure (:attr:`Trial.failed`); a converged one in
    many iterations is only slow (:attr:`Trial.slow`), and its warm-started solves are measured."""
    pr = part.nlp.problem
    trial = Trial(settings.nlp, samples=max(1, int(round((pr.t_final_s or pr.horizon_s) / pr.dt_s))))
    part.use_settings(settings)
    x, p = pr.x0.copy(), pr.p_default
    cold, ms = _timed(lambda: part.solve_sample(x, 0.0, p))
    if cold.iterations <= AUTO_FATROP_BUDGET:  # a solve over the budget is long enough to time once
        ms = min(ms, _timed(lambda: part.solve_sample(x, 0.0, p), WARMUP_REPEATS - 1)[1])
    trial.iterations.append(cold.iterations)
    trial.times_ms.append(ms)
    trial.by_fallback += cold.solver not in ("", settings.nlp)
    if not np.isfinite(cold.primal).all():
        trial.failed = f"gave a non-finite iterate at x0 ({cold.return_status}, {cold.iterations} iterations)"
        return trial
    if cold.status != "ok":
        trial.failed = f"did not converge at x0 ({cold.return_status} after {cold.iterations} iterations)"
        return trial
    for res, ms in _warm_samples(part, cold, p, WARMUP_REPEATS):
        trial.iterations.append(res.iterations)
        trial.times_ms.append(ms)
        trial.by_fallback += res.solver not in ("", settings.nlp)
        if not np.isfinite(res.primal).all():
            trial.failed = (
                f"gave a non-finite warm-started solve ({res.return_status}) after converging at x0 "
                f"in {cold.iterations} iterations"
            )
            return trial
    return trial


def clearly_fatrop(fatrop: Trial) -> bool:
    """Fatrop's warm-up leaves Ipopt nothing to win: converged at x0 within AUTO_FATROP_BUDGET
    iterations, and every warm-started solve in one iteration (Ipopt needs at least one from a
    disturbed start, and costs as much or more per iteration). Ipopt's warm-up, and its two
    solvers, are then not built (fleets of robots)."""
    return not fatrop.failed and not fatrop.slow and all(i <= 1 for i in fatrop.iterations[1:])


def decide(fatrop: Trial, ipopt: Trial | None) -> tuple[str, str]:
    """The solver to use and why, from the two warm-ups (see the module docstring); ``ipopt``
    None: fatrop's alone was clear (:func:`clearly_fatrop`).

    A solver that failed never wins over one that converged, however slowly; when both failed,
    Ipopt (it has a wall-time limit, ``time_limit_s``, and a restoration phase for infeasible
    iterates; fatrop has neither). Between two converged ones, the measured costs decide."""
    if ipopt is None:
        return "fatrop", f"fatrop: every warm-started solve of its warm-up in one iteration ({fatrop.summary()})"
    if fatrop.failed and ipopt.failed:
        return (
            "ipopt",
            f"ipopt: both failed in the warm-up (fatrop {fatrop.failed}; Ipopt {ipopt.failed}); Ipopt "
            "has a wall-time limit and a restoration phase, fatrop neither",
        )
    if fatrop.failed:
        return "ipopt", f"ipopt: fatrop {fatrop.failed}; Ipopt {ipopt.outcome()}"
    if ipopt.failed:
        return "fatrop", f"fatrop: Ipopt {ipopt.failed}; fatrop {fatrop.outcome()}"
    per_iteration = fatrop.ms_per_iteration / ipopt.ms_per_iteration
    if per_iteration > IPOPT_MARGIN and sum(ipopt.iterations[1:]) <= sum(fatrop.iterations[1:]):
        return (
            "ipopt",
            f"ipopt: fatrop's iterations cost {per_iteration:.2f} of Ipopt's, and Ipopt's warm starts "
            f"take fewer (Ipopt {ipopt.summary()}; fatrop {fatrop.summary()})",
        )
    ratio = ipopt.estimate_ms / fatrop.estimate_ms
    if ratio < IPOPT_MARGIN:
        return (
            "ipopt",
            f"ipopt: a closed loop estimated at {ratio:.2f} of fatrop's (Ipopt {ipopt.summary()}; "
            f"fatrop {fatrop.summary()})",
        )
    return (
        "fatrop",
        f"fatrop: Ipopt's closed loop estimated at {ratio:.2f} of fatrop's (fatrop {fatrop.summary()}; "
        f"Ipopt {ipopt.summary()})",
    )
