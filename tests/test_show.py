"""``miocp-bench show``: a scenario's options and structure, a solver's options, capabilities and
availability, as a user reads them before writing a suite."""

from __future__ import annotations

from miocp_bench.show import describe_scenario, describe_solver
from solvers.mpc import fast_mpc
from tests_helpers import assert_usage_error, run_cli


def test_show_a_scenario_lists_its_options_structure_and_constraints():
    text = describe_scenario("plugins_for_tests:small_problem[v_max_mps=0.5]")
    lines = text.splitlines()
    assert (
        lines[0] == "scenario plugins_for_tests:small_problem (problem family plugins_for_tests:small_problem, "
        "plugins_for_tests:small_problem)"
    )
    assert any(ln.split() == ["n_intervals", "int", "6"] for ln in lines)
    assert any(ln.split()[:3] == ["v_max_mps", "float", "1.0"] for ln in lines)
    assert "horizon: T = 0.6 s on N = 6 intervals (dt = 0.1 s)" in text
    assert any(ln.split() == ["x", "x0", "=", "0", "[-0.5,", "0.5]"] for ln in lines)  # the option applied
    assert "switch: up, down" in text
    bounds = next(ln for ln in lines if ln.strip().startswith("state bounds"))
    assert bounds.split() == ["state", "bounds", "bounds", "1", "state", "x_lb", "<=", "x", "<=", "x_ub"]
    assert "sur's defaults on it: one NLP for the whole problem" in text


def test_show_a_library_scenario_gives_modes_constraints_agents_and_references():
    text = describe_scenario("egerstedt")
    assert "x1_min" in text and "hard path" in text and "reference values: relaxed = 0.9959" in text
    assert "integrators: the NLP's rk4 x 4 per interval, the plant's rk4 x 10" in text
    paper = describe_scenario("nsb_static")
    assert "robot1: A (obstacle avoidance > motion), B (motion > obstacle avoidance)" in paper
    assert "separable: one NLP per agent" in paper and "soft path, slack weight 100.0" in paper
    assert "rule supervisor (logic): yes" in paper and "one NLP per agent (3), nlp = fatrop" in paper
    assert "warm_start = simulate: its warm-started solves took no more iterations" in paper


def test_show_a_solver_lists_typed_options_with_defaults_and_help():
    text = describe_solver("bnb")
    assert "capabilities: open_loop, closed_loop" in text and "available here: yes" in text
    row = next(ln for ln in text.splitlines() if ln.strip().startswith("max_nodes"))
    assert row.split()[:3] == ["max_nodes", "int", "2000"] and "NLP solves per branch-and-bound" in row
    sur = describe_solver("sur")
    assert any(ln.split()[:3] == ["nlp", "str", "auto"] for ln in sur.splitlines())


def test_show_an_unavailable_solver_says_why_and_what_to_install():
    text = describe_solver("plugins_for_tests:HintedUnavailableSolver")
    assert "available here: no: missing package (install: pip install imaginary-solver)" in text


def test_show_in_the_cli_and_its_errors():
    proc = run_cli("show", "fixed")
    assert proc.returncode == 0 and proc.stdout.startswith("solver fixed (solvers.backends.fixed:FixedSolver)")
    assert "the mode applied in every group, by name" in proc.stdout
    assert_usage_error(run_cli("show", "no_such_thing"), ["neither a solver nor a scenario", "unknown scenario"])
    assert_usage_error(run_cli("show", "egerstedt[n_intervals=x]"), ["n_intervals: 'x' is not a valid int"])


def test_show_says_which_mode_a_vanishing_constraint_belongs_to(monkeypatch):
    # the geared vehicle's drift is NaN below standstill, where fatrop never returns: sur's warm-up
    # is stopped at its limit (shortened here) and Ipopt named, the description still complete
    monkeypatch.setattr(fast_mpc, "WARMUP_LIMIT_S", 5.0)
    lines = describe_scenario("plugins_for_tests:geared_vehicle").splitlines()
    row = next(ln for ln in lines if ln.strip().startswith("gear1_top_speed"))
    assert row.split() == "gear1_top_speed hard path, mode gear1 1 row g(x, u, p, t) >= 0 while gear1 is on".split()
    assert "nlp = ipopt; ipopt: the warm-up gave no answer within 5 s (stopped)" in lines[-1]
    proc = run_cli("show", "vehicle_gears")
    assert proc.returncode == 0, proc.stderr
    row = next(ln for ln in proc.stdout.splitlines() if ln.strip().startswith("gear1_speed"))
    assert "hard path, mode gear1" in row and "while gear1 is on" in row
