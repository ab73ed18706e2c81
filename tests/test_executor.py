"""Closed-loop execution on the simulated Panda: tracking, time scaling, faults, logs, CLI.

Each simulated run is kept to a few seconds of simulated time; the shipped circle (9 s) runs once
and several tests read its run folder.
"""

from __future__ import annotations

import json
import logging
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

import executor.loop as loop_module
from controllers.diffik import DiffIKController
from controllers.errors import QPInfeasibleError
from executor import cli
from executor.errors import PlanError, SettingsError, SimulationError
from executor.faults import Watchdog
from executor.loop import execute
from executor.plan import Plan, circle_plan, load_plan
from executor.plots import PLOT_FILES
from executor.runlog import FIELDS, TICK_FIELDS, RunRecorder
from executor.settings import ExecutorSettings
from executor.sim import PandaSim, SceneBox
from executor.summary import mean_squared_acceleration

ROOT = Path(__file__).resolve().parents[1]
FAST = ExecutorSettings(settle_s=0.1, plots=False)
# For runs whose time scaling is beside the point: skips the IK pass along the plan.
QUICK = ExecutorSettings(settle_s=0.1, plots=False, joint_time_scaling=False)
SUMMARY_KEYS = ("status", "tracking_rms_mm", "tracking_max_mm", "planned_msa", "executed_msa",
                "joint_acc_peak_ratio", "torque_peak_ratio", "time_scaling", "tick_us_median",
                "tick_us_p99", "real_time_factor", "n_limit_violations")


@pytest.fixture(scope="module")
def circle_run(robot, tmp_path_factory):
    out = tmp_path_factory.mktemp("circle")
    result = execute(load_plan(ROOT / "plans" / "circle.csv"), ExecutorSettings(), out,
                     robot=robot)
    return result, out


def _short_plan() -> Plan:
    return circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2)


def _tiny_plan() -> Plan:
    return circle_plan(frequency_hz=1.0, turns=0.25, ease_s=0.1)


def _assert_stopped_within_limits(result, robot):
    s, log = result.summary, result.log
    assert s["complete"] is True
    assert s["n_limit_violations"] == 0, s["limit_violations"]
    stop = log.phase_mask("stop")
    assert stop.any() and stop[-1], "the run must end braking"
    assert s["stop_joint_acc_peak_ratio"] <= 1.0
    assert np.abs(log["dq"][-1]).max() < 0.01  # rad/s: at rest
    # The brake's reference velocity ends at exactly zero.
    np.testing.assert_allclose(log["dq_cmd"][-1], 0.0, atol=1e-12)


# -- tracking ----------------------------------------------------------------------------------


def test_circle_is_tracked_within_a_millimetre(circle_run):
    result, _ = circle_run
    s = result.summary
    assert s["status"] == "ok" and result.ok
    assert s["time_scaling"] == 1.0
    assert s["tracking_rms_mm"] < 1.0 and s["tracking_max_mm"] < 1.0
    assert s["n_limit_violations"] == 0
    assert s["joint_acc_peak_ratio"] < 1.0 and s["torque_peak_ratio"] < 1.0
    assert s["shaper_limited_ticks"] == 0
    assert s["tracked_s"] == pytest.approx(9.0, abs=2e-3)
    for key in SUMMARY_KEYS:
        assert s[key] is not None, key


def test_recorded_kinematics_agree_with_independent_computations(circle_run, robot):
    result, _ = circle_run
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
    # The joint acceleration is the velocity difference that followed the tick.
    np.testing.assert_allclose(log["ddq"][:-1], np.diff(log["dq"], axis=0) / dt, atol=1e-9)
    # The TCP position (per tick) and velocity and acceleration (after the run) against the
    # model's FK, J q' and J q'' + J' q' on their own at a few ticks.
    for i in np.linspace(0, len(log) - 1, 7).astype(int):
        q, dq, ddq = log["q"][i], log["dq"][i], log["ddq"][i]
        np.testing.assert_allclose(log["tcp_pos"][i], robot.fk(q)[0], atol=1e-12)
        np.testing.assert_allclose(log["tcp_vel"][i], robot.tcp_velocity(q, dq), atol=1e-12)
        np.testing.assert_allclose(log["tcp_acc"][i], robot.tcp_acceleration(q, dq, ddq),
                                   atol=1e-10)
    # Time, plan reference and tracking error, filled after the run, tick by tick.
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


