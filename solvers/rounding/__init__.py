"""Rounding: from a relaxed mode plan to a binary one.

:mod:`.sum_up` is Sum-Up Rounding (SUR), a greedy rule with a proven error bound;
:mod:`.cia` is the combinatorial integral approximation (CIA), its optimisation-based
counterpart with switch limits and dwell times (a package: its front door :mod:`.cia`, private
modules behind it for the problem type, the rounding search (a branch-and-bound over roundings) with
its incumbents, and the MILP).  Both work on arrays of relaxed and binary controls, not on a Problem.
SUR's names are importable from here (``from solvers.rounding import
sur``); CIA's from :mod:`solvers.cia` or :mod:`solvers.rounding.cia`.
"""

from .sum_up import is_sos1, rounding_error, sur, sur_adversarial_instance, sur_error_bound

__all__ = ["is_sos1", "rounding_error", "sur", "sur_adversarial_instance", "sur_error_bound"]
