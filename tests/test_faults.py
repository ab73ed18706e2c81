"""Faults stop the arm within its limits and say why; a run off its plan is not ``ok``."""

from __future__ import annotations

import json
import os
import signal
from dataclasses import replace

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import executor.execution as execution_module
from controllers.diffik_fused import FusedDiffIKController
from controllers.errors import QPError, QPInfeasibleError
from executor.brake import BRAKE_FRACTION, JointBrake
from executor.errors import SimulationError
from executor.execution import execute
from executor.faults import Fault, Watchdog
from executor.noise_margin import estimate_noise_std
from executor.plan import Plan, circle_plan
from executor.sensing import DEFICIT_STEP_STD, deficit_kalman_gain
from executor.settings import ExecutorSettings
from executor.sim import PandaSim
from tests.executor_helpers import (
    FAST,
    QUICK,
    SUMMARY_KEYS,
    TABLE,
    assert_stopped_within_limits,
    descent_plan,
    short_plan,
    two_metre_plan,
)


def test_target_two_metres_away_stops_the_arm(robot, tmp_path):
    # Without the IK check along the plan, the tracking error is what reveals it.
    result = execute(two_metre_plan(), QUICK, tmp_path / "run", robot=robot)
    assert result.status == "unreachable"
    assert "tracking error" in result.summary["message"]
    assert result.summary["fault"]["kind"] == "unreachable"
    assert result.summary["fault"]["tracking_error_m"] > QUICK.max_tracking_error_m
    assert_stopped_within_limits(result)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "unreachable" and summary["complete"] is True
    assert len(pd.read_parquet(tmp_path / "run" / "log.parquet")) == summary["n_ticks"]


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
    assert_stopped_within_limits(result)


def test_unreachable_first_point_never_moves_the_arm(robot, tmp_path):
    plan = Plan([0.0, 1.0], [[2.45, 0.0, 0.45], [2.45, 0.1, 0.45]])
    result = execute(plan, ExecutorSettings(), tmp_path / "run", robot=robot)
    assert result.status == "unreachable" and "first point" in result.summary["message"]
    assert len(result.log) == 0 and result.reference is None
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["complete"] is True and summary["n_ticks"] == 0
    assert set(SUMMARY_KEYS) <= set(summary) and summary["n_limit_violations"] == 0
    assert len(pd.read_parquet(tmp_path / "run" / "log.parquet")) == 0
    assert (tmp_path / "run" / "plan.csv").exists()


@pytest.mark.parametrize("error, kind", [(QPInfeasibleError, "qp_infeasible"),
                                         (QPError, "qp_error")])
def test_a_failing_qp_stops_the_arm_and_is_logged(robot, tmp_path, monkeypatch, error, kind):
    fail_at = 500

    class FailingController(FusedDiffIKController):
        calls = 0

        def command(self, *args, **kwargs):  # what the loop calls
            FailingController.calls += 1
            if FailingController.calls > fail_at:
                raise error("injected: the QP failed")
            return super().command(*args, **kwargs)

    monkeypatch.setattr(execution_module, "FusedDiffIKController", FailingController)
    result = execute(circle_plan(frequency_hz=1.0, turns=1.0, ease_s=0.25), FAST,
                     tmp_path / "run", robot=robot)
    assert result.status == kind and "injected" in result.summary["message"]
    assert result.summary["fault"]["tick"] == fail_at
    assert_stopped_within_limits(result)
    frame = pd.read_parquet(tmp_path / "run" / "log.parquet")
    assert frame["qp_status"].iloc[fail_at] == kind
    assert (frame["qp_status"].iloc[:fail_at] == "ok").all()
    assert (frame["phase"].iloc[fail_at:] == "stop").all()
    # The arm was moving when the fault struck.
    assert np.abs(result.log["dq"][fail_at]).max() > 0.1