def test_pybullet_and_pinocchio_agree_on_the_tcp(robot):
    """The recorded TCP (Pinocchio FK) against PyBullet's own link kinematics."""
    rng = np.random.default_rng(3)
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        for _ in range(5):
            q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
            sim.reset(q)
            np.testing.assert_allclose(sim.link_position("panda_hand_tcp"), robot.fk(q)[0],
                                       atol=1e-6)
            measured, _ = sim.read()
            np.testing.assert_allclose(measured, q, atol=1e-12)


def test_computed_torque_realizes_the_commanded_acceleration(robot):
    """Pinocchio's RNEA torques give PyBullet (an independent dynamics engine) the acceleration
    asked for: the URDF, the locked fingers, the removed damping and motors are consistent."""
    rng = np.random.default_rng(7)
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        for _ in range(5):
            q = rng.uniform(robot.limits.q_min + 0.2, robot.limits.q_max - 0.2)
            dq = rng.uniform(-1.0, 1.0, 7)
            ddq = rng.uniform(-5.0, 5.0, 7)
            sim.reset(q, dq)
            sim.step(robot.inverse_dynamics(q, dq, ddq))
            q1, dq1 = sim.read()
            np.testing.assert_allclose((dq1 - dq) / sim.dt, ddq, atol=2e-3 * np.abs(ddq).max())
            # Semi-implicit Euler: the step moves the joints by the velocity it ends with.
            np.testing.assert_allclose(q1, q + sim.dt * dq1, atol=1e-12)


def test_sim_step_takes_lists_and_rejects_bad_torques(robot):
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        q, dq = robot.q_neutral, np.zeros(7)
        ddq = np.linspace(-2.0, 2.0, 7)
        tau = robot.inverse_dynamics(q, dq, ddq)
        sim.reset(q)
        sim.step(tau.tolist())
        _, from_list = sim.read()
        sim.reset(q)
        sim.step(tau)
        _, from_array = sim.read()
        np.testing.assert_array_equal(from_list, from_array)
        for bad in ([0.0] * 6, [0.0] * 6 + [np.nan], [np.inf] + [0.0] * 6):
            with pytest.raises(SimulationError, match="finite joint torques"):
                sim.step(bad)
        assert sim.n_steps == 2


def test_collision_shapes_only_when_something_can_be_touched(robot):
    """Without a touchable box the arm has no collision shapes (nothing to detect); with one
    it has them all, and the dynamics agree either way."""
    box = {"half_extents": [0.05] * 3, "position": [0.0, 0.6, 0.05], "collision": True}
    states = []
    for scene in ((), [box]):
        with PandaSim(robot.urdf_path, robot.joint_names, scene=scene) as sim:
            shapes = [pb.getCollisionShapeData(sim.body, j, physicsClientId=sim._cid)
                      for j in sim.joint_indices]
            assert all(len(s) > 0 for s in shapes) == bool(scene)
            assert any(len(s) > 0 for s in shapes) == bool(scene)
            sim.reset(robot.q_neutral)
            for _ in range(50):
                sim.step(np.full(7, 0.5))
            states.append(np.concatenate(sim.read()))
    np.testing.assert_allclose(states[0], states[1], atol=1e-12)


def test_watchdog_brakes_before_a_joint_limit(robot):
    lim = robot.limits
    dog = Watchdog(lim, max_tracking_error_m=0.02)
    p = np.zeros(3)
    q = 0.5 * (lim.q_min + lim.q_max)
    assert dog.check(p, p, q, np.zeros(7)) is None
    assert dog.check(p, p + [0.0, 0.021, 0.0], q, np.zeros(7))[0] == "unreachable"
    # Joint 2 moving up at 1 rad/s needs 1 / (2 * 7.5) = 0.0667 rad to stop.
    dq = np.zeros(7)
    dq[1] = 1.0
    near = q.copy()
    near[1] = lim.q_max[1] - 0.06
    kind, message = dog.check(p, p, near, dq)
    assert kind == "joint_limit" and "joint 2" in message
    near[1] = lim.q_max[1] - 0.07
    assert dog.check(p, p, near, dq) is None
    assert dog.check(p, p, near, -dq) is None  # moving away from the limit


def test_saturated_torques_are_clipped_like_numpy(robot):
    """Stiff gains on noisy measurements ask for more than the wrist joints' 12 N m."""
    settings = replace(QUICK, kp=9e4, kd=600.0, measurement_noise_std=2e-5, seed=3)
    result = execute(_tiny_plan(), settings, robot=robot)
    s, log, lim = result.summary, result.log, robot.limits
    assert s["n_torque_saturated_ticks"] > 0 and s["torque_demand_peak_ratio"] > 1.0
    np.testing.assert_array_equal(log["tau"], np.clip(log["tau_cmd"], -lim.tau_max,
                                                      lim.tau_max))
    assert s["limit_violations"]["torque"] == 0


