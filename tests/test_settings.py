"""Settings are checked where they enter, and a run's size before anything is allocated."""

from __future__ import annotations

import time
import tracemalloc
from dataclasses import replace

import numpy as np
import pytest

from executor.errors import PlanError, SettingsError
from executor.execution import execute
from executor.plan import Plan
from executor.prepare import check_run_size, run_capacity
from executor.runlog import RunRecorder
from executor.settings import ExecutorSettings


@pytest.mark.parametrize("kwargs, match", [
    ({"solver": "nope"}, "unknown QP solver"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"seed": True}, "seed"),
    ({"rate_hz": 1e6}, "rate_hz"),
    ({"rate_hz": 50.0}, "rate_hz"),
    ({"rate_hz": float("nan")}, "rate_hz"),
    ({"settle_s": 1e7}, "settle_s"),
    ({"settle_s": -0.1}, "settle_s"),
    ({"finish_s": 0.0}, "finish_s"),
    ({"stop_s": float("inf")}, "stop_s"),
    ({"measurement_noise_std": -1.0}, "measurement_noise_std"),
    ({"measurement_noise_std": 0.1}, "measurement_noise_std"),
    ({"max_tracking_error_m": 0.0}, "max_tracking_error_m"),
    ({"max_deviation_m": 5.0}, "max_deviation_m"),
    ({"kp": -1.0}, "kp"),
    ({"kp": "900"}, "kp"),
    ({"time_scaling_margin": 1.5}, "time_scaling_margin"),
    ({"max_plan_duration_s": 0.0}, "max_plan_duration_s"),
    ({"max_log_mb": float("inf")}, "max_log_mb"),
    ({"cartesian_v_max": -1.0}, "cartesian_v_max"),
    ({"plant": "real"}, "unknown plant"),
    ({"time_scaling": "yes"}, "time_scaling"),
    ({"reference_worker": 1}, "reference_worker must be true or false"),
    ({"ik": {"dt": 0.1}}, "reserved"),
    ({"ik": {"no_such_field": 1}}, "unknown"),
    ({"scene": ({"half_extents": [0.1, 0.0, 0.1], "position": [0, 0, 0]},)}, "half_extents"),
])
def test_bad_settings_are_refused_with_the_reason(kwargs, match):
    with pytest.raises(SettingsError, match=match):
        ExecutorSettings(**kwargs)


def test_defaults_are_valid_and_round_trip():
    s = ExecutorSettings()
    assert ExecutorSettings(**s.as_dict()) == replace(s, scene=())
    assert s.dt == 1e-3
    ik = s.ik_settings()
    assert ik.solver == "daqp" and ik.dt == 1e-3 and ik.position_margin == 0.01
    with pytest.raises(SettingsError, match="controller settings"):
        ExecutorSettings(ik={"position_gain": -1.0}).ik_settings()


def test_a_two_point_plan_lasting_days_is_refused_at_once_without_allocating(robot, tmp_path):
    plan = Plan([0.0, 3 * 86400.0], [[0.45, 0.0, 0.45], [0.45, 0.1, 0.45]])
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(PlanError, match="max_plan_duration_s"):
        execute(plan, ExecutorSettings(), tmp_path / "run", robot=robot)
    elapsed = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # Refused before any per-tick work: the plan has 2.6e8 ticks at 1 kHz, so even one
    # operation per tick takes far longer than this bound, which is loose enough for a test
    # worker sharing a loaded core (tens of milliseconds measured there).
    assert elapsed < 5.0 and peak < 5e6
    assert not (tmp_path / "run").exists()  # refused before the folder was touched


def test_the_log_size_is_checked_with_the_numbers(robot):
    plan = Plan([0.0, 100.0], [[0.45, 0.0, 0.45], [0.45, 0.1, 0.45]])
    settings = ExecutorSettings(max_log_mb=10.0)
    with pytest.raises(PlanError, match=r"record \d+ ticks \(\d+ MB") as info:
        execute(plan, settings, robot=robot)
    assert "max_log_mb = 10 MB" in str(info.value)
    capacity = check_run_size(plan, ExecutorSettings())
    assert capacity == run_capacity(100.0, ExecutorSettings())
    assert capacity * RunRecorder.bytes_per_tick() / 1e6 < 1024
    # 100 s of plan, 0.3 s settle, 1 s finish, 0.2 s of holds at 1 kHz.
    assert capacity == pytest.approx(101_500, abs=5)
    with pytest.raises(PlanError, match="time scaling 9"):
        check_run_size(plan, settings, time_scale=9.0)


def test_a_plan_within_the_cap_but_slowed_beyond_it_is_refused_after_time_scaling(robot):
    """The same check after time scaling, with the factor in the message."""
    t = np.linspace(0.0, 2.0, 21)
    plan = Plan(t, np.array([0.45, 0.0, 0.45]) + np.outer(np.sin(np.pi * t) ** 2,
                                                          [0.0, 0.3, 0.0]))
    # About 2.5 s of run at its own timing fits in 3 MB, the slowed-down one does not.
    with pytest.raises(PlanError, match="time scaling"):
        execute(plan, ExecutorSettings(max_log_mb=3.0, plots=False,
                                       cartesian_v_max=0.05), robot=robot)


def test_execute_checks_its_arguments(robot):
    with pytest.raises(PlanError, match="Plan"):
        execute(np.zeros((3, 4)), robot=robot)
    with pytest.raises(SettingsError, match="ExecutorSettings"):
        execute(Plan([0.0, 1.0], [[0.4, 0, 0.4], [0.4, 0.1, 0.4]]), {"rate_hz": 1000.0},
                robot=robot)
