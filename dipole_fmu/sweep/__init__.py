"""Sweeps: many co-simulations of one scenario over a grid or a sample of parameter and start
values, on Dask (:mod:`.points` the points, :mod:`.run` one point on a worker, :mod:`.execute`
the client that sends batches, writes their rows and resumes)."""
