"""Checks of plugins against the harness's rules: the solver conformance suite
(:mod:`benchmark.checks.conformance`, as pytest tests in :mod:`benchmark.checks.testing`) and
the problem check (:mod:`benchmark.checks.problem_check`).

Above :mod:`benchmark.run`, whose closed loop and metrics they use.
"""
