"""Batch summaries as a table: flattened columns in a stable order, timing entries apart."""

from scenarios.batch.tables import TIMING_KEYS, summaries_frame, without_timing


def test_summaries_frame_flattens_and_orders_columns():
    frame = summaries_frame([{"status": "ok", "batch_index": 0, "plan": {"source": "a"},
                              "fault": None},
                             {"status": "unreachable", "batch_index": 1,
                              "plan": {"source": "b"}, "fault": {"kind": "unreachable"}}])
    assert list(frame.columns[:2]) == ["batch_index", "status"]
    assert list(frame["plan.source"]) == ["a", "b"]
    assert frame["fault.kind"].iloc[1] == "unreachable"
    assert not set(TIMING_KEYS) & set(without_timing(dict.fromkeys(TIMING_KEYS, 1.0)))
