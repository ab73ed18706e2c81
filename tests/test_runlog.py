"""Run records: one row per tick, and logs that load in one line with their units."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from executor.runlog import (
    CODE_FIELDS,
    FIELD_BY_NAME,
    FIELDS,
    TICK_FIELDS,
    LogParts,
    RunRecorder,
    column_units,
    write_log,
)


def filled_recorder(n: int, seed: int = 5) -> RunRecorder:
    rec = RunRecorder(n)
    rng = np.random.default_rng(seed)
    for i in range(n):
        rec.write_tick(i, rng.normal(size=rec.tick_width).tolist())
    rec.phase[:] = rng.integers(0, 4, n)
    rec.qp_status[:] = rng.integers(0, 4, n)
    rec.shaping_limited[:] = rng.random(n) < 0.5
    rec.t[:] = np.arange(n) * 1e-3
    rec.n = n
    return rec


def test_recorder_rows_fill_the_per_field_arrays(tmp_path):
    rec = RunRecorder(4)
    assert rec.tick_width == (sum(max(FIELD_BY_NAME[name].width, 1) for name in TICK_FIELDS)
                              + len(CODE_FIELDS))
    rng = np.random.default_rng(5)
    rows = rng.normal(size=(2, rec.tick_width))
    for i, row in enumerate(rows):
        rec.write_tick(i, row.tolist())
    rec.q[2] = np.arange(7.0)  # the per-field arrays stay writable views of the same rows
    rec.n = 3
    column = 0
    for name in TICK_FIELDS:
        width = max(FIELD_BY_NAME[name].width, 1)
        expected = rows[:, column:column + width]
        np.testing.assert_array_equal(rec.arrays[name][:2], expected
                                      if FIELD_BY_NAME[name].width else expected[:, 0])
        column += width
    np.testing.assert_array_equal(rec.log()["q"][2], np.arange(7.0))
    # The codes close the row and reach their typed arrays once settled.
    rec.write_tick(2, [0.0] * (rec.tick_width - 4) + [3.0, 1.0, 1.0, 0.0])
    rec.settle_codes(0, 3)
    assert rec.phase[2] == 3 and rec.qp_status[2] == 1 and rec.phase.dtype == np.int8
    assert rec.shaping_limited[2] and not rec.command_limited[2]
    with pytest.raises(ValueError, match="values"):
        rec.write_tick(3, [0.0] * (rec.tick_width - 1))
    with pytest.raises(ValueError, match="values"):
        rec.write_row(3, *[0.0] * (rec.tick_width + 1))
    with pytest.raises(ValueError, match="capacity"):
        rec.write_row(-1, *rows[0].tolist())
    rec.write_row(3, *rows[1].tolist())  # the loop's call: the row write_tick writes
    np.testing.assert_array_equal(rec._ticks[3], rows[1])
    with pytest.raises(ValueError, match="capacity"):
        rec.write_tick(4, rows[0].tolist())
    # The memory a tick takes is what the arrays take.
    total = rec._ticks.nbytes + sum(a.nbytes for k, a in rec.arrays.items()
                                    if k not in TICK_FIELDS)
    assert total == 4 * RunRecorder.bytes_per_tick()


def test_the_loops_row_packing_writes_what_write_row_writes():
    """The loop packs its rows itself (``pack_row`` into ``row_block``): byte for byte the rows
    :meth:`RunRecorder.write_row` writes, non-finite values, codes and flags included."""
    n = 6
    checked, packed = RunRecorder(n), RunRecorder(n)
    rng = np.random.default_rng(8)
    for i in range(n):
        values = rng.normal(size=packed.tick_width - 4).tolist()
        values[i] = [np.nan, np.inf, -np.inf, 0.0, -0.0, 1e308][i]
        values += [int(rng.integers(0, 4)), int(rng.integers(0, 4)), bool(i % 2), i % 3 == 0]
        checked.write_row(i, *values)
        packed.pack_row(packed.row_block, i * packed.row_size, *values)
    assert packed.row_block is packed._ticks
    assert packed.row_block.tobytes() == checked.row_block.tobytes()


def test_log_parquet_carries_its_units_in_pandas_attrs_and_the_schema(tmp_path):
    rec = filled_recorder(1000)
    path = tmp_path / "log.parquet"
    write_log(path, rec.log(), complete=True, row_group=300)
    frame = pd.read_parquet(path)
    assert frame.attrs["complete"] is True
    units = frame.attrs["units"]
    assert set(units) == set(frame.columns)  # one unit per column, nothing else
    assert units["tcp_acc_x"] == "m/s^2" and units["q_3"] == "rad" and units["tau_7"] == "N m"
    assert units["tracking_error"] == "m" and units["t"] == "s"
    for f in FIELDS:
        for col in f.columns():
            assert units[col] == f.unit
    assert pq.ParquetFile(path).metadata.num_row_groups == 4
    schema = pq.read_schema(path)
    assert json.loads(schema.metadata[b"units"]) == units == column_units()
    assert schema.field("t").metadata[b"unit"] == b"s"
    np.testing.assert_array_equal(frame[[f"dq_{j}" for j in range(1, 8)]], rec.dq)
    np.testing.assert_array_equal(frame["tick_us"], rec.tick_us)
    assert set(frame["phase"].unique()) <= {"settle", "track", "finish", "stop"}
    assert frame["shaping_limited"].dtype == bool
    np.testing.assert_array_equal(rec.log().to_frame()[["q_1", "q_7"]], frame[["q_1", "q_7"]])


def test_log_parts_are_readable_as_one_log_and_marked_incomplete(tmp_path):
    rec = filled_recorder(1000)
    parts = LogParts(tmp_path)
    for start in (0, 400, 800):
        parts.write(rec.log(start, min(start + 400, 1000)))
    frame = pd.read_parquet(tmp_path / "log.parts")
    assert len(frame) == 1000
    np.testing.assert_array_equal(frame["q_2"], rec.q[:, 1])
    first = pq.ParquetFile(sorted((tmp_path / "log.parts").iterdir())[0])
    assert json.loads(first.schema_arrow.metadata[b"complete"]) is False
    parts.remove()
    assert not (tmp_path / "log.parts").exists()


def test_an_empty_log_is_a_valid_file(tmp_path):
    write_log(tmp_path / "log.parquet", RunRecorder(0).log(), complete=True)
    frame = pd.read_parquet(tmp_path / "log.parquet")
    assert len(frame) == 0 and frame.attrs["units"]["t"] == "s"
