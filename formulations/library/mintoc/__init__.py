"""Classic MIOCP benchmarks of the mintOC library (https://mintoc.de), each on the one Problem type.

One module per problem kind, one builder per scenario (``formulations.build(name)``), with equations,
sources and reference values in its docstring and in ``Problem.metadata["reference"]``:
:mod:`.lotka_volterra`, :mod:`.egerstedt`, :mod:`.tanks`, :mod:`.fuller`, :mod:`.f8_aircraft`,
:mod:`.van_der_pol`, :mod:`.quadrotor` and the time-optimal :mod:`.time_optimal`.

All use outer convexification (drift f0 plus one vector field per mode, modes in one SOS1 group),
so every backend compiles them unchanged. ``max_switches`` is the switch limit of the ``cia``
solver (None: unconstrained CIA, as mintOC's CIA values).
"""

SCENARIOS = (
    "lotka_volterra",
    "lotka_volterra_multimode",
    "egerstedt",
    "double_tank",
    "fuller",
    "fuller_soft",
    "f8_aircraft",
    "three_tank_multimode",
    "double_tank_multimode",
    "van_der_pol_binary",
    "fuller_multimode",
    "lotka_volterra_dwell",
    "double_integrator_min_time",
    "f8_aircraft_min_time",
    "quadrotor",
)
"""The mintOC scenarios of the library, in the order ``docs/mintoc.md`` shows them (the first seven
are the original set, the others came later)."""
