"""Rollouts through a session that keeps its simulator (``executor/reuse.py``) against the plain
path, :func:`executor.execution.execute` building its plant for every run.

The reference is the plain path, which the executor's other tests check against independent
computations. Here a sequence of runs through one :class:`RolloutSession` must give the same
numbers bit for bit as each run executed afresh: every summary entry but the wall-clock ones,
every log column but the timing ones, and the track the experiments score, also for a run right
after one that faulted and braked, after one that never started, and after one that raised.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import executor.execution as execution
from executor import execute
from executor.plan import Plan
from executor.reuse import RolloutSession, plant_key
from executor.settings import ExecutorSettings
from scenarios.batch.runner import run_batch
from scenarios.batch.tables import without_timing
from scenarios.batch.worker import executed_on_plan_times
from tests.executor_helpers import TABLE, short_plan, tiny_plan, two_metre_plan

#: The log's timing columns: wall-clock measurements, different in every run.
TIMINGS = {"qp_solve_us", "tick_us"}
PANDA = ExecutorSettings(plant="panda", settle_s=0.1, plots=False)


def unreachable_start() -> Plan:
    """A plan whose first point no configuration reaches: the arm is never moved."""
    t = np.linspace(0.0, 1.0, 11)
    return Plan(t, np.tile([2.0, 0.0, 0.5], (t.size, 1)), source="out of reach")


def assert_same_run(plain, reused) -> None:
    assert repr(without_timing(reused.summary)) == repr(without_timing(plain.summary))
    a, b = plain.log.to_frame(), reused.log.to_frame()
    columns = [c for c in a.columns if c not in TIMINGS]
    assert a.shape == b.shape
    assert a[columns].equals(b[columns])
    ta, tb = executed_on_plan_times(plain), executed_on_plan_times(reused)
    for key in ta:
        np.testing.assert_array_equal(tb[key], ta[key])


def sequence():
    """(plan, settings): faults, a never-started run, noise and a new plant in between."""
    noisy = dataclasses.replace(PANDA, measurement_noise_std=1e-4)
    return [(short_plan(), dataclasses.replace(PANDA, seed=1)),
            (two_metre_plan(), dataclasses.replace(PANDA, seed=2)),  # unreachable: brakes
            (tiny_plan(), dataclasses.replace(PANDA, seed=3)),
            (unreachable_start(), dataclasses.replace(PANDA, seed=4)),  # never starts
            (short_plan(), dataclasses.replace(noisy, seed=5)),
            (tiny_plan(), dataclasses.replace(PANDA, seed=6, mismatch=0.2)),  # another plant
            (short_plan(), dataclasses.replace(PANDA, plant="ideal", seed=7)),
            (tiny_plan(), dataclasses.replace(PANDA, seed=8))]


def test_a_session_gives_the_plain_runs_bit_for_bit(robot):
    runs = sequence()
    statuses = []
    with RolloutSession(robot) as session:
        for plan, settings in runs:
            plain = execute(plan, settings, robot=robot)
            reused = session.execute(plan, settings)
            assert_same_run(plain, reused)
            statuses.append(plain.status)
        # The plant is kept while its settings' plant key holds: the first four panda runs and
        # the noisy one share one; the mismatch, the ideal plant and the return build anew.
        assert session.n_built == 4
    assert statuses[1] == "unreachable" and statuses[3] == "unreachable"
    assert statuses[0] == statuses[2] == statuses[4] == "ok"


def test_a_run_after_a_fault_matches_whatever_came_before(robot):
    """The same plan after a braked fault, through a fresh session and a used one."""
    settings = dataclasses.replace(PANDA, seed=11)
    with RolloutSession(robot) as used, RolloutSession(robot) as fresh:
        assert used.execute(two_metre_plan(), settings).status == "unreachable"
        assert_same_run(fresh.execute(short_plan(), settings),
                        used.execute(short_plan(), settings))
        assert used.n_built == fresh.n_built == 1


def test_a_run_that_raises_drops_the_plant(robot, monkeypatch):
    settings = dataclasses.replace(PANDA, seed=12)
    calls = {"n": 0}
    original = execution.run_control_loop

    def broken_once(loop):
        calls["n"] += 1
        if calls["n"] == 1:
            loop.plant.step([0.0] * 7)  # leave the simulator moved, then fail
            raise RuntimeError("broken on purpose")
        return original(loop)

    monkeypatch.setattr(execution, "run_control_loop", broken_once)
    with RolloutSession(robot) as session:
        with pytest.raises(RuntimeError, match="on purpose"):
            session.execute(short_plan(), settings)
        assert session.n_built == 1
        reused = session.execute(short_plan(), settings)
        assert session.n_built == 2  # not the plant the broken run left behind
    monkeypatch.setattr(execution, "run_control_loop", original)
    assert_same_run(execute(short_plan(), settings, robot=robot), reused)


def test_the_plant_key_names_what_builds_the_plant(robot):
    base = ExecutorSettings(plant="panda")
    key = plant_key(base, robot)
    # The seed enters the plant only through the mismatch's factors.
    assert plant_key(dataclasses.replace(base, seed=9), robot) == key
    assert plant_key(dataclasses.replace(base, kp=100.0), robot) == key
    mismatched = [plant_key(dataclasses.replace(base, mismatch=0.1, seed=s), robot)
                  for s in (1, 2)]
    assert mismatched[0] != mismatched[1] and key not in mismatched
    for change in ({"plant": "ideal"}, {"rate_hz": 500.0}, {"payload_mass_kg": 0.5},
                   {"scene": ({"half_extents": [0.1] * 3, "position": [0.5, 0.0, 0.0]},)}):
        assert plant_key(dataclasses.replace(base, **change), robot) != key
    # Not kept: the GUI's plant, and one with a body the arm can touch.
    assert plant_key(dataclasses.replace(base, gui=True), robot) is None
    assert plant_key(dataclasses.replace(base, scene=(TABLE,)), robot) is None


def test_batches_through_the_workers_session_match_afresh(robot):
    """The batch runner's worker (one session per process) against ``execute`` per plan."""
    plans = [short_plan(), two_metre_plan(), tiny_plan()]
    settings = [dataclasses.replace(PANDA, seed=20 + i) for i in range(3)]
    summaries = run_batch(plans, settings, backend="serial", progress=False,
                          spawn_seeds=False, keep_track=True)
    for plan, s, summary in zip(plans, settings, summaries, strict=True):
        plain = execute(plan, s, robot=robot)
        track = summary.pop("track")
        for key in ("batch_index", "run_dir"):
            summary.pop(key)
        assert repr(without_timing(summary)) == repr(without_timing(plain.summary))
        expected = executed_on_plan_times(plain)
        for key in expected:
            np.testing.assert_array_equal(track[key], expected[key])
