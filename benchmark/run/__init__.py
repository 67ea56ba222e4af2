"""Running cases: the closed loop and the open-loop solve, the metrics of a trajectory, one case
as a results row, and the executors (fork server, fresh workers, Dask) that run many into a store.

Above :mod:`benchmark.store`, which it writes into; it knows nothing of suites or plans.
"""