def test_watchdog_takes_lists_as_the_loop_passes_them(robot):
    lim = robot.limits
    dog = Watchdog(lim, max_tracking_error_m=0.02)
    q, dq = 0.5 * (lim.q_min + lim.q_max), np.zeros(7)
    dq[3] = -2.0
    q[3] = lim.q_min[3] + 0.9 * 4.0 / (2 * lim.a_max[3])  # 90 % of the braking distance left
    p = [0.4, 0.0, 0.4]
    for args in ((p, p, q, dq), (p, p, q.tolist(), dq.tolist())):
        assert dog.check(*args)[0] == "joint_limit"
    assert dog.check(p, [0.4, 0.0, 0.421], q.tolist(), [0.0] * 7)[0] == "unreachable"


def test_oriented_plan_tracks_position_and_orientation(robot):
    base = _short_plan()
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
    with caplog.at_level(logging.WARNING, logger="executor.loop"):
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
    # Without time scaling the same plan cannot be followed within the joint limits.
    unscaled = execute(plan, ExecutorSettings(settle_s=0.1, plots=False, time_scaling=False),
                       robot=robot)
    assert unscaled.summary["time_scaling"] == 1.0
    assert unscaled.summary["tracking_max_mm"] > 5 * s["tracking_max_mm"]


@pytest.mark.parametrize("solver", ["osqp", "proxqp"])
def test_every_offered_solver_tracks(robot, solver):
    result = execute(_tiny_plan(), replace(QUICK, solver=solver), robot=robot)
    assert result.summary["solver"] == solver
    assert result.ok and result.summary["tracking_max_mm"] < 1.0


def test_runs_are_deterministic_and_noise_is_seeded(robot):
    """Noise is the only random draw: equal seeds give equal runs, others differ."""
    plan = _tiny_plan()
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
    with pytest.raises(SettingsError, match="measurement_noise_std"):
        ExecutorSettings(measurement_noise_std=-1.0)


# -- faults ------------------------------------------------------------------------------------


def test_target_two_metres_away_stops_the_arm(robot, tmp_path):
    t = np.linspace(0.0, 1.5, 16)
    p0 = np.array([0.45, 0.05, 0.45])
    s = t / 1.5
    s = s * s * (3 - 2 * s)
    plan = Plan(t, p0 + np.outer(s, [2.0, 0.0, 0.0]))
    # Without the IK check along the plan, the tracking error is what reveals it.
    result = execute(plan, QUICK, tmp_path, robot=robot)
    assert result.status == "unreachable"
    assert "tracking error" in result.summary["message"]
    assert result.summary["fault"]["kind"] == "unreachable"
    _assert_stopped_within_limits(result, robot)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "unreachable" and summary["complete"] is True
    assert len(pd.read_parquet(tmp_path / "log.parquet")) == summary["n_ticks"]


def test_plan_leaving_the_workspace_stops_where_ik_fails(robot):
    """With the IK check along the plan the arm brakes where the plan leaves the workspace."""
    t = np.linspace(0.0, 1.0, 11)
    s = t * t * (3 - 2 * t)
    plan = Plan(t, np.array([0.45, 0.05, 0.45]) + np.outer(s, [2.0, 0.0, 0.0]))
    result = execute(plan, FAST, robot=robot)
    summary = result.summary
    assert result.status == "unreachable" and "IK finds no" in summary["message"]
    unreachable_at = summary["ik_unreachable_at_s"]
    assert 0.0 < unreachable_at < 1.0
    # It stops when the time-scaled reference reaches that plan time, not after it.
    t_fault = summary["fault"]["t_s"]
    assert t_fault == pytest.approx(unreachable_at * summary["time_scaling"], abs=2e-3)
    # Caught before the arm lagged as far as the tracking-error threshold.
    assert summary["tracking_max_mm"] < 1e3 * FAST.max_tracking_error_m
    _assert_stopped_within_limits(result, robot)


