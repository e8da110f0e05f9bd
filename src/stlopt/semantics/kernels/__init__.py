"""Accelerated routes of the metrics, apart from their mathematics.

Each metric module states its operators; the kernels here compute some of them
faster where their preconditions hold (and the metric falls back to its exact route
elsewhere): `compiled` holds the numba scans (avg's running-extremum sums, the
unbounded strict until of space and time), `soft_windows` LSE's and smooth's
running-sum windows. Each is checked against the plain definitions
(`stlopt.semantics.reference`, through the naive reference evaluator) by the tests.
"""
