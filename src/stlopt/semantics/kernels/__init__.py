"""Accelerated routes of the metrics, apart from their mathematics.

Each metric module states its operators once; the kernels here compute some of them
faster where their preconditions hold (and the metric falls back to its exact route
elsewhere), because the generic O(T) window scheme of `windows.py` does not reach
them or is slower: `compiled` holds the numba scans (avg's running-extremum sums, the
unbounded strict until of space and time, smooth's Boltzmann-mean windows),
`soft_windows` LSE's running-sum windows, `new_windows` NEW's n-ary, window and until
routes. Each is checked against the plain definitions
(`stlopt.semantics.reference`, through the naive reference evaluator) by the tests.
"""
