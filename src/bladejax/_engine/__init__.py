"""The engine: one case's solve, and the batch engine that runs a flat list of cases in chunks of
one compiled program, on local cores or Dask, with checkpoints.
"""
