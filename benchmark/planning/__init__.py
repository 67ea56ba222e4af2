"""What to run: suites (the built-in ``benchmark/suites/*.toml`` and users' files) and the run
plan of one invocation, its cases bound to a results folder.

Above :mod:`benchmark.run`, whose cases a plan holds.
"""
