"""Batch rollouts: many plans executed in parallel, locally (joblib) or on a Ray cluster.

- :mod:`scenarios.batch.runner`: :func:`run_batch` (summaries in input order for any backend
  and number of jobs), :func:`spawned_seed`, :func:`check_jobs`;
- :mod:`scenarios.batch.worker`: :func:`~scenarios.batch.worker.run_item`, what each worker
  executes (a raising execution becomes a ``"crashed"`` summary);
- :mod:`scenarios.batch.backends`: joblib's process pool and Ray;
- :mod:`scenarios.batch.tables`: the summaries as a data frame, ``batch.parquet`` and
  ``batch.csv``.
"""

from scenarios.batch.runner import BACKENDS, check_jobs, run_batch, spawned_seed
from scenarios.batch.tables import (
    TIMING_KEYS,
    summaries_frame,
    without_timing,
    write_batch_table,
)
from scenarios.batch.worker import CRASHED

__all__ = ["BACKENDS", "CRASHED", "TIMING_KEYS", "check_jobs", "run_batch", "spawned_seed",
           "summaries_frame", "without_timing", "write_batch_table"]
