"""A plug-in package outside stlopt: a metric, an environment, an optimiser and a
parameterisation, one module each, registered only by entry points (the test writes
their dist-info). Nothing in stlopt names any of them."""
