"""NSB scenarios: the paper's three robots (:mod:`.paper`) and NSB beyond the paper (:mod:`.extended`,
built from :mod:`.field`, :mod:`.crossing` and :mod:`.formation`). The task core they compose
(:mod:`formulations.nsb`) and the finite-state logic baseline (:mod:`formulations.nsb_supervisor`)
are definitions any NSB problem uses."""

SCENARIOS = (
    "nsb_static",
    "nsb_dynamic",
    "nsb_encounter",
    "nsb_formation",
    "nsb_crossing_3",
    "nsb_crossing_10",
    "nsb_crossing_30",
    "nsb_crossing_h3_3",
    "nsb_crossing_h3_10",
)
"""The NSB scenarios of the library: the paper's three, then those beyond it (the crossing templates
at the instances they list)."""
