"""SUR of all SOS1 groups at once gives, to the bit, one sur() and rounding_error() per group."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from solvers.rounding.sum_up import rounding_error, sur, sur_groups


def per_group(w_rel: np.ndarray, sizes: list[int], dt: float) -> tuple[np.ndarray, float]:
    """The reference: each group clipped, normalised, rounded and measured on its own."""
    w, eta, lo = np.zeros_like(w_rel), 0.0, 0
    for size in sizes:
        sl = slice(lo, lo + size)
        rel = np.clip(w_rel[:, sl], 0.0, 1.0)
        rel = rel / rel.sum(axis=1, keepdims=True)
        w[:, sl] = sur(rel.T, dt).T
        eta = max(eta, rounding_error(rel.T, w[:, sl].T, dt))
        lo += size
    return w, eta


@st.composite
def plans(draw):
    wide = draw(st.booleans())  # groups of 8 or more modes take the NumPy path, narrower ones the compiled loop
    sizes = draw(st.lists(st.integers(1, 12 if wide else 7), min_size=1, max_size=4 if wide else 6))
    n = draw(st.integers(1, 30))
    grid = draw(st.sampled_from([None, 0.25, 0.5]))  # coarse values make exact ties
    values = st.floats(-0.2, 1.2) if grid is None else st.sampled_from([0.0, grid, 2 * grid, 1.0])
    w = np.array(draw(st.lists(values, min_size=n * sum(sizes), max_size=n * sum(sizes)))).reshape(n, sum(sizes))
    lo = 0
    for size in sizes:  # no group may be all zeros on an interval (SUR needs a simplex point)
        w[:, lo] = np.where(np.clip(w[:, lo : lo + size], 0, 1).sum(axis=1) > 0, w[:, lo], 1.0)
        lo += size
    return w, sizes, draw(st.sampled_from([0.05, 0.1, 1.0 / 3.0]))


@settings(max_examples=300, deadline=None)
@given(plans())
def test_all_groups_at_once_equal_one_group_at_a_time(plan):
    w_rel, sizes, dt = plan
    starts = np.cumsum([0, *sizes[:-1]])
    w, eta = sur_groups(w_rel, starts, dt)
    w_ref, eta_ref = per_group(w_rel, sizes, dt)
    np.testing.assert_array_equal(w, w_ref)
    assert eta == eta_ref


def test_non_finite_plans_are_refused():
    with pytest.raises(ValueError, match="finite"):
        sur_groups(np.array([[np.nan, 1.0]]), np.array([0]), 0.1)
    for dt in (np.nan, 0.0, -0.1, np.inf):  # a bad interval length is refused, not hidden in eta
        with pytest.raises(ValueError, match="dt"):
            sur_groups(np.array([[0.5, 0.5]]), np.array([0]), dt)


def test_a_group_without_weight_on_an_interval_is_refused_like_sur_refuses_it():
    w_rel = np.array([[0.5, 0.5, 0.0, 0.0], [1.0, 0.0, 0.0, -0.1]])  # group 2 has no weight on interval 2
    with pytest.raises(ValueError, match="no positive weight"):
        sur_groups(w_rel, np.array([0, 2]), 0.1)
    with pytest.raises(ValueError):
        sur(np.clip(w_rel[:, 2:], 0, 1).T, 0.1)
