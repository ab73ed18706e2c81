"""Run records: preallocated per-tick arrays and the run folder on disk.

A run folder holds ``log.parquet`` (one row per control tick, units in the schema metadata),
``summary.json``, ``plan.csv`` (the plan as given) and PNG plots. Every file is written to a
temporary name and moved into place with :func:`os.replace`, so a reader never sees half a file;
``summary.json`` is written first with ``"status": "incomplete"`` and replaced at the end, so a
run that crashed or was killed is recognisable as such.
"""

from __future__ import annotations

import json
import os
import struct
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from executor.plan import Plan

PHASES = ("settle", "track", "finish", "stop")
QP_STATUSES = ("ok", "qp_infeasible", "qp_error", "not_run")
# The integer codes recorded for them (indices into the tuples above).
SETTLE, TRACK, FINISH, STOP = (PHASES.index(p) for p in ("settle", "track", "finish", "stop"))
QP_OK, QP_INFEASIBLE, QP_FAILED, QP_NOT_RUN = range(len(QP_STATUSES))
N_JOINTS = 7
_XYZ = ("x", "y", "z")
_XYZW = ("x", "y", "z", "w")


@dataclass(frozen=True)
class Field:
    """One recorded quantity: its per-tick shape, unit and parquet column names."""

    name: str
    width: int  # 0: a scalar per tick
    unit: str
    doc: str
    dtype: type = np.float64

    def columns(self) -> list[str]:
        """Parquet column names: ``name``, ``name_x``.., ``name_qx``.. or ``name_1``..."""
        if self.width == 0:
            return [self.name]
        if self.width == 3:
            return [f"{self.name}_{a}" for a in _XYZ]
        if self.width == 4:
            return [f"{self.name}_{a}" for a in _XYZW]
        return [f"{self.name}_{j + 1}" for j in range(self.width)]


FIELDS = (
    Field("t", 0, "s", "time; 0 at the start of the plan, negative while settling"),
    Field("phase", 0, "", "settle, track, finish (coming to rest) or stop (fault braking)",
          np.int8),
    Field("ref_pos", 3, "m", "plan reference TCP position (time-scaled plan)"),
    Field("ref_vel", 3, "m/s", "plan reference TCP velocity"),
    Field("ref_acc", 3, "m/s^2", "plan reference TCP acceleration"),
    Field("shaped_pos", 3, "m", "shaped reference TCP position (ruckig; held in stop)"),
    Field("shaped_vel", 3, "m/s", "shaped reference TCP velocity (0 in stop)"),
    Field("shaped_acc", 3, "m/s^2", "shaped reference TCP acceleration (0 in stop)"),
    Field("tcp_pos", 3, "m", "executed TCP position"),
    Field("tcp_vel", 3, "m/s", "executed TCP velocity"),
    Field("tcp_acc", 3, "m/s^2", "executed TCP acceleration, J q'' + J' q'"),
    Field("tcp_quat", 4, "", "executed TCP orientation, unit quaternion (x, y, z, w)"),
    Field("orientation_error", 0, "rad", "angle between the target and executed orientation"),
    Field("q", N_JOINTS, "rad", "measured joint positions"),
    Field("dq", N_JOINTS, "rad/s", "measured joint velocities"),
    Field("ddq", N_JOINTS, "rad/s^2", "executed joint accelerations (velocity differences)"),
    Field("q_cmd", N_JOINTS, "rad", "joint reference (QP command integrated)"),
    Field("dq_cmd", N_JOINTS, "rad/s", "joint velocity command from the QP"),
    Field("tau_cmd", N_JOINTS, "N m", "computed torque before clipping"),
    Field("tau", N_JOINTS, "N m", "applied torque, clipped to the limits"),
    Field("qp_status", 0, "", "ok, qp_infeasible, qp_error or not_run", np.int8),
    Field("qp_solve_us", 0, "us", "QP time reported by the controller"),
    Field("tick_us", 0, "us", "shaping + QP time of the tick"),
    Field("tracking_error", 0, "m", "|tcp_pos - ref_pos|"),
    Field("shaping_limited", 0, "", "shaped reference differs from the plan", np.bool_),
)
_CATEGORIES = {"phase": PHASES, "qp_status": QP_STATUSES}
# The float fields the loop measures at every tick, in the order of one row of
# RunRecorder.write_tick; the others (time, plan reference, TCP velocity, acceleration and
# orientation, tracking error) follow from these after the run, and the integer codes are set
# one value at a time.
TICK_FIELDS = ("shaped_pos", "shaped_vel", "shaped_acc", "tcp_pos", "q", "dq", "ddq", "q_cmd",
               "dq_cmd", "tau_cmd", "tau", "qp_solve_us", "tick_us")


