"""Batch rollouts: order, fault isolation, seeds, and identical results on every backend.

The reference for every backend is :func:`executor.execution.execute` called directly, one plan
after the other. Plans are a fraction of a second of simulated time; measurement noise is on so that
the per-plan seeds matter.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import scenarios.batch.worker as worker
from controllers.panda import PandaModel
from executor.errors import PlanError
from executor.execution import execute
from executor.plan import Plan, circle_plan
from executor.settings import ExecutorSettings
from scenarios.batch.runner import run_batch, spawned_seed
from scenarios.batch.tables import without_timing
from scenarios.errors import ScenarioInputError

SETTINGS = ExecutorSettings(settle_s=0.05, finish_s=0.3, stop_s=0.3, plots=False,
                            measurement_noise_std=1e-6, seed=7)


def _plans() -> list[Plan]:
    short = [circle_plan(center=(0.45, 0.0, z), frequency_hz=1.0, turns=0.25, ease_s=0.1)
             for z in (0.42, 0.48)]
    # Its first point is out of reach: the executor returns an "unreachable" fault summary.
    unreachable = Plan(np.array([0.0, 0.2]), np.array([[2.0, 0.0, 0.5], [2.0, 0.1, 0.5]]),
                       source="unreachable plan")
    # The same plan twice: with spawned seeds the two rollouts get independent noise.
    return [short[0], unreachable, short[1], short[0]]


@pytest.fixture(scope="module")
def plans() -> list[Plan]:
    return _plans()


@pytest.fixture(scope="module")
def reference(plans) -> list[dict]:
    """Each plan executed directly with the seed run_batch gives it."""
    robot = PandaModel()
    return [without_timing(execute(p, dataclasses.replace(SETTINGS, seed=spawned_seed(7, i)),
                                   robot=robot).summary)
            for i, p in enumerate(plans)]


def _comparable(summaries: list[dict]) -> list[dict]:
    out = []
    for s in summaries:
        s = without_timing(s)
        assert s.pop("run_dir") is None
        out.append(s)
    return out


def _assert_matches_reference(summaries, reference):
    got = _comparable(summaries)
    assert [s.pop("batch_index") for s in got] == list(range(len(reference)))
    assert got == reference


def test_reference_is_meaningful(reference):
    assert [s["status"] for s in reference] == ["ok", "unreachable", "ok", "ok"]
    # The repeated plan: same path, independent noise, hence (slightly) different executions.
    assert reference[0]["seed"] != reference[3]["seed"]
    assert reference[0]["tracking_rms_mm"] != reference[3]["tracking_rms_mm"]
    assert reference[0]["tracking_rms_mm"] == pytest.approx(reference[3]["tracking_rms_mm"],
                                                            rel=0.05)


def test_serial_backend_matches_direct_execution(plans, reference):
    _assert_matches_reference(run_batch(plans, SETTINGS, backend="serial", progress=False),
                              reference)


@pytest.mark.slow
def test_joblib_two_jobs_matches_direct_execution(plans, reference):
    _assert_matches_reference(run_batch(plans, SETTINGS, jobs=2, backend="joblib",
                                        progress=False), reference)


@pytest.mark.slow
@pytest.mark.xdist_group("processes")  # see tests/conftest.py
def test_ray_backend_matches_direct_execution(plans, reference):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    try:
        summaries = run_batch(plans, SETTINGS, jobs=2, backend="ray", progress=False)
        assert ray.is_initialized(), "a Ray the caller started must be left running"
    finally:
        ray.shutdown()
    _assert_matches_reference(summaries, reference)


def test_common_seeds_make_repeated_plans_identical(plans):
    same = [plans[0], plans[0]]
    a, b = _comparable(run_batch(same, SETTINGS, backend="serial", progress=False,
                                 spawn_seeds=False))
    assert a.pop("batch_index") == 0 and b.pop("batch_index") == 1
    assert a == b and a["seed"] == SETTINGS.seed


def test_spawned_seeds_are_numpy_spawned_children():
    children = np.random.SeedSequence(7).spawn(5)
    expected = [int(c.generate_state(1, dtype=np.uint32)[0]) for c in children]
    # Independent of the batch's size and of the order the plans are run in.
    assert [spawned_seed(7, i) for i in (4, 0, 3, 1, 2)] == [expected[i] for i in (4, 0, 3, 1, 2)]
    assert len(set(expected)) == 5


def test_an_exception_in_one_execution_does_not_stop_the_batch(monkeypatch, plans):
    calls = []

    class Result:
        def __init__(self, plan):
            self.summary = {"status": "ok", "source": plan.source}

    def fake_execute(session, plan, settings, out_dir):
        calls.append(plan.source)
        if plan.source == "unreachable plan":
            raise RuntimeError("simulator exploded")
        return Result(plan)

    monkeypatch.setattr(worker.RolloutSession, "execute", fake_execute)
    summaries = run_batch(plans, SETTINGS, backend="serial", progress=False)
    assert len(calls) == len(plans)
    assert [s["status"] for s in summaries] == ["ok", "crashed", "ok", "ok"]
    crashed = summaries[1]
    assert crashed["message"] == "RuntimeError: simulator exploded"
    assert crashed["plan"]["source"] == "unreachable plan" and crashed["batch_index"] == 1
    assert crashed["seed"] == spawned_seed(SETTINGS.seed, 1)


def test_per_plan_settings_and_run_folders(tmp_path, plans):
    settings = [dataclasses.replace(SETTINGS, solver=s) for s in ("daqp", "proxqp")]
    out = tmp_path / "batch"
    summaries = run_batch(plans[:2], settings, backend="serial", out_dir=out,
                          progress=False)
    assert [s["solver"] for s in summaries] == ["daqp", "proxqp"]
    for i, s in enumerate(summaries):
        run = Path(s["run_dir"])
        assert run == out / f"run_{i:04d}"
        assert (run / "summary.json").is_file() and (run / "plan.csv").is_file()
    assert (out / "run_0000" / "log.parquet").is_file()
    assert (out / "batch.csv").is_file() and not (tmp_path / "batch.incomplete").exists()


@pytest.mark.parametrize("kwargs, match", [
    ({"backend": "dask"}, "unknown backend"),
    ({"jobs": 0}, "jobs must be"),
    ({"jobs": 1.5}, "jobs must be"),
    ({"settings": [SETTINGS]}, "1 settings for 4 plans"),
    ({"settings": {"rate_hz": 1000}}, "ExecutorSettings"),
])
def test_bad_arguments_are_rejected(plans, kwargs, match):
    with pytest.raises(ScenarioInputError, match=match):
        run_batch(plans, **{"settings": SETTINGS, **kwargs})


def test_bad_plan_items_are_rejected_before_anything_runs(tmp_path):
    with pytest.raises(PlanError, match="no such plan file"):
        run_batch([circle_plan(), tmp_path / "missing.csv"])
    with pytest.raises(PlanError, match="must be an executor.plan.Plan"):
        run_batch([np.zeros((3, 4))])
    assert run_batch([]) == []
    with pytest.raises(ScenarioInputError, match="wrap a single one in a list"):
        run_batch(circle_plan())




def test_kept_tracks_are_the_executed_motion_on_the_plans_times(plans):
    """keep_track: the executed TCP at the plan's own times, the log resampled independently."""
    robot = PandaModel()
    ok, far = plans[0], plans[1]
    summaries = run_batch([ok, far], SETTINGS, backend="serial", progress=False,
                          keep_track=True)
    track = summaries[0]["track"]
    assert track["tracked"] and track["position"].shape == (ok.n_points, 3)
    np.testing.assert_array_equal(track["t"], ok.t)
    # Against the run's own log: the tracking phase at plan time (t - t_start) / factor; this
    # plan is slowed down, so the mapping matters.
    res = execute(ok, dataclasses.replace(SETTINGS, seed=spawned_seed(7, 0)), robot=robot)
    factor = res.summary["time_scaling"]
    assert factor > 1.05
    mask = res.log.phase_mask("track")
    t_log = (res.log["t"][mask] - res.log["t"][mask][0]) / factor
    for i in (0, ok.n_points // 2, ok.n_points - 1):
        k = int(np.argmin(np.abs(t_log - ok.t[i])))  # the nearest tick, within half a period
        np.testing.assert_allclose(track["position"][i], res.log["tcp_pos"][mask][k], atol=3e-4)
    # The arm followed the plan: the executed path lies within a millimetre of it.
    assert np.abs(track["position"] - ok.position).max() < 1e-3
    # A plan whose first point is out of reach never starts: it stays at its first point.
    stay = summaries[1]["track"]
    assert not stay["tracked"] and summaries[1]["status"] == "unreachable"
    np.testing.assert_array_equal(stay["position"], np.tile(far.position[0], (far.n_points, 1)))
    assert not np.any(stay["acceleration"])
    # Without keep_track nothing changes in the summaries.
    plain = run_batch([ok], SETTINGS, backend="serial", progress=False)
    assert "track" not in plain[0]


def test_an_interrupted_summary_raises_batch_interrupted():
    from scenarios.batch.runner import BatchInterrupted, raise_if_interrupted

    raise_if_interrupted([{"status": "ok"}, {"status": "collision"}])  # faults are results
    with pytest.raises(BatchInterrupted, match="1 of 2 executions interrupted"):
        raise_if_interrupted([{"status": "ok"}, {"status": "interrupted"}])
    assert issubclass(BatchInterrupted, KeyboardInterrupt)  # the commands' SIGINT path
