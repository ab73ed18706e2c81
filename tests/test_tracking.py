"""Closed-loop tracking on the simulated Panda: accuracy, recorded kinematics, time scaling.

Each simulated run is kept to a few seconds of simulated time; the shipped circle (9 s) runs
once and several tests read its result.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from executor.execution import execute
from executor.plan import Plan, circle_plan, load_plan
from executor.runlog import FIELDS
from executor.settings import ExecutorSettings
from executor.summary import mean_squared_acceleration
from tests.executor_helpers import CIRCLE, FAST, QUICK, SUMMARY_KEYS, short_plan, tiny_plan


@pytest.fixture(scope="module")
def circle_run(robot):
    return execute(load_plan(CIRCLE), ExecutorSettings(plots=False), robot=robot)


def test_circle_is_tracked_within_a_millimetre(circle_run):
    s = circle_run.summary
    assert s["status"] == "ok" and circle_run.ok
    assert s["time_scaling"] == 1.0
    assert s["tracking_rms_mm"] < 1.0 and s["tracking_max_mm"] < 1.0
    assert s["deviation"]["max_mm"] == pytest.approx(s["tracking_max_mm"])
    assert s["n_limit_violations"] == 0
    assert s["joint_acc_peak_ratio"] < 1.0 and s["torque_peak_ratio"] < 1.0
    assert s["shaper_limited_ticks"] == 0 and s["n_command_limited_ticks"] == 0
    assert s["tracked_s"] == pytest.approx(9.0, abs=2e-3)
    assert s["plant"]["name"] == "ideal" and s["estimator"]["kind"] == "ideal"
    for key in SUMMARY_KEYS:
        assert s[key] is not None, key


def test_recorded_kinematics_agree_with_independent_computations(circle_run, robot):
    result = circle_run
    log, dt = result.log, 1.0 / result.summary["rate_hz"]
    # Executed acceleration: J q'' + J' q' from Pinocchio vs differences of the TCP velocity,
    # itself checked against differences of the TCP position (the simulator is semi-implicit:
    # a step moves the joints by the velocity it ends with; the rest is the path's curvature,
    # of order |J' q'| dt / 2).
    assert np.abs(log["tcp_vel"]).max() > 0.07
    np.testing.assert_allclose(np.diff(log["tcp_pos"], axis=0) / dt, log["tcp_vel"][1:],
                               atol=2e-5)
    track = np.flatnonzero(log.phase_mask("track"))[:-1]
    fd_acc = (log["tcp_vel"][track + 1] - log["tcp_vel"][track]) / dt
    np.testing.assert_allclose(log["tcp_acc"][track], fd_acc, atol=2e-3)
    # The joint acceleration is the velocity difference that followed the tick; the commanded
    # one is what the plant realized (plant = model, ideal sensing).
    np.testing.assert_allclose(log["ddq"][:-1], np.diff(log["dq"], axis=0) / dt, atol=1e-9)
    assert np.all(np.abs(log["ddq"] - log["ddq_cmd"]) <= 1e-4 * robot.limits.a_max)
    # Ideal sensing: the controller saw the plant's state.
    np.testing.assert_array_equal(log["q_est"], log["q"])
    np.testing.assert_array_equal(log["dq_est"], log["dq"])
    # The TCP position, velocity and acceleration (after the run) against the model's FK,
    # J q' and J q'' + J' q' on their own at a few ticks.
    for i in np.linspace(0, len(log) - 1, 7).astype(int):
        q, dq, ddq = log["q"][i], log["dq"][i], log["ddq"][i]
        np.testing.assert_allclose(log["tcp_pos"][i], robot.fk(q)[0], atol=1e-12)
        np.testing.assert_allclose(log["tcp_vel"][i], robot.tcp_velocity(q, dq), atol=1e-12)
        np.testing.assert_allclose(log["tcp_acc"][i], robot.tcp_acceleration(q, dq, ddq),
                                   atol=1e-10)
    # Time, plan reference and tracking error, filled after the ticks.
    k = np.flatnonzero(log.phase_mask("track"))
    np.testing.assert_allclose(log["t"][k], (k - k[0]) * dt, atol=1e-12)
    np.testing.assert_array_equal(log["ref_pos"][k], result.reference.position)
    np.testing.assert_array_equal(log["ref_acc"][k], result.reference.acceleration)
    assert not log["ref_vel"][~log.phase_mask("track")].any()
    np.testing.assert_allclose(log["tracking_error"],
                               np.sqrt(((log["tcp_pos"] - log["ref_pos"]) ** 2).sum(1)),
                               rtol=1e-12)
    # The applied torque is the computed torque clipped to the limits.
    lim = robot.limits
    np.testing.assert_array_equal(log["tau"], np.clip(log["tau_cmd"], -lim.tau_max,
                                                      lim.tau_max))
    # MSA in the summary is the mean of |acc|^2 over the tracked ticks, both on that grid.
    mask = log.phase_mask("track")
    s = result.summary
    assert s["executed_msa"] == pytest.approx(np.mean(np.sum(log["tcp_acc"][mask] ** 2, 1)))
    assert s["planned_msa"] == pytest.approx(mean_squared_acceleration(log["ref_acc"][mask]))
    # Smooth motion: executed and planned MSA agree closely for a plan followed this well.
    assert s["executed_msa"] == pytest.approx(s["planned_msa"], rel=0.05)


def test_oriented_plan_tracks_position_and_orientation(robot):
    base = short_plan()
    angle = 0.3 * np.sin(np.pi * (base.t - base.t[0]) / base.duration) ** 2
    down = Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))
    quat = (Rotation.from_euler("z", angle[:, None]) * down).as_quat()
    result = execute(Plan(base.t, base.position, quat), FAST, robot=robot)
    s, log = result.summary, result.log
    assert result.ok and s["plan"]["oriented"]
    assert s["tracking_max_mm"] < 1.0 and s["orientation_max_deg"] < 0.1
    # The recorded orientation against the model's FK, converted by scipy.
    ticks = np.flatnonzero(log.phase_mask("track"))[::50]
    for i in ticks:
        executed = Rotation.from_matrix(robot.fk(log["q"][i])[1])
        recorded = Rotation.from_quat(log["tcp_quat"][i])
        assert (executed * recorded.inv()).magnitude() < 1e-9
    # It did turn: the executed yaw follows the plan's 0.3 rad swing.
    mid = ticks[len(ticks) // 2]
    assert Rotation.from_quat(log["tcp_quat"][mid]).as_euler("xyz")[2] == pytest.approx(
        Rotation.from_quat(result.reference.orientation[mid - ticks[0]]).as_euler("xyz")[2],
        abs=2e-3)


def test_too_fast_plan_is_time_scaled_and_limits_hold(robot, caplog):
    plan = circle_plan(frequency_hz=2.0, turns=1.0, ease_s=0.25)
    with caplog.at_level(logging.WARNING, logger="executor.execution"):
        result = execute(plan, FAST, robot=robot)
    s = result.summary
    assert s["status"] == "ok"
    assert s["time_scaling"] > 1.2
    assert s["time_scaling_binding"] == "joint_acceleration"
    assert s["time_scaling_ratios"]["joint_acceleration"] > 1.0
    assert f"{s['time_scaling']:.4g}" in s["time_scaling_note"]
    assert any("slowed down by a factor" in r.getMessage() for r in caplog.records)
    # Executed duration / planned duration is the factor.
    assert s["tracked_s"] == pytest.approx(s["time_scaling"] * plan.duration, abs=2e-3)
    assert s["n_limit_violations"] == 0
    assert 0.5 < s["joint_acc_peak_ratio"] <= 1.0
    assert s["tracking_max_mm"] < 1.0


@pytest.mark.parametrize("solver", ["osqp", "proxqp"])
def test_every_offered_solver_tracks(robot, solver):
    result = execute(tiny_plan(), replace(QUICK, solver=solver), robot=robot)
    assert result.summary["solver"] == solver
    assert result.ok and result.summary["tracking_max_mm"] < 1.0


def test_runs_are_deterministic_and_noise_is_seeded(robot):
    """Noise is the only random draw: equal seeds give equal runs, others differ."""
    plan = tiny_plan()
    runs = [execute(plan, replace(QUICK, measurement_noise_std=1e-5, seed=seed), robot=robot)
            for seed in (1, 1, 2)]
    for f in FIELDS:
        if f.name not in ("tick_us", "qp_solve_us"):
            np.testing.assert_array_equal(runs[0].log[f.name], runs[1].log[f.name],
                                          err_msg=f.name)
    assert not np.array_equal(runs[0].log["q"], runs[2].log["q"])
    assert runs[2].ok and runs[2].summary["tracking_max_mm"] < 1.0
    clean = execute(plan, QUICK, robot=robot)
    assert not np.array_equal(runs[0].log["q"], clean.log["q"])


def test_stiff_gains_on_noisy_estimates_stay_within_the_torque_limits(robot):
    """Stiff gains on noisy estimates ask for more than the wrist joints' 12 N m: the commands
    are cut to the torque limits (and counted), the torque never exceeds them."""
    settings = replace(QUICK, kp=9e4, kd=600.0, measurement_noise_std=2e-5, seed=3)
    result = execute(tiny_plan(), settings, robot=robot)
    s, log, lim = result.summary, result.log, robot.limits
    assert s["n_command_limited_ticks"] > 0
    assert s["torque_demand_peak_ratio"] <= 1.0 + 1e-9 and s["limit_violations"]["torque"] == 0
    np.testing.assert_array_equal(log["tau"], np.clip(log["tau_cmd"], -lim.tau_max,
                                                      lim.tau_max))
