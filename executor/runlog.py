"""Run records: the per-tick fields, their preallocated arrays, and ``log.parquet``.

:data:`FIELDS` names every recorded quantity with its unit. :class:`RunRecorder` holds them for
one run, preallocated once its size has been checked (:func:`executor.prepare.check_run_size`),
and :class:`RunLog` is the filled part. On disk a log is Parquet with its units three ways: in
each field's metadata, in the schema's ``units`` entry, and in ``pandas.read_parquet(path).attrs
["units"]`` (pandas restores ``attrs`` from the ``PANDAS_ATTRS`` schema entry), together with
``attrs["complete"]``. While a run is going its completed rows are also written every few
thousand ticks as parts of ``log.parts/`` (:class:`LogParts`), so that a run killed outright
still leaves a readable, incomplete log (``pandas.read_parquet(folder / "log.parts")``).
"""

from __future__ import annotations

import json
import os
import struct
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

PHASES = ("settle", "track", "finish", "stop")
QP_STATUSES = ("ok", "qp_infeasible", "qp_error", "not_run")
# The integer codes recorded for them (indices into the tuples above).
SETTLE, TRACK, FINISH, STOP = (PHASES.index(p) for p in ("settle", "track", "finish", "stop"))
QP_OK, QP_INFEASIBLE, QP_FAILED, QP_NOT_RUN = range(len(QP_STATUSES))
N_JOINTS = 7
LOG_FILE = "log.parquet"
PARTS_DIR = "log.parts"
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
    Field("phase", 0, "", "settle, track, finish (coming to rest) or stop (braking)", np.int8),
    Field("ref_pos", 3, "m", "plan reference TCP position (time-scaled plan)"),
    Field("ref_vel", 3, "m/s", "plan reference TCP velocity"),
    Field("ref_acc", 3, "m/s^2", "plan reference TCP acceleration"),
    Field("shaped_pos", 3, "m", "shaped reference TCP position (ruckig; held in stop)"),
    Field("shaped_vel", 3, "m/s", "shaped reference TCP velocity (0 in stop)"),
    Field("shaped_acc", 3, "m/s^2", "shaped reference TCP acceleration (0 in stop)"),
    Field("tcp_pos", 3, "m", "executed TCP position (from the simulator's joint state)"),
    Field("tcp_vel", 3, "m/s", "executed TCP velocity, J q'"),
    Field("tcp_acc", 3, "m/s^2", "executed TCP acceleration, J q'' + J' q'"),
    Field("tcp_quat", 4, "", "executed TCP orientation, unit quaternion (x, y, z, w)"),
    Field("orientation_error", 0, "rad", "angle between the target and executed orientation"),
    Field("q", N_JOINTS, "rad", "executed joint positions (the simulator's state)"),
    Field("dq", N_JOINTS, "rad/s", "executed joint velocities (the simulator's state)"),
    Field("ddq", N_JOINTS, "rad/s^2", "executed joint accelerations (velocity differences)"),
    Field("q_est", N_JOINTS, "rad", "joint positions the controller saw (estimate)"),
    Field("dq_est", N_JOINTS, "rad/s", "joint velocities the controller saw (estimate)"),
    Field("q_cmd", N_JOINTS, "rad", "joint reference (QP command integrated, or the brake's)"),
    Field("dq_cmd", N_JOINTS, "rad/s", "joint velocity reference (QP command or brake)"),
    Field("ddq_cmd", N_JOINTS, "rad/s^2",
          "commanded joint acceleration, within the acceleration and jerk limits"),
    Field("tau_cmd", N_JOINTS, "N m", "computed torque before clipping"),
    Field("tau", N_JOINTS, "N m", "applied torque, clipped to the limits"),
    Field("qp_status", 0, "", "ok, qp_infeasible, qp_error or not_run", np.int8),
    Field("qp_solve_us", 0, "us", "QP time reported by the controller"),
    Field("tick_us", 0, "us", "shaping + QP time of the tick"),
    Field("tracking_error", 0, "m", "|tcp_pos - ref_pos|: executed against the plan"),
    Field("shaping_limited", 0, "", "shaped reference differs from the plan", np.bool_),
    Field("command_limited", 0, "",
          "the acceleration command was cut to the joint limits", np.bool_),
)
FIELD_BY_NAME = {f.name: f for f in FIELDS}
_CATEGORIES = {"phase": PHASES, "qp_status": QP_STATUSES}
# The float fields the loop measures at every tick, in the order of one row of
# RunRecorder.write_tick; the others (time, plan reference, executed accelerations and TCP
# motion, tracking error) follow from these after the tick, and the integer codes and flags are
# set one value at a time.
TICK_FIELDS = ("shaped_pos", "shaped_vel", "shaped_acc", "q", "dq", "q_est", "dq_est", "q_cmd",
               "dq_cmd", "ddq_cmd", "tau_cmd", "tau", "qp_solve_us", "tick_us")
# The integer codes and flags close a tick's row as floats (one copy writes them with the rest);
# :meth:`RunRecorder.settle_codes` moves them into their typed arrays.
CODE_FIELDS = ("phase", "qp_status", "shaping_limited", "command_limited")


