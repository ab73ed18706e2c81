"""Tables of batch summaries: flattened to a data frame, written as parquet and CSV.

:data:`TIMING_KEYS` lists the summary entries measured on a clock, which
:func:`without_timing` drops to compare runs that must be reproducible.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

# Summary entries measured on the wall clock or the process clock: they vary from run to run.
# "reference" says where the chain shaper -> QP ran (in a worker process or the loop's; its
# CPU time): a property of the process, not of the run, whose results are the same bit for bit.
TIMING_KEYS = ("tick_us_median", "tick_us_p99", "qp_solve_us_median", "wall_time_s",
               "real_time_factor", "cpu_time_s", "real_time_factor_cpu", "reference")


def without_timing(summary: dict) -> dict:
    """The summary without the entries of :data:`TIMING_KEYS` (what must be reproducible)."""
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}


def summaries_frame(summaries: Sequence[dict]) -> pd.DataFrame:
    """One row per summary, nested entries flattened to ``"fault.kind"``, ``"plan.source"``...

    Parameters
    ----------
    summaries : sequence of dict
        As returned by :func:`scenarios.batch.run_batch`.

    Returns
    -------
    pandas.DataFrame
        ``batch_index`` first, then ``status`` and the other entries in the summaries' order.
    """
    frame = pd.json_normalize(list(summaries), sep=".")
    first = [c for c in ("batch_index", "status") if c in frame.columns]
    return frame[first + [c for c in frame.columns if c not in first]]


def write_batch_table(summaries: Sequence[dict], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``batch.parquet`` and ``batch.csv`` (see :func:`summaries_frame`) into ``out_dir``.

    Returns
    -------
    tuple of pathlib.Path
        The parquet and CSV files.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frame = summaries_frame(summaries)
    # Columns of mixed content (None where a run never started) are stored as text, not as a
    # type pyarrow would have to guess.
    mixed = [c for c in frame.columns if frame[c].dtype == object
             and frame[c].map(lambda v: isinstance(v, list | dict)).any()]
    frame[mixed] = frame[mixed].map(json.dumps)
    parquet, csv = out / "batch.parquet", out / "batch.csv"
    frame.to_parquet(parquet, index=False)
    frame.to_csv(csv, index=False)
    return parquet, csv