def test_a_non_finite_state_ends_the_run_with_a_finite_log(robot, monkeypatch):
    original = PandaSim.state

    def state(self):
        q, dq = original(self)
        return ([np.nan] + q[1:], dq) if self.n_steps == 300 else (q, dq)

    monkeypatch.setattr(PandaSim, "state", state)
    result = execute(short_plan(), QUICK, robot=robot)
    assert result.status == "nan" and result.summary["n_ticks"] == 299
    for name in ("q", "dq", "ddq", "tcp_pos", "tcp_acc", "tracking_error"):
        assert np.all(np.isfinite(result.log[name])), name


def test_a_failing_simulator_step_is_a_fault(robot, monkeypatch):
    original = PandaSim.step

    def step(self, torques):
        if self.n_steps == 200:
            raise SimulationError("injected: the simulator failed")
        return original(self, torques)

    monkeypatch.setattr(PandaSim, "step", step)
    result = execute(short_plan(), QUICK, robot=robot)
    assert result.status == "simulation_error" and result.summary["n_ticks"] == 200


def test_too_fast_plan_without_time_scaling_is_not_ok(robot):
    plan = circle_plan(frequency_hz=2.0, turns=1.0, ease_s=0.25)
    result = execute(plan, replace(FAST, time_scaling=False), robot=robot)
    assert result.status != "ok" and not result.ok
    assert result.summary["time_scaling_binding"] == "off"
    assert "time scaling off" in result.summary["time_scaling_note"]
    assert result.summary["n_limit_violations"] == 0


def test_a_plan_the_shaper_lags_is_deviated_and_says_by_how_much_where_and_why(robot):
    plan = short_plan()
    result = execute(plan, replace(QUICK, time_scaling=False, cartesian_v_max=0.1),
                     robot=robot)
    s = result.summary
    dev = s["deviation"]
    assert s["status"] == "deviated" and not result.ok
    assert dev["max_mm"] > dev["tolerance_mm"] == 1e3 * QUICK.max_deviation_m
    assert "mm from the plan" in s["message"]
    # Where: the worst tick's executed and planned positions, and their distance.
    i = dev["tick"]
    np.testing.assert_allclose(result.log["tcp_pos"][i], dev["tcp_pos_m"])
    assert np.linalg.norm(np.subtract(dev["tcp_pos_m"], dev["plan_pos_m"])) * 1e3 == \
        pytest.approx(dev["max_mm"])
    # Why: time scaling off, the shaper limited (it is most of the distance).
    assert any(c.startswith("time scaling off") for c in dev["causes"])
    assert any(c.startswith("shaping limited") for c in dev["causes"])
    assert dev["shaped_from_plan_mm"] > dev["executed_from_shaped_mm"]
    # A looser tolerance accepts the same run.
    loose = execute(plan, replace(QUICK, time_scaling=False, cartesian_v_max=0.1,
                                  max_deviation_m=1e-3 * dev["max_mm"] + 1e-3), robot=robot)
    assert loose.ok


@pytest.mark.parametrize("noise", [0.0, 3e-3])
def test_descending_into_a_table_is_a_collision_braked_within_limits(robot, noise):
    result = execute(descent_plan(), replace(QUICK, scene=(TABLE,), measurement_noise_std=noise),
                     robot=robot)
    s = result.summary
    assert s["status"] == "collision"
    assert s["fault"]["body"] == "table" and "finger" in s["fault"]["link"]
    assert "table" in s["message"] and s["fault"]["link"] in s["message"]
    # Stopped before touching: no contact force, no impact.
    assert s["fault"]["contact"] is False
    assert_stopped_within_limits(result)
    assert result.log["tcp_pos"][:, 2].min() > TABLE["position"][2] + TABLE["half_extents"][2]