def test_unreachable_first_point_never_moves_the_arm(robot, tmp_path):
    plan = Plan([0.0, 1.0], [[2.45, 0.0, 0.45], [2.45, 0.1, 0.45]])
    result = execute(plan, ExecutorSettings(), tmp_path, robot=robot)
    assert result.status == "unreachable" and "first point" in result.summary["message"]
    assert len(result.log) == 0 and result.reference is None
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["complete"] is True and summary["n_ticks"] == 0
    assert set(SUMMARY_KEYS) <= set(summary) and summary["n_limit_violations"] == 0
    assert len(pd.read_parquet(tmp_path / "log.parquet")) == 0
    assert (tmp_path / "plan.csv").exists()


def test_infeasible_qp_stops_the_arm_and_is_logged(robot, tmp_path, monkeypatch):
    fail_at = 500

    class FailingController(DiffIKController):
        calls = 0

        def step(self, *args, **kwargs):
            FailingController.calls += 1
            if FailingController.calls > fail_at:
                raise QPInfeasibleError("injected: joint bounds have an empty intersection")
            return super().step(*args, **kwargs)

    monkeypatch.setattr(loop_module, "DiffIKController", FailingController)
    result = execute(circle_plan(frequency_hz=1.0, turns=1.0, ease_s=0.25), FAST, tmp_path,
                     robot=robot)
    assert result.status == "qp_infeasible" and "injected" in result.summary["message"]
    assert result.summary["fault"]["tick"] == fail_at
    _assert_stopped_within_limits(result, robot)
    frame = pd.read_parquet(tmp_path / "log.parquet")
    assert frame["qp_status"].iloc[fail_at] == "qp_infeasible"
    assert (frame["qp_status"].iloc[:fail_at] == "ok").all()
    assert (frame["phase"].iloc[fail_at:] == "stop").all()
    # The arm was moving when the fault struck.
    assert np.abs(result.log["dq"][fail_at]).max() > 0.1


def test_bad_inputs_raise_typed_errors(robot):
    with pytest.raises(PlanError, match="Plan"):
        execute(np.zeros((3, 4)), robot=robot)
    with pytest.raises(PlanError, match="NaN"):
        execute(Plan([0.0, 1.0], [[0.4, 0, 0.4], [np.nan, 0, 0.4]]), robot=robot)
    for kwargs in ({"rate_hz": 0.0}, {"kp": -1.0}, {"time_scaling_margin": 1.5},
                   {"ik": {"dt": 0.1}}, {"ik": {"no_such_field": 1}}):
        with pytest.raises(SettingsError):
            ExecutorSettings(**kwargs)
    with pytest.raises(SettingsError, match="solver"):
        execute(_short_plan(), ExecutorSettings(solver="nope"), robot=robot)
    with pytest.raises(SettingsError, match="half_extents"):
        SceneBox.from_dict({"half_extents": [0.1, 0.0, 0.1], "position": [0, 0, 0]})
    with pytest.raises(SettingsError, match="unknown keys"):
        SceneBox.from_dict({"half_extents": [0.1] * 3, "position": [0] * 3, "colour": 1})


# -- logs and files ----------------------------------------------------------------------------


def test_run_folder_contents(circle_run):
    result, out = circle_run
    names = {p.name for p in out.iterdir()}
    assert {"log.parquet", "summary.json", "plan.csv", *PLOT_FILES} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    for name in PLOT_FILES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    frame = pd.read_parquet(out / "log.parquet")
    assert len(frame) == result.summary["n_ticks"] == len(result.log)
    assert set(frame["phase"].unique()) == {"settle", "track", "finish"}
    np.testing.assert_array_equal(frame[["q_1", "q_7"]].to_numpy(), result.log["q"][:, [0, 6]])
    schema = pq.read_schema(out / "log.parquet")
    units = json.loads(schema.metadata[b"units"])
    assert units["tcp_acc_x"] == "m/s^2" and units["q_3"] == "rad" and units["tau_7"] == "N m"
    assert schema.field("t").metadata[b"unit"] == b"s"
    assert json.loads(schema.metadata[b"complete"]) is True
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["complete"] is True
    saved = load_plan(out / "plan.csv")
    np.testing.assert_array_equal(saved.position, result.plan.position)


