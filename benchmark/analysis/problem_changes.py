"""Runs of one instance that solved different problems: what ``compare`` checks before it compares runs.

Every results row carries the fingerprint of the problem it solved (``problem_fingerprint``,
:mod:`formulations.fingerprint`: ``<structure>-<numbers>``). Two runs matched on instance and
configuration whose fingerprints are both present and differ did not solve one problem under
one name (the scenario's definition or its numbers changed between them), so what differs in
their results is not the solver's doing: the regression check leaves such runs out unless asked
to compare them anyway, and so does a paired test. A row without a fingerprint (a folder written
before the column existed, or a problem that failed to build) cannot be checked and is compared
as before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from formulations.fingerprint import split_fingerprint

from ..tables import scenario_labels
from .statistics import with_keys

__all__ = [
    "COLUMN",
    "ProblemChange",
    "changed_runs",
    "difference",
    "change_lines",
    "fingerprints",
    "has_fingerprints",
    "mixed_lines",
    "unpaired",
    "without",
]

COLUMN = "problem_fingerprint"


@dataclass(frozen=True)
class ProblemChange:
    """A run of ``config`` on ``instance`` (of ``scenario``, its label) whose problem was ``before``
    in one folder and ``after`` in the other (fingerprints)."""

    instance: str
    config: str
    scenario: str
    before: str
    after: str


def fingerprints(rows: pd.DataFrame) -> pd.Series:
    """The rows' fingerprints as text, ``""`` where a row has none (every row of an older folder)."""
    if COLUMN not in rows.columns:
        return pd.Series([""] * len(rows), index=rows.index, dtype=object)
    return rows[COLUMN].map(lambda v: v if isinstance(v, str) else "").astype(object)


def has_fingerprints(rows: pd.DataFrame) -> bool:
    """Whether any row carries a fingerprint."""
    return bool(fingerprints(rows).ne("").any())


def difference(before: str, after: str) -> str:
    """What differs between two fingerprints: ``structure same, numbers differ`` and the like."""
    (s0, n0), (s1, n1) = split_fingerprint(before), split_fingerprint(after)
    if s0 == s1:
        return "structure same, numbers differ" if n0 != n1 else "same problem"
    return "structure differs, numbers same" if n0 == n1 else "structure and numbers differ"


def _summary(pairs: Sequence[tuple[str, str]]) -> str:
    """One :func:`difference` for several pairs of fingerprints: a part differs if it does in any pair."""
    structure = any(split_fingerprint(a)[0] != split_fingerprint(b)[0] for a, b in pairs)
    numbers = any(split_fingerprint(a)[1] != split_fingerprint(b)[1] for a, b in pairs)
    if structure and numbers:
        return "structure and numbers differ"
    return "structure differs, numbers same" if structure else "structure same, numbers differ"


def _keyed(rows: pd.DataFrame) -> pd.DataFrame:
    keyed = with_keys(rows)
    keyed["_scenario"] = scenario_labels(rows) if len(rows) else rows["scenario"].astype(str)
    keyed["_fingerprint"] = fingerprints(rows).to_numpy()
    return keyed


def changed_runs(before: pd.DataFrame, after: pd.DataFrame) -> list[ProblemChange]:
    """The runs in both sets (matched on instance and configuration) whose fingerprints are both
    present and differ, sorted by instance and configuration."""
    old = _keyed(before).drop_duplicates(["instance", "config"]).set_index(["instance", "config"])
    new = _keyed(after).drop_duplicates(["instance", "config"]).set_index(["instance", "config"])
    out = []
    for key in sorted(set(old.index) & set(new.index)):
        a, b = str(old.at[key, "_fingerprint"]), str(new.at[key, "_fingerprint"])
        if a and b and a != b:
            out.append(ProblemChange(key[0], key[1], str(new.at[key, "_scenario"]), a, b))
    return out


def change_lines(changes: Sequence[ProblemChange], after: pd.DataFrame, label: str, first: str) -> list[str]:
    """One line per scenario with changed runs: ``problem changed: nsb_static ran a different
    problem in B than in A (structure same, numbers differ)``, with how many of the scenario's
    instances in ``after`` changed when not all did."""
    keyed = _keyed(after)
    lines = []
    for scenario in sorted({c.scenario for c in changes}):
        mine = [c for c in changes if c.scenario == scenario]
        changed = len({c.instance for c in mine})
        total = int(keyed.loc[keyed["_scenario"] == scenario, "instance"].nunique())
        count = f"; {changed} of {total} instances" if changed < total else ""
        how = _summary([(c.before, c.after) for c in mine])
        lines.append(f"problem changed: {scenario} ran a different problem in {label} than in {first} ({how}{count})")
    return lines


def mixed_lines(rows: pd.DataFrame, label: str) -> list[str]:
    """One line per scenario of one folder whose runs of one instance solved different problems
    (e.g. a folder resumed after the scenario changed): its configurations were not compared on
    one problem."""
    keyed = _keyed(rows)
    keyed = keyed[keyed["_fingerprint"] != ""]
    lines = []
    for scenario, runs in keyed.groupby("_scenario", sort=True):
        kinds = runs.groupby("instance")["_fingerprint"].unique()
        mixed = [list(k) for k in kinds if len(k) > 1]
        if mixed:
            how = _summary([(k[0], other) for k in mixed for other in k[1:]])
            lines.append(
                f"problem changed: {scenario} ran different problems within {label} "
                f"(runs of {len(mixed)} instance{'s' if len(mixed) > 1 else ''}: {how})"
            )
    return lines


def without(rows: pd.DataFrame, changes: Sequence[ProblemChange]) -> pd.DataFrame:
    """The rows but the runs of ``changes`` (matched on instance and configuration)."""
    if not changes:
        return rows
    keyed = with_keys(rows)
    gone = {(c.instance, c.config) for c in changes}
    keep = np.array([(i, c) not in gone for i, c in zip(keyed["instance"], keyed["config"])], dtype=bool)
    return rows[keep]


def unpaired(rows: pd.DataFrame, config_a: str, config_b: str) -> set[str]:
    """The instances where runs of ``config_a`` and ``config_b`` (labels as :func:`with_keys` makes
    them) both have a fingerprint and the fingerprints differ: a paired test would pair two problems."""
    keyed = _keyed(rows)
    keyed = keyed[keyed["config"].isin([config_a, config_b]) & (keyed["_fingerprint"] != "")]
    kinds = keyed.groupby("instance")["_fingerprint"].nunique()
    return set(kinds.index[kinds > 1])
