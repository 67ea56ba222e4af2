"""NSB scenarios: the paper's three robots (:mod:`.paper`) and NSB beyond the paper (:mod:`.extended`,
built from :mod:`.field`, :mod:`.crossing` and :mod:`.formation`). The task core they compose
(:mod:`formulations.nsb`) and the finite-state logic baseline (:mod:`formulations.nsb_supervisor`)
are definitions any NSB problem uses."""
