"""A finished run folder read back: its summary, its log as a :class:`~executor.runlog.RunLog`.

:func:`read_run` is the one entry point of the commands that look at runs after the fact
(``compare``, ``view``). It refuses, with a :class:`RunReadError` naming the folder, what is not
a complete run: a missing folder, one without ``summary.json`` or ``log.parquet``, a run still
being written or killed (``DIR.incomplete``, a manifest or log marked incomplete).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from executor.errors import ExecutorError
from executor.runfolder import STAGING_SUFFIX, read_manifest
from executor.runlog import FIELDS, LOG_FILE, PHASES, QP_STATUSES, RunLog

SUMMARY_FILE = "summary.json"
_CODES = {"phase": PHASES, "qp_status": QP_STATUSES}


class RunReadError(ExecutorError, ValueError):
    """A folder is not a complete run folder (bad input: exit status 2)."""


@dataclass(frozen=True)
class RunRecord:
    """One complete run read from its folder.

    Attributes
    ----------
    folder : pathlib.Path
    name : str
        The folder's name (how tables and legends call the run).
    summary : dict
        ``summary.json``.
    log : RunLog
        Every logged field, in the units of :data:`executor.runlog.FIELDS`.
    """

    folder: Path
    name: str
    summary: dict
    log: RunLog


def read_run(folder: str | Path) -> RunRecord:
    """Read the complete run in ``folder``.

    Raises
    ------
    RunReadError
        If ``folder`` is not a complete run folder (see the module docstring).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RunReadError(f"{folder}: no such run folder")
    if folder.name.endswith(STAGING_SUFFIX):
        raise RunReadError(f"{folder}: an incomplete run (still being written, or killed)")
    manifest = read_manifest(folder)
    summary_path, log_path = folder / SUMMARY_FILE, folder / LOG_FILE
    if manifest is None and not summary_path.is_file():
        raise RunReadError(f"{folder}: not a run folder (no {SUMMARY_FILE}, no manifest)")
    if manifest is not None and not manifest.get("complete", False):
        raise RunReadError(f"{folder}: an incomplete run (its manifest says so)")
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError) as exc:
        raise RunReadError(f"{folder}: no readable {SUMMARY_FILE} ({exc})") from exc
    if not isinstance(summary, dict) or not summary.get("complete", False):
        raise RunReadError(f"{folder}: {SUMMARY_FILE} is not that of a complete run")
    return RunRecord(folder, folder.resolve().name, summary, _read_log(log_path, folder))


def _read_log(path: Path, folder: Path) -> RunLog:
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:  # missing, truncated or not Parquet
        raise RunReadError(f"{folder}: no readable {LOG_FILE} ({exc})") from exc
    meta = table.schema.metadata or {}
    if json.loads(meta.get(b"complete", b"false")) is not True:
        raise RunReadError(f"{folder}: {LOG_FILE} is marked incomplete")
    if table.num_rows == 0:
        raise RunReadError(f"{folder}: {LOG_FILE} has no ticks")
    arrays = {}
    try:
        for f in FIELDS:
            if f.name in _CODES:
                labels = table.column(f.name).to_pylist()
                arrays[f.name] = np.array([_CODES[f.name].index(v) for v in labels], np.int8)
                continue
            cols = [table.column(c).to_numpy() for c in f.columns()]
            arrays[f.name] = (cols[0] if f.width == 0 else np.column_stack(cols)).astype(f.dtype)
    except KeyError as exc:
        raise RunReadError(f"{folder}: {LOG_FILE} lacks the column {exc}") from exc
    return RunLog(arrays)


__all__ = ["SUMMARY_FILE", "RunReadError", "RunRecord", "read_run"]