def test_a_visual_only_box_is_no_obstacle(robot):
    visual = dict(TABLE, collision=False)
    result = execute(descent_plan(depth=0.05), replace(QUICK, scene=(visual,)), robot=robot)
    assert result.ok


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_brakes_the_arm_and_the_run_is_written_interrupted(robot, tmp_path,
                                                                    monkeypatch, signum):
    original = PandaSim.step

    def step(self, torques):
        if self.n_steps == 400:
            os.kill(os.getpid(), signum)
        return original(self, torques)

    monkeypatch.setattr(PandaSim, "step", step)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    result = execute(short_plan(), QUICK, tmp_path / "run", robot=robot)
    assert result.status == "interrupted"
    assert signal.Signals(signum).name in result.summary["message"]
    assert_stopped_within_limits(result)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["complete"] is True
    # The handlers are restored afterwards.
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_watchdog_thresholds(robot):
    lim = robot.limits
    f = BRAKE_FRACTION
    dog = Watchdog(lim, max_tracking_error_m=0.02, dt=1e-3, brake_fraction=f)
    p = [0.0, 0.0, 0.0]
    q = (0.5 * (lim.q_min + lim.q_max)).tolist()
    assert dog.check(p, p, q, [0.0] * 7) is None
    assert dog.check(p, [0.0, 0.021, 0.0], q, [0.0] * 7)[0] == "unreachable"
    # Joint 2 moving up at 1 rad/s: a tick, the ramp from +a to -f a at f j, then -f a.
    dq = [0.0] * 7
    dq[1] = v = 1.0
    a, j = lim.a_max[1], lim.j_max[1]
    t_r = (1 + f) * a / (f * j)
    needed = v * 1e-3 + v * t_r + (v + a * t_r) ** 2 / (2 * f * a)
    assert dog.stop_position(1, 0.0, v) == pytest.approx(needed, rel=1e-12)
    near = list(q)
    near[1] = lim.q_max[1] - 0.99 * needed
    kind, message, detail = dog.check(p, p, near, dq)
    assert kind == "joint_limit" and "joint 2" in message and detail["joint"] == 2
    near[1] = lim.q_max[1] - 1.01 * needed
    assert dog.check(p, p, near, dq) is None
    assert dog.check(p, p, near, [-v for v in dq]) is None  # moving away from the limit


@settings(max_examples=60, deadline=None, derandomize=True)
@given(joint=st.integers(0, 6), speed=st.floats(0.05, 1.0), acc=st.floats(-1.0, 1.0))
def test_watchdog_stop_bound_covers_the_brake(robot, joint, speed, acc):
    """The watchdog's stop distance bounds the distance the brake needs at its fraction of the
    limits from any acceleration, a period of latency included (ruckig, independently)."""
    lim = robot.limits
    dt = 1e-3
    dog = Watchdog(lim, 0.02, dt, BRAKE_FRACTION)
    v = speed * lim.v_max[joint]
    a = acc * lim.a_max[joint]
    brake = JointBrake(np.full(7, -1e9), np.full(7, 1e9), lim.a_max, lim.j_max, dt)
    q0, dq0, ddq0 = np.zeros(7), np.zeros(7), np.zeros(7)
    dq0[joint], ddq0[joint] = v, a
    # One period of latency at the current state, then the brake.
    start = v * dt + 0.5 * a * dt * dt
    brake.start(q0 + start, dq0 + a * dt, ddq0)
    assert brake.fraction == BRAKE_FRACTION
    travel = start + max(abs(brake.step()[0][joint]) for _ in range(2000))
    assert travel <= dog.stop_position(joint, 0.0, v) + 1e-12


def _tripped(dog, lim, j, q, v):
    """Whether ``dog`` faults on joint ``j`` alone at ``q``, ``v`` (the others mid-range)."""
    qs = (0.5 * (lim.q_min + lim.q_max)).tolist()
    dqs = [0.0] * 7
    qs[j], dqs[j] = q, v
    p = [0.0, 0.0, 0.0]
    return dog.check(p, p, qs, dqs) is not None


