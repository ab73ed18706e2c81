"""``python -m executor view``: the Rerun recording of a run, read back."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from executor.cli import main
from executor.execution import execute
from executor.runread import read_run
from executor.view import RECORDING_FILE, frame_ticks
from tests.executor_helpers import QUICK, tiny_plan

rerun_chunk = pytest.importorskip("rerun.chunk", reason="the viewer extra: pip install '.[viewer]'")

LINKS = [f"panda_link{i}_0" for i in range(8)] + ["panda_hand_0"]


def _column(chunks, name: str) -> np.ndarray:
    """One component of an entity's temporal chunks, rows stacked in time order."""
    parts, times = [], []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        times.append(batch.column("time").to_numpy())
        parts.append(np.array(batch.column(name).to_pylist(), dtype=float))
    order = np.argsort(np.concatenate(times), kind="stable")
    return np.concatenate(parts)[order]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view") / "run"
    execute(tiny_plan(), QUICK, out_dir=folder)
    assert main(["view", str(folder), "--no-open"]) == 0
    temporal, static, rows = defaultdict(list), set(), defaultdict(int)
    for chunk in rerun_chunk.RrdReader(folder / RECORDING_FILE).stream():
        entity = chunk.entity_path.lstrip("/")
        if chunk.is_static:
            static.add(entity)
        else:
            temporal[entity].append(chunk)
            rows[entity] += chunk.num_rows
    return read_run(folder), temporal, static, rows


def test_the_recording_holds_the_robot_paths_and_series(recording):
    run, temporal, static, rows = recording
    n, n_frames = len(run.log), len(frame_ticks(run.log["t"]))
    assert {"world/planned", "world/executed"} <= static
    for link in LINKS:
        assert f"world/panda/{link}" in static  # its mesh
        assert rows[f"world/panda/{link}"] == n_frames  # its pose per frame
    assert rows["world/tcp"] == n_frames
    for j in range(1, 8):
        for entity in (f"joints/position/joint_{j}/q", f"joints/velocity_ratio/joint_{j}",
                       f"joints/acceleration_ratio/joint_{j}", f"joints/torque_ratio/joint_{j}"):
            assert rows[entity] == n, entity
    for entity in ("tcp/tracking_error_mm", "tcp/speed/executed", "tcp/speed/limit",
                   "tcp/acceleration/executed", "tcp/acceleration/limit",
                   "joints/acceleration_ratio/limit"):
        assert rows[entity] == n, entity


def test_the_recorded_values_are_the_run_s(recording):
    run, temporal, _, _ = recording
    ticks = frame_ticks(run.log["t"])
    q3 = _column(temporal["joints/position/joint_3/q"], "Scalars:scalars")[:, 0]
    np.testing.assert_allclose(q3, run.log["q"][:, 2])
    tcp = _column(temporal["world/tcp"], "Points3D:positions")[:, 0]
    np.testing.assert_allclose(tcp, run.log["tcp_pos"][ticks], atol=1e-6)  # float32
    # The hand mesh's pose, from Pinocchio's kinematics of the logged joints, keeps the fixed
    # hand-to-TCP offset from the TCP the simulator measured: the robot moves with the run.
    hand = _column(temporal["world/panda/panda_hand_0"], "Transform3D:translation")[:, 0]
    offset = np.linalg.norm(hand - run.log["tcp_pos"][ticks], axis=1)
    assert np.ptp(offset) < 1e-4 and 0.05 < offset.mean() < 0.15, offset
    assert np.ptp(hand, axis=0).max() > 0.02  # and it did move


def test_view_of_a_folder_that_is_not_a_run_is_bad_input(tmp_path, capsys):
    assert main(["view", str(tmp_path), "--no-open"]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_view_headless_writes_and_does_not_open(recording, monkeypatch, capsys):
    run = recording[0]
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(run.folder)]) == 0
    assert "no display" in capsys.readouterr().out
