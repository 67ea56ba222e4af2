"""Per published mintOC value, where our value differs from it: in the plan or in its evaluation.

:data:`NOTES` maps a scenario and a key of its ``metadata["reference"]`` to a note that
:mod:`tools.mintoc_docs` writes after that value. A note starts with its verdict: **plan** (other
modes: another grid, relaxed solution or tied CIA plan), **evaluation** (the same modes, integrated
by another plant or solved to another tolerance), **ours** (a value we measured, no published one) or
**not comparable**. Numbers in braces are measured when the document is generated, by the checks of
:data:`tools.mintoc_checks.CHECKS` they name (``{check[key]}``); each note says how to re-run its check.
"""

from __future__ import annotations

CHECK = "`python -m tools.mintoc_checks {}`"
"""How a note cites the command that re-measures its numbers."""

_TOLERANCE = (
    "at Ipopt's default tol our relaxed values stop {relaxed_tolerance[three_tank_multimode_above]:.1e} "
    "(three tank) to {relaxed_tolerance[lotka_volterra_multimode_above]:.1e} (Lotka-Volterra multimode) above "
    "the optimum at tol = 1e-12, so the 7th and 8th digits of an 8-digit comparison are the tolerance's "
    f"(**evaluation**; {CHECK.format('relaxed_tolerance')})"
)


def cia_ties(check: str) -> str:
    """The note on tied CIA plans, with the numbers of the check ``check`` (a ``tied_cia_plans`` result)."""
    return (
        f"**ties** (plan): {{{check}[plans]}} CIA plans of the same eta {{{check}[eta]:.6g}} (found by ruling the "
        f"returned plan's mode out of one interval at a time) cost {{{check}[low]:.7g}} to {{{check}[high]:.7g}} on "
        f"the plant; ours, the first the search meets (rule: section *Ties in CIA*), costs {{{check}[cost]:.7g}}; "
        + CHECK.format(check)
    )


NOTES: dict[str, dict[str, str]] = {
    "lotka_volterra": {
        "relaxed": "**evaluation**: our NLP integrates with explicit Euler (120 steps per interval, EULER_SUBSTEPS); "
        "on the same grid an accurate RK4 NLP gives 1.344408 (`miocp-bench solve --scenario "
        "'lotka_volterra[integrator=rk4,substeps=4]' --solver 'sur[nlp=ipopt]' --json`, its relaxed_cost); the "
        "published value lies between the two",
        "sur": "**evaluation**: SUR's plan (14 switches, as published) costs {lotka_volterra_plant[sur_euler]:.7g} on "
        "our Euler plant and {lotka_volterra_plant[sur_exact]:.7g} on the exact ODE (RK4, 120 steps per interval), "
        "0.01 % from the published value (the Euler plant is {lotka_volterra_plant[sur_pct]:.2f} % above it); "
        + CHECK.format("lotka_volterra_plant"),
        "sur_switches": "**plan**: the same switch count",
        "cia_2_switches": "**evaluation**: CIA's plan costs {lotka_volterra_plant[cia_2_euler]:.7g} on the Euler "
        "plant, {lotka_volterra_plant[cia_2_exact]:.7g} on the exact ODE (the Euler plant "
        "{lotka_volterra_plant[cia_2_pct]:.2f} % above it); " + CHECK.format("lotka_volterra_plant"),
        "relaxed_continuous": "**plan**: continuous time, not a value of the N = 100 grid",
    },
    "lotka_volterra_multimode": {
        "relaxed": "**plan** (grid): ours is converged in the integrator (RK4 with 4 steps per interval gives the "
        "same 1.828728 at tol = 1e-12) and 2.5e-5 below; mintOC's integrator on its n_t = 12000 steps is not stated; "
        + _TOLERANCE,
        "cia": "**plan**: as the relaxed value, 3e-5 below",
    },
    "egerstedt": {"relaxed": "**plan** (grid): ours 3e-4 below on N = 40; mintOC's n_t = 6000 grid is finer"},
    "double_tank": {"minlp_gekko_apopt": "**not comparable**: a local MINLP solution on another discretisation"},
    "fuller": {
        "relaxed": "**plan** (grid): ours 0.05 % below on N = 100, and it falls further with N (section *chattering*); "
        "mintOC's grid is not stated"
    },
    "fuller_soft": {
        "relaxed": "**plan** (grid): mintOC's n_u = 150 with Radau collocation; ours is 1.44833e-05 on N = 150 "
        "(0.4 % below)",
        "cia": "**plan**: CIA of another relaxed solution (n_u = 150)",
    },
    "f8_aircraft": {
        "time_optimal_s": "**the same** T; the switch times F8_SWITCH_TIMES_S, given to 8 decimals, reach x(T) = 0 "
        "at this T to "
        "||x(T)|| = {f8_switch_residual[residual]:.1e} (SciPy DOP853, rtol 1e-12; 2e-15 before rounding them); "
        + CHECK.format("f8_switch_residual"),
        "integer_optimum_continuous_time": "**plan**: on the grid no binary plan switches at those times; the row "
        "*three-switch control* is the best we know",
    },
    "three_tank_multimode": {
        "relaxed": "**the same** to 7 digits; " + _TOLERANCE,
        "cia": "**evaluation**: our CIA plan costs {three_tank_plant[rk4_x4]:.7f} on the plant (RK4, 4 steps per "
        "interval) and {three_tank_plant[rk4_x1]:.7f} with one RK4 step per interval, the published code's; "
        + CHECK.format("three_tank_plant"),
    },
    "double_tank_multimode": {
        "published_relaxed": "**not comparable**: not a value of the page's equations (see its builder)",
        "published_cia": "**not comparable**: as `published_relaxed`",
    },
    "van_der_pol_binary": {
        "relaxed": "**evaluation**: the integrator over mintOC's n_t = 6000 is not stated; ours (RK4, converged) "
        "is 0.35 % below, explicit Euler with 100 steps per interval gives 1.300791",
        "cia": "**evaluation** and **plan**: as the relaxed value (the CIA plan rounds another relaxed solution)",
    },
    "fuller_multimode": {
        "relaxed": "**plan** (grid): ours 0.8 % below (N = 60, RK4 exact on these dynamics, tol = 1e-12); "
        "mintOC's n_t = 6000 grid is not ours",
        "cia": cia_ties("fuller_multimode_ties")
        + "; the published value is outside that range: CIA of another relaxed solution (the **plan**)",
    },
    "lotka_volterra_dwell": {
        "relaxed": "**evaluation**: mintOC's value of `lotka_volterra` (dwell times do not bind a relaxation), "
        "as there",
        "cia_dwell_0.6": "**ours**, from the Euler plant ({lotka_volterra_plant[dwell_pct]:.2f} % above the exact "
        "ODE, {lotka_volterra_plant[dwell_exact]:.7g}). " + cia_ties("lotka_volterra_dwell_ties"),
        "cia_unconstrained": "**ours**, from the Euler plant (SUR's plan, see `lotka_volterra`)",
    },
}
"""Per scenario and reference key, the note on the difference (format fields: the checks' results)."""