@settings(max_examples=300, deadline=None, derandomize=True)
@given(joint=st.integers(0, 6), pos=st.floats(0.0, 1.0), vel=st.floats(-1.0, 1.0))
def test_the_noise_free_watchdog_is_the_plain_one(robot, joint, pos, vel):
    """With both stds 0 the watchdog is the noise-free one, bit for bit (its stop position and
    every decision), and the decision is the closed form ``q + sign(v) d(v)`` against the
    limits, the ramp's constant part of ``d`` kept from both (computed here independently)."""
    lim = robot.limits
    f, dt = BRAKE_FRACTION, 1e-3
    plain = Watchdog(lim, 0.02, dt, f)
    zero = Watchdog(lim, 0.02, dt, f, 0.0, 0.0)
    q = lim.q_min[joint] + pos * (lim.q_max[joint] - lim.q_min[joint])
    v = vel * lim.v_max[joint]
    assert zero.stop_position(joint, q, v) == plain.stop_position(joint, q, v)
    assert _tripped(zero, lim, joint, q, v) == _tripped(plain, lim, joint, q, v)
    a, jm = lim.a_max[joint], lim.j_max[joint]
    t_r = (1 + f) * a / (f * jm)
    d = abs(v) * dt + abs(v) * t_r + (abs(v) + a * t_r) ** 2 / (2 * f * a)
    slack = (a * t_r) ** 2 / (2 * f * a)
    # q + sign(v) d(v) beyond a limit; d's constant part (the ramp's) is kept from both.
    stop = q + np.sign(v) * (d - slack)
    beyond = not lim.q_min[joint] + slack <= stop <= lim.q_max[joint] - slack
    assert _tripped(plain, lim, joint, q, v) == beyond


@settings(max_examples=200, deadline=None, derandomize=True)
@given(joint=st.integers(0, 6), pos=st.floats(0.0, 1.0), vel=st.floats(-1.0, 1.0),
       std_q=st.floats(0.0, 3e-3), std_v=st.floats(0.0, 0.03))
def test_the_widened_watchdog_trips_on_the_worst_true_state(robot, joint, pos, vel, std_q,
                                                              std_v):
    """Under noise the watchdog faults exactly when the noise-free one faults on some true
    state within ``3 sigma_q``, ``3 sigma_v`` of the estimate (brute force over a grid of that
    box, its corners included); with a margin it trips on every state the plain one trips on."""
    lim = robot.limits
    plain = Watchdog(lim, 0.02, 1e-3, BRAKE_FRACTION)
    dog = Watchdog(lim, 0.02, 1e-3, BRAKE_FRACTION, std_q, std_v)
    mq, mv = 3.0 * std_q, 3.0 * std_v
    q = lim.q_min[joint] + pos * (lim.q_max[joint] - lim.q_min[joint])
    v = vel * lim.v_max[joint]
    any_true = any(_tripped(plain, lim, joint, q + x * mq, v + y * mv)
                   for x in np.linspace(-1, 1, 5) for y in np.linspace(-1, 1, 5))
    assert _tripped(dog, lim, joint, q, v) == any_true
    assert _tripped(dog, lim, joint, q, v) or not _tripped(plain, lim, joint, q, v)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(joint=st.integers(0, 6), speed=st.floats(0.0, 1.0), upper=st.booleans(),
       noise=st.sampled_from([5e-4, 1e-3, 3e-3]))