def test_recorder_rows_fill_the_per_field_arrays(tmp_path):
    rec = RunRecorder(4)
    widths = {f.name: f.width for f in FIELDS}
    assert rec.tick_width == sum(max(widths[name], 1) for name in TICK_FIELDS)
    rng = np.random.default_rng(5)
    rows = rng.normal(size=(2, rec.tick_width))
    for i, row in enumerate(rows):
        rec.write_tick(i, row.tolist())
    rec.q[2] = np.arange(7.0)  # the per-field arrays stay writable views of the same rows
    rec.n = 3
    column = 0
    for name in TICK_FIELDS:
        width = max(widths[name], 1)
        expected = rows[:, column:column + width]
        np.testing.assert_array_equal(rec.arrays[name][:2], expected if widths[name]
                                      else expected[:, 0])
        column += width
    np.testing.assert_array_equal(rec.log()["q"][2], np.arange(7.0))
    path = tmp_path / "log.parquet"
    pq.write_table(rec.log().to_table(), path)
    frame = pd.read_parquet(path)
    np.testing.assert_array_equal(frame["tick_us"], rec.tick_us[:3])
    np.testing.assert_array_equal(frame[[f"dq_{j}" for j in range(1, 8)]], rec.dq[:3])
    with pytest.raises(ValueError, match="values"):
        rec.write_tick(3, [0.0] * (rec.tick_width - 1))
    with pytest.raises(ValueError, match="capacity"):
        rec.write_tick(4, rows[0].tolist())


def test_crash_leaves_a_log_marked_incomplete(robot, tmp_path, monkeypatch):
    original = PandaSim.step

    def crashing_step(self, torques):
        if self.n_steps == 250:
            raise RuntimeError("simulated crash")
        original(self, torques)

    monkeypatch.setattr(PandaSim, "step", crashing_step)
    with pytest.raises(RuntimeError, match="simulated crash"):
        execute(_short_plan(), QUICK, tmp_path, robot=robot)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "crashed" and summary["complete"] is False
    frame = pd.read_parquet(tmp_path / "log.parquet")
    assert len(frame) == 250 == summary["n_ticks"]
    assert json.loads(pq.read_schema(tmp_path / "log.parquet").metadata[b"complete"]) is False


def test_scene_boxes_are_created(robot):
    box = {"half_extents": [0.3, 0.3, 0.02], "position": [0.5, 0.0, -0.02],
           "rgba": [0.5, 0.4, 0.3, 1.0], "collision": True}
    with PandaSim(robot.urdf_path, robot.joint_names, scene=[box]) as sim:
        assert pb.getNumBodies(physicsClientId=sim._cid) == 2
        aabb_min, aabb_max = pb.getAABB(1, physicsClientId=sim._cid)
        np.testing.assert_allclose(aabb_min, [0.2, -0.3, -0.04], atol=0.01)
        np.testing.assert_allclose(aabb_max, [0.8, 0.3, 0.0], atol=0.01)


@pytest.mark.parametrize("collision", [False, True])
def test_scene_boxes_collide_only_when_asked(robot, collision):
    hand, _ = robot.fk(robot.q_neutral)
    box = {"half_extents": [0.05] * 3, "position": list(hand), "collision": collision}
    with PandaSim(robot.urdf_path, robot.joint_names, scene=[box]) as sim:
        sim.reset(robot.q_neutral)
        pb.performCollisionDetection(physicsClientId=sim._cid)
        contacts = pb.getContactPoints(bodyA=sim.body, bodyB=1, physicsClientId=sim._cid)
    assert (len(contacts) > 0) == collision


# -- command line ------------------------------------------------------------------------------


def test_cli_help_documents_every_option(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["track", "--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    for option in ("--out", "--solver", "--rate", "--seed", "--gui", "--no-plots", "--settle",
                   "--max-tracking-error", "--no-time-scaling", "--cartesian-scaling-only",
                   "--noise", "--scene"):
        assert option in text
    parser = cli.build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args([])  # a subcommand is required

    def add_hello(subparsers):
        p = subparsers.add_parser("hello", help="a command registered from outside")
        p.set_defaults(func=lambda args: 7)
        return p

    assert cli.main(["hello"], extra_commands=[add_hello]) == 7


def test_cli_track_writes_a_run_folder(tmp_path, capsys):
    plan_path = tmp_path / "tiny.npz"
    _tiny_plan().to_npz(plan_path)
    out = tmp_path / "run"
    code = cli.main(["track", str(plan_path), "--out", str(out), "--no-plots", "--settle", "0.1",
                     "--rate", "500", "--seed", "4", "--cartesian-scaling-only"])
    assert code == cli.EXIT_OK
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["rate_hz"] == 500.0 and summary["seed"] == 4
    assert "status: ok" in capsys.readouterr().out
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z\n0,0.4,0,0.4\n0,0.4,0,0.4\n")
    assert cli.main(["track", str(bad), "--out", str(tmp_path / "bad")]) == cli.EXIT_BAD_INPUT
    assert "strictly increasing" in capsys.readouterr().err
