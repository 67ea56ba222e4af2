"""The measured notes of docs/mintoc.md: each names checks that exist and keys its scenario publishes,
and the checks measure what the notes say (the quick ones here)."""

from __future__ import annotations

import string

import pytest

import formulations
from tools.mintoc_checks import CHECKS, f8_switch_residual, fuller_multimode_ties, three_tank_plant
from tools.mintoc_docs import reference_lines
from tools.mintoc_notes import NOTES


def fields(note: str) -> list[tuple[str, str]]:
    """The (check, key) pairs a note's format fields name."""
    names = [name for _, name, _, _ in string.Formatter().parse(note) if name]
    return [(n.split("[")[0], n.split("[")[1].rstrip("]")) for n in names]


@pytest.mark.parametrize("scenario", list(NOTES))
def test_notes_name_published_keys_and_known_checks(scenario):
    reference = formulations.build(scenario).metadata["reference"]
    assert set(NOTES[scenario]) <= set(reference)
    for note in NOTES[scenario].values():
        assert "**" in note  # every note gives its verdict in bold
        assert all(check in CHECKS for check, _ in fields(note))


def test_three_tank_published_cia_is_our_plan_on_one_rk4_step():
    measured = three_tank_plant()
    assert measured["rk4_x4"] == pytest.approx(8.789482, abs=1e-6)
    assert measured["rk4_x1"] == pytest.approx(8.789487, abs=1e-6)  # the published value
    lines = reference_lines(formulations.build("three_tank_multimode"), {"three_tank_plant": measured,
                            "relaxed_tolerance": {"three_tank_multimode_above": 4e-7,
                                                  "lotka_volterra_multimode_above": 2.5e-6}})  # fmt: skip
    assert any("`cia`: 8.789487 — **evaluation**" in line and "8.7894874" in line for line in lines)


def test_f8_switch_times_as_given_miss_the_origin_by_7e_8():
    assert 5e-8 < f8_switch_residual()["residual"] < 1e-7


def test_fuller_multimode_cia_has_tied_plans_of_different_cost():
    ties = fuller_multimode_ties()
    assert ties["plans"] >= 2
    assert ties["low"] <= ties["cost"] <= ties["high"]
    assert ties["high"] > 1.01 * ties["low"]
    assert ties["high"] < 4.22e-4  # the published value is none of them