def test_the_widened_watchdog_lets_through_only_stoppable_true_states(robot, joint, speed,
                                                                      upper, noise):
    """The estimate placed just where the watchdog under the deficit filter's stds lets it
    through toward a limit: from every true state within ``3 sigma`` of it and any
    acceleration, a period of latency then the brake at its fraction (ruckig) stops inside
    the limit; a little closer, it trips."""
    lim = robot.limits
    dt = 1e-3
    gain = deficit_kalman_gain(noise, 2.0, DEFICIT_STEP_STD, dt)
    std_q, std_v = estimate_noise_std(noise, gain, dt)
    dog = Watchdog(lim, 0.02, dt, BRAKE_FRACTION, std_q, std_v)
    sign = 1.0 if upper else -1.0
    limit = lim.q_max[joint] if upper else lim.q_min[joint]
    v = sign * speed * lim.v_max[joint]
    reach = abs(dog.stop_position(joint, 0.0, v if v != 0 else sign * 0.0))
    q_hat = limit - sign * reach * (1.0 + 1e-9)
    assert not _tripped(dog, lim, joint, q_hat, v)
    assert _tripped(dog, lim, joint, limit - sign * reach * (1.0 - 1e-6), v)
    for x in (-3.0, 3.0):
        for y in (-3.0, 0.0, 3.0):
            for acc in (-1.0, 0.0, 1.0):
                q0, v0, a0 = q_hat + x * std_q, v + y * std_v, acc * lim.a_max[joint]
                brake = JointBrake(np.full(7, -1e9), np.full(7, 1e9), lim.a_max, lim.j_max, dt)
                qs, dqs, ddqs = np.zeros(7), np.zeros(7), np.zeros(7)
                qs[joint] = q0 + v0 * dt + 0.5 * a0 * dt * dt
                dqs[joint], ddqs[joint] = v0 + a0 * dt, a0
                brake.start(qs, dqs, ddqs)
                path = [brake.step()[0][joint] for _ in range(2000)]
                far = max(path) if upper else min(path)
                assert sign * (far - limit) <= 1e-12


def test_fault_kinds_are_checked():
    with pytest.raises(ValueError, match="unknown fault"):
        Fault("gremlins", "?", 0)


@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_the_watchdog_sees_the_tcp_of_the_known_state_every_tick(robot, monkeypatch, noise):
    """The loop's one kinematics call (the chain and all frames) gives the watchdog the TCP of
    the state the controller knows, every tick, to the bit of the chain then the TCP frame
    alone (Pinocchio's other path, on data of its own)."""
    seen = []
    check = Watchdog.check

    def spy(self, tcp_pos, shaped_pos, q, dq):
        seen.append((list(tcp_pos), list(q)))
        return check(self, tcp_pos, shaped_pos, q, dq)

    monkeypatch.setattr(Watchdog, "check", spy)
    settings = replace(QUICK, measurement_noise_std=noise, seed=3)
    result = execute(short_plan(), settings, robot=robot)
    assert result.status == "ok" and len(seen) == result.summary["n_ticks"]
    model = robot.model
    data = model.createData()
    q_est, q_true = result.log["q_est"], result.log["q"]
    for i, (tcp, q) in enumerate(seen):
        if i + 1 < len(seen):  # checked after the step: the next row's estimate
            assert q == q_est[i + 1].tolist()
            assert (q != q_true[i + 1].tolist()) == (noise > 0)
        pin.forwardKinematics(model, data, np.array(q))
        placement = pin.updateFramePlacement(model, data, robot.tcp_frame_id)
        assert tcp == placement.translation.tolist()


@pytest.mark.parametrize("std_q, std_v", [(0.0, 0.0), (1e-3, 1e-2)])
def test_the_watchdog_names_the_first_joint_that_cannot_stop(robot, std_q, std_v):
    """Of several joints that could not stop within their limits the fault names the first,
    with its state (each joint alone tested as the closed-form tests above do)."""
    lim = robot.limits
    dog = Watchdog(lim, 0.02, 1e-3, BRAKE_FRACTION, std_q, std_v)
    rng = np.random.default_rng(4)
    p = [0.0, 0.0, 0.0]
    for _ in range(300):
        q = rng.uniform(lim.q_min, lim.q_max).tolist()
        dq = (rng.uniform(-1.0, 1.0, 7) * lim.v_max).tolist()
        beyond = [j for j in range(7) if _tripped(dog, lim, j, q[j], dq[j])]
        fault = dog.check(p, p, q, dq)
        if not beyond:
            assert fault is None
            continue
        j = beyond[0]
        assert fault[0] == "joint_limit" and fault[2] == {"joint": j + 1, "q_rad": q[j],
                                                          "dq_rad_s": dq[j]}
