"""Lotka-Volterra fishing against the published values (Sager, Tetschke, Zeile 2022; mintOC).

Published, explicit Euler, N = 100: relaxed 1.34488, SUR 1.35480 with 14 switches, CIA with at most
2 switches 1.54744; continuous-time relaxed optimum 1.34408. Tolerance 3e-3. The rounded plans are
also re-simulated by a plain numpy RK4, independent of CasADi, as a second way to get their cost.
"""

from __future__ import annotations

import numpy as np
import pytest

import formulations
from benchmark.run.runner import Case, run_case
from formulations.library.mintoc.lotka_volterra import LOTKA_VOLTERRA_REFERENCE as REF

pytestmark = pytest.mark.slow


def numpy_cost(plan_fishing: np.ndarray, horizon_s: float = 12.0, steps_per_interval: int = 200) -> float:
    """Cost of a fishing plan (one 0/1 per interval) by RK4 in numpy, the cost as a quadrature state."""

    def rhs(z, w):
        x0, x1 = z[0], z[1]
        return np.array([x0 - x0 * x1 - 0.4 * x0 * w, -x1 + x0 * x1 - 0.2 * x1 * w, (x0 - 1) ** 2 + (x1 - 1) ** 2])

    z = np.array([0.5, 0.7, 0.0])
    h = horizon_s / len(plan_fishing) / steps_per_interval
    for w in plan_fishing:
        for _ in range(steps_per_interval):
            k1 = rhs(z, w)
            k2 = rhs(z + h / 2 * k1, w)
            k3 = rhs(z + h / 2 * k2, w)
            k4 = rhs(z + h * k3, w)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return float(z[2])


@pytest.fixture(scope="module")
def rows():
    problem = formulations.build("lotka_volterra")
    out = {}
    for solver in ("sur", "cia"):
        row, frame = run_case(Case("lotka_volterra", solver, {}, "open_loop"), problem)
        assert row["status"] == "ok", row["error"]
        out[solver] = (row, frame["w_fishing_fishing"].to_numpy()[:-1])
    return out


def test_relaxed_value(rows):
    row, _ = rows["sur"]
    assert row["relaxed_cost"] == pytest.approx(REF["relaxed"], abs=3e-3)
    assert row["relaxed_cost"] >= REF["relaxed_continuous"] - 3e-3


def test_sum_up_rounding_value_and_switches(rows):
    row, plan = rows["sur"]
    assert row["cost"] == pytest.approx(REF["sur"], abs=3e-3)
    assert row["switches"] == REF["sur_switches"]
    assert numpy_cost(plan) == pytest.approx(REF["sur"], abs=3e-3)


def test_cia_with_two_switches(rows):
    row, plan = rows["cia"]
    assert row["switches"] <= 2
    assert row["cost"] == pytest.approx(REF["cia_2_switches"], abs=3e-3)
    assert numpy_cost(plan) == pytest.approx(REF["cia_2_switches"], abs=3e-3)
    # switch-constrained rounding costs more than SUR, which costs more than the relaxation
    assert rows["sur"][0]["relaxed_cost"] < rows["sur"][0]["cost"] < row["cost"]
    assert row["eta"] >= rows["sur"][0]["eta"]
