"""The built-in problem library: the scenarios miocp-bench registers (``miocp_bench.problems``).

- :mod:`.mintoc`: classic MIOCP benchmarks of the mintOC library, one module per problem kind;
- :mod:`.nsb`: the paper's NSB task supervisor (:mod:`.nsb.paper`) and NSB beyond the paper
  (:mod:`.nsb.extended`: many robots crossing a field, a formation);
- :mod:`.switched_lq`, :mod:`.random_switched`: seeded families (certified optima; problems nobody tuned);
- :mod:`.vehicle`: a car with a gearbox, the kind of problem a new user writes.

Each builds on the definitions one level up (:class:`formulations.Problem`, the registry's
:func:`formulations.builder`), as a package of your own would.
"""
