"""Seeded families of CIA instances that are hard for a depth-first branch-and-bound, for tests and benchmarks.

The relaxed controls look like what a relaxed NLP returns: smooth fractional columns on the simplex
(a softmax of a few random low-frequency waves per mode, sharpened in places so that some stretches are
nearly integral).  Each family fixes the number of modes, intervals and which constraints are set;
:func:`family_instance` draws one instance from a named family and a seed, on a uniform grid over a
10 s horizon.

* ``switch_limits``: per-mode switch limits (two to four per mode), M = 5..6, N = 50..400;
* ``total_max_up``: total maximum up times a little above each mode's relaxed share, M = 6, N = 50;
* ``infeasible``: all nine constraint types, M = 4, N = 100, with maximum up times that cannot cover
  the horizon within the total switch budget (so no plan exists, and a proof has to say so);
* ``combined``: all constraint types set loosely enough that plans exist, M = 6, N = 400.
"""

from __future__ import annotations

import numpy as np

from ._problem import BinApprox

HORIZON_S = 10.0
FAMILIES: dict[str, tuple[int, int]] = {  # name: (modes M, intervals N)
    "switch_limits_m5_n200": (5, 200),
    "switch_limits_m6_n50": (6, 50),
    "switch_limits_m6_n400": (6, 400),
    "total_max_up_m6_n50": (6, 50),
    "infeasible_m4_n100": (4, 100),
    "combined_m6_n400": (6, 400),
}


def relaxed_control(rng: np.random.Generator, m: int, n: int) -> np.ndarray:
    """(M, N) columns on the simplex: a softmax of smooth random waves, sharper where the waves are large."""
    t = np.linspace(0.0, 1.0, n)
    logits = np.zeros((m, n))
    for i in range(m):
        for _ in range(3):
            freq, phase, amp = rng.uniform(0.5, 4.0), rng.uniform(0.0, 2.0 * np.pi), rng.uniform(0.5, 2.0)
            logits[i] += amp * np.sin(2.0 * np.pi * freq * t + phase)
    sharp = 1.0 + 2.0 * (0.5 + 0.5 * np.sin(2.0 * np.pi * rng.uniform(0.5, 2.0) * t + rng.uniform(0, 6.3)))
    z = np.exp(sharp * (logits - logits.max(axis=0)))
    return z / z.sum(axis=0)


def _kind(name: str) -> str:
    return name.rsplit("_m", 1)[0]


def family_instance(name: str, seed: int) -> BinApprox:
    """Instance ``seed`` of the family ``name`` (a key of :data:`FAMILIES`)."""
    if name not in FAMILIES:
        raise ValueError(f"unknown CIA family {name!r}; known: {', '.join(FAMILIES)}")
    m, n = FAMILIES[name]
    rng = np.random.default_rng([seed, sum(map(ord, name))])
    w_rel = relaxed_control(rng, m, n)
    dt = HORIZON_S / n
    p = BinApprox(w_rel, dt)
    share_s = w_rel.sum(axis=1) * dt
    kind = _kind(name)
    if kind == "switch_limits":
        p.set_max_switches([int(v) for v in rng.integers(2, 5, size=m)])
    elif kind == "total_max_up":
        p.set_total_max_up_time((share_s * rng.uniform(1.0, 1.15, size=m) + dt).tolist())
    elif kind == "infeasible":
        _infeasible(p, rng, m, n, dt)
    else:
        _combined(p, rng, m, n, dt, share_s)
    return p


def _infeasible(p: BinApprox, rng: np.random.Generator, m: int, n: int, dt: float) -> None:
    """All nine constraint types; at most R + 1 runs of at most U each cannot cover the horizon."""
    max_up_s = float(rng.uniform(1.5, 2.5))
    total = int(np.ceil(HORIZON_S / max_up_s)) - 2  # (total + 1) * max_up_s < horizon
    forbid = np.zeros((m, n), dtype=bool)
    forbid[int(rng.integers(m)), rng.integers(0, n, size=n // 10)] = True
    allowed = rng.uniform(size=(m, m)) < 0.8
    p.set_max_switches([int(v) for v in rng.integers(total, total + 3, size=m)]).set_max_total_switches(total)
    p.set_min_up_time(2 * dt).set_min_down_time(2 * dt).set_max_up_time(max_up_s)
    p.set_total_max_up_time(HORIZON_S).set_allowed_transitions(allowed).set_forbidden_modes(forbid)
    p.set_previous_mode(int(rng.integers(m)))


def _combined(p: BinApprox, rng: np.random.Generator, m: int, n: int, dt: float, share_s: np.ndarray) -> None:
    """All constraint types set so that plans exist (every change allowed from and into mode 0)."""
    forbid = np.zeros((m, n), dtype=bool)
    for i in range(1, m):
        start = int(rng.integers(0, n - n // 20))
        forbid[i, start : start + n // 20] = True
    allowed = rng.uniform(size=(m, m)) < 0.7
    allowed[0, :] = allowed[:, 0] = True
    p.set_max_switches([int(v) for v in rng.integers(4, 9, size=m)]).set_max_total_switches(int(rng.integers(12, 20)))
    p.set_min_up_time((rng.uniform(1, 4, size=m) * dt).tolist()).set_min_down_time(
        (rng.uniform(1, 3, size=m) * dt).tolist()
    )
    p.set_max_up_time(np.r_[np.inf, rng.uniform(2.0, 4.0, size=m - 1)].tolist())
    p.set_total_max_up_time(np.r_[np.inf, share_s[1:] * 1.3 + 5 * dt].tolist()).set_allowed_transitions(allowed)
    p.set_forbidden_modes(forbid).set_previous_mode(0)