def column_units() -> dict[str, str]:
    """``column -> unit`` of every column of a log ("" for codes, flags and quaternions)."""
    return {col: f.unit for f in FIELDS for col in f.columns()}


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
    n_completed : int
        Rows whose derived fields are filled (:mod:`executor.record`).
    final_dq : list of float or None
        The joint velocity after the last tick (rad/s), which its executed acceleration needs.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self.tick_width = (sum(max(FIELD_BY_NAME[name].width, 1) for name in TICK_FIELDS)
                           + len(CODE_FIELDS))
        self._ticks = np.zeros((self.capacity, self.tick_width))
        # One C call writes a whole row from Python floats: ~2 µs for the ~80 values of a tick,
        # against ~1 µs per field for numpy row assignments.
        self._row = struct.Struct(f"{self.tick_width}d")
        #: The row's packer, the block it writes and a row's size in bytes: the 1 kHz loop
        #: writes row ``i`` as ``pack_row(row_block, i * row_size, *values)``, without the
        #: frame and the second unpacking of :meth:`write_row` (2-3.5 µs of its tick,
        #: measured; the loop's ``i`` is within the capacity by construction).
        #: :meth:`write_row` is the checked call.
        self.pack_row, self.row_block, self.row_size = (self._row.pack_into, self._ticks,
                                                        self._row.size)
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
        self._codes = self._ticks[:, column:column + len(CODE_FIELDS)]
        self.__dict__.update(self.arrays)
        self.n = self.n_completed = 0
        self.final_dq: list[float] | None = None

    @staticmethod
    def bytes_per_tick() -> int:
        """Memory one recorded tick takes (bytes)."""
        return (sum(max(f.width, 1) * np.dtype(f.dtype).itemsize for f in FIELDS)
                + 8 * len(CODE_FIELDS))

    def write_tick(self, i: int, values: Sequence[float]) -> None:
        """Fill row ``i`` of all :data:`TICK_FIELDS` at once.

        Parameters
        ----------
        i : int
            Tick index, ``0 <= i < capacity``.
        values : sequence of float, length ``tick_width``
            The fields' values concatenated in :data:`TICK_FIELDS` order (3-vectors, 7-vectors,
            then the two scalars), then the :data:`CODE_FIELDS` codes as numbers.

        Raises
        ------
        ValueError
            If ``i`` is out of range or ``values`` has the wrong length.
        """
        self.write_row(i, *values)

    def write_row(self, i: int, *values: float) -> None:
        """:meth:`write_tick` with the values as arguments (the loop's call: no list made to be
        unpacked again); the same checks and errors."""
        if not 0 <= i < self.capacity:
            raise ValueError(f"tick {i} outside the recorder's capacity {self.capacity}")
        try:
            self.pack_row(self._ticks, i * self.row_size, *values)
        except struct.error as exc:
            raise ValueError(f"a tick row has {self.tick_width} values, got {len(values)}"
                             ) from exc

    def settle_codes(self, start: int, stop: int) -> None:
        """Copy the codes of rows ``start:stop`` from the tick rows into their typed arrays."""
        for j, name in enumerate(CODE_FIELDS):
            self.arrays[name][start:stop] = self._codes[start:stop, j]

    def log(self, start: int = 0, stop: int | None = None) -> RunLog:
        """Rows ``start:stop`` (default all filled rows) as a :class:`RunLog` (views, no copy)."""
        stop = self.n if stop is None else stop
        return RunLog({name: arr[start:stop] for name, arr in self.arrays.items()})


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
        """The log as a pyarrow table with its units in the field and schema metadata."""
        columns, fields = [], []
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
        return pa.Table.from_arrays(columns, schema=pa.schema(fields, metadata=_metadata(
            complete)))

    def to_frame(self) -> pd.DataFrame:
        """The log as a pandas DataFrame (the columns of ``log.parquet``, units in ``attrs``)."""
        frame = self.to_table().to_pandas()
        frame.attrs.update({"units": column_units(), "complete": True})
        return frame


def _metadata(complete: bool) -> dict[str, str]:
    units = column_units()
    return {"units": json.dumps(units), "complete": json.dumps(complete),
            # What pandas.read_parquet restores as DataFrame.attrs.
            "PANDAS_ATTRS": json.dumps({"units": units, "complete": complete})}


def write_log(path: Path, log: RunLog, complete: bool, row_group: int = 65_536) -> None:
    """Write ``log`` to ``path`` atomically, in row groups of ``row_group`` ticks.

    Converting and writing a row group at a time keeps the extra memory to one group.
    """
    n = len(log)
    with atomic_path(path) as tmp:
        schema = RunLog({k: v[:0] for k, v in log.arrays.items()}).to_table(complete).schema
        with pq.ParquetWriter(tmp, schema) as writer:
            for start in range(0, max(n, 1), row_group):
                part = RunLog({k: v[start:start + row_group] for k, v in log.arrays.items()})
                writer.write_table(part.to_table(complete))


class LogParts:
    """Completed rows written as they come, one Parquet part per chunk, in ``log.parts/``.

    Parameters
    ----------
    folder : pathlib.Path
        The (staged) run folder.
    """

    def __init__(self, folder: Path) -> None:
        self.path = folder / PARTS_DIR
        self.path.mkdir(exist_ok=True)
        self.n_parts = 0

    def write(self, log: RunLog) -> None:
        """Write one part (marked incomplete), atomically."""
        if len(log) == 0:
            return
        with atomic_path(self.path / f"part-{self.n_parts:06d}.parquet") as tmp:
            pq.write_table(log.to_table(complete=False), tmp)
        self.n_parts += 1

    def remove(self) -> None:
        """Delete the parts (once the whole log is written)."""
        for part in self.path.glob("*"):
            part.unlink()
        self.path.rmdir()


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


def _json_default(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


__all__ = ["CODE_FIELDS", "FIELDS", "FIELD_BY_NAME", "LOG_FILE", "PARTS_DIR", "PHASES",
           "QP_STATUSES", "TICK_FIELDS", "Field", "LogParts", "RunLog", "RunRecorder",
           "atomic_path", "column_units", "write_json", "write_log"]