class RunRecorder:
    """Preallocated arrays filled one row per control tick.

    Parameters
    ----------
    capacity : int
        Maximum number of ticks.

    Attributes
    ----------
    arrays : dict of str to numpy.ndarray
        One array per :data:`FIELDS` entry, shape ``(capacity,)`` or ``(capacity, width)``;
        also reachable as attributes (``recorder.q[i] = q``). Those of :data:`TICK_FIELDS`
        are column views of one row-major block, so that :meth:`write_tick` fills a tick's
        row with one copy.
    tick_width : int
        Number of values in a :meth:`write_tick` row.
    n : int
        Rows filled so far (set by the loop).
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        by_name = {f.name: f for f in FIELDS}
        self.tick_width = sum(max(by_name[name].width, 1) for name in TICK_FIELDS)
        self._ticks = np.zeros((self.capacity, self.tick_width))
        # One C call writes a whole row from Python floats: ~2 µs for the ~60 values of a tick,
        # against ~1 µs per field for numpy row assignments.
        self._row = struct.Struct(f"{self.tick_width}d")
        self.arrays = {}
        column = 0
        for f in FIELDS:
            if f.name in TICK_FIELDS:
                width = max(f.width, 1)
                block = self._ticks[:, column:column + width]
                self.arrays[f.name] = block if f.width else block[:, 0]
                column += width
            else:
                shape = (self.capacity,) if f.width == 0 else (self.capacity, f.width)
                self.arrays[f.name] = np.zeros(shape, dtype=f.dtype)
        self.__dict__.update(self.arrays)
        self.n = 0

    def write_tick(self, i: int, values: Sequence[float]) -> None:
        """Fill row ``i`` of all :data:`TICK_FIELDS` at once.

        Parameters
        ----------
        i : int
            Tick index, ``0 <= i < capacity``.
        values : sequence of float, length ``tick_width``
            The fields' values concatenated in :data:`TICK_FIELDS` order (3-vectors, 7-vectors,
            then the two scalars).

        Raises
        ------
        ValueError
            If ``i`` is out of range or ``values`` has the wrong length.
        """
        if not 0 <= i < self.capacity:
            raise ValueError(f"tick {i} outside the recorder's capacity {self.capacity}")
        try:
            self._row.pack_into(self._ticks, i * self._row.size, *values)
        except struct.error as exc:
            raise ValueError(f"a tick row has {self.tick_width} values, got {len(values)}"
                             ) from exc

    def log(self) -> RunLog:
        """The filled rows as a :class:`RunLog` (views, no copy)."""
        return RunLog({name: arr[: self.n] for name, arr in self.arrays.items()})


@dataclass(frozen=True)
class RunLog:
    """The recorded time series of one run.

    Attributes
    ----------
    arrays : dict of str to numpy.ndarray
        Per-tick arrays named as in :data:`FIELDS` (``t`` (n,), ``q`` (n, 7), ...).
    """

    arrays: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def __len__(self) -> int:
        return int(self.arrays["t"].shape[0])

    def phase_mask(self, phase: str) -> np.ndarray:
        """Boolean mask of the ticks in one of :data:`PHASES`."""
        return self.arrays["phase"] == PHASES.index(phase)

    def to_table(self, complete: bool = True) -> pa.Table:
        """The log as a pyarrow table with units in field and schema metadata."""
        columns, fields, units = [], [], {}
        for f in FIELDS:
            data = self.arrays[f.name]
            if f.name in _CATEGORIES:
                labels = pa.array(_CATEGORIES[f.name], pa.string())
                codes = pa.array(data.astype(np.int32), pa.int32())
                values = [pa.DictionaryArray.from_arrays(codes, labels)]
            elif f.width == 0:
                values = [pa.array(np.ascontiguousarray(data))]
            else:
                values = [pa.array(np.ascontiguousarray(data[:, j])) for j in range(f.width)]
            for col, arr in zip(f.columns(), values, strict=True):
                columns.append(arr)
                fields.append(pa.field(col, arr.type,
                                       metadata={"unit": f.unit, "description": f.doc}))
                units[col] = f.unit
        schema = pa.schema(fields, metadata={"units": json.dumps(units),
                                             "complete": json.dumps(complete)})
        return pa.Table.from_arrays(columns, schema=schema)

    def to_frame(self) -> pd.DataFrame:
        """The log as a pandas DataFrame (the same columns as ``log.parquet``)."""
        return self.to_table().to_pandas()


# -- files ----------------------------------------------------------------------------------------


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path`` atomically."""
    # A unique name in the same folder (os.replace must not cross file systems); unlike
    # mkstemp's 0600 file, one created by the writer gets the usual umask permissions.
    tmp_path = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")


def start_run_folder(out_dir: str | Path, plan: Plan, settings: dict) -> Path:
    """Create the run folder, mark the run incomplete and save the plan.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Folder to create (parents too); existing run files in it are replaced.
    plan : Plan
        Written as ``plan.csv``.
    settings : dict
        Recorded in the provisional ``summary.json``.

    Returns
    -------
    pathlib.Path
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stale = out / "log.parquet"
    if stale.exists():
        stale.unlink()
    write_json(out / "summary.json", {"status": "incomplete", "complete": False,
                                      "settings": settings})
    with atomic_path(out / "plan.csv") as tmp:
        plan.to_csv(tmp)
    return out


def finish_run_folder(out: Path, log: RunLog, summary: dict,
                      plots: Callable[[Path], None] | None = None) -> None:
    """Write ``log.parquet``, the plots and, last, the final ``summary.json``.

    Parameters
    ----------
    out : pathlib.Path
        The run folder from :func:`start_run_folder`.
    log : RunLog
    summary : dict
        Its ``complete`` entry is recorded in the parquet schema metadata too.
    plots : callable, optional
        ``plots(out)`` writes the figures (skipped if None).
    """
    with atomic_path(out / "log.parquet") as tmp:
        pq.write_table(log.to_table(complete=bool(summary.get("complete", False))), tmp)
    if plots is not None:
        plots(out)
    write_json(out / "summary.json", summary)


def _json_default(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serializable: {type(value).__name__}")
