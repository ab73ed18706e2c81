"""The joint control's fast path against the plain class: bit for bit, tick by tick and over
whole runs on the realistic plant, with and without encoder noise (docs/design.md, "Cost")."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import executor.loop as loop_module
from executor.disturbance import DISTURBANCE_FRACTION, AccelerationObserver
from executor.execution import execute
from executor.joint_control import JointTorqueControl
from executor.joint_control_fused import FusedJointTorqueControl
from executor.plan import load_plan
from executor.plant_friction import GazFriction
from executor.settings import ExecutorSettings
from tests.executor_helpers import CIRCLE, TABLE_TOUCH

DT = 1e-3


def _bits(x) -> bytes:
    """The exact bytes of a float sequence (distinguishes -0.0 from 0.0, equal NaNs equal)."""
    return np.asarray(x, dtype=float).tobytes()


def _state(control: JointTorqueControl) -> tuple:
    obs = control.observer
    observed = () if obs is None else (_bits(obs.z), obs.n_bounded, [_bits(c) for c in obs._sent],
                                       None if obs._dq is None else _bits(obs._dq))
    return (_bits(control.u), _bits(control.sent), control.n_limited, control.n_torque_limited,
            None if control._tau_prev is None else _bits(control._tau_prev), _bits(control.a_max),
            observed)


def _pair(robot, observer: bool, rate: float | None, friction: bool, margins=(0.0, 0.0),
          d_fraction: float = DISTURBANCE_FRACTION):
    def build(cls):
        obs = (AccelerationObserver(DT, d_fraction * robot.limits.tau_max, delay_periods=1)
               if observer else None)
        return cls(robot, 2500.0, 100.0, DT, GazFriction() if friction else None, rate, obs,
                   *margins)
    return build(JointTorqueControl), build(FusedJointTorqueControl)


def _ticks(robot, rng: np.random.Generator, n: int):
    """Random ticks through every limit: references far off (acceleration, jerk, torque
    limits), velocities near and beyond the velocity limit, velocity jumps (deficits the
    observer's bound cuts), a few NaN states."""
    lim = robot.limits
    q0 = robot.q_neutral
    for k in range(n):
        q = q0 + rng.uniform(-0.5, 0.5, 7)
        dq = rng.uniform(-1.05, 1.05, 7) * lim.v_max * rng.choice([0.01, 0.5, 1.0])
        q_ref = q + rng.normal(0.0, rng.choice([1e-5, 1e-3, 0.05]), 7)
        dq_ref = dq + rng.normal(0.0, rng.choice([1e-4, 0.1, 1.0]), 7)
        dq_next = dq_ref + rng.normal(0.0, rng.choice([1e-5, 1e-3, 0.05]), 7)
        state = [q, dq, q_ref, dq_ref, dq_next]
        if k % 97 == 50:
            state[rng.integers(5)][rng.integers(7)] = np.nan
        yield [x.tolist() for x in state]


CONFIGS = {
    "panda preset": dict(observer=True, rate=1000.0, friction=False),
    "panda preset, noise margins": dict(observer=True, rate=1000.0, friction=False,
                                        margins=(1.2, 900.0)),
    "tight observer bound": dict(observer=True, rate=1000.0, friction=False, d_fraction=0.005),
    "observer, no rate limit, friction": dict(observer=True, rate=None, friction=True),
    "ideal preset": dict(observer=False, rate=None, friction=False),
    "rate limit only": dict(observer=False, rate=1000.0, friction=True),
}


@pytest.mark.parametrize("name", CONFIGS)
def test_the_fast_path_is_the_plain_control_bit_for_bit(robot, name):
    plain, fused = _pair(robot, **CONFIGS[name])
    rng = np.random.default_rng(7)
    seen = {"limited": 0, "torque": 0, "bounded": 0}
    for k, tick in enumerate(_ticks(robot, rng, 600)):
        if k % 150 == 149:
            for control in (plain, fused):
                control.reset(None if k % 300 else [0.5] * 7)
        elif k % 100 == 60:
            for control in (plain, fused):
                control.braking(0.8)
        torque_before = plain.n_torque_limited
        bounded_before = 0 if plain.observer is None else plain.observer.n_bounded
        a, b = plain.command(*tick), fused.command(*tick)
        assert (_bits(a[0]), _bits(a[1]), _bits(a[2]), a[3]) == (
            _bits(b[0]), _bits(b[1]), _bits(b[2]), b[3]), k
        assert _state(plain) == _state(fused), k
        seen["limited"] += a[3]
        seen["torque"] += plain.n_torque_limited > torque_before
        seen["bounded"] += plain.observer is not None and plain.observer.n_bounded > bounded_before
    # The random ticks reached the branches compared.
    print(name, seen)
    assert seen["limited"] > 100
    if CONFIGS[name]["rate"] is not None:
        assert seen["torque"] > 10
    if CONFIGS[name]["observer"]:
        assert seen["bounded"] > 10


def test_the_mass_matrix_is_the_plain_one_and_crba_returns_a_fresh_array(robot):
    """The fast path writes the lower triangle into crba's result: that must not be the
    model data's own matrix, and the result must be the plain class's symmetric M."""
    plain, fused = _pair(robot, observer=True, rate=1000.0, friction=False)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = robot.q_neutral + rng.uniform(-1.0, 1.0, 7)
        first = pin.crba(robot.model, robot.data, q)
        assert not np.shares_memory(first, robot.data.M)
        assert not np.shares_memory(first, pin.crba(robot.model, robot.data, q))
        M = fused._inertia(q)
        assert _bits(M) == _bits(plain._inertia(q))
        np.testing.assert_array_equal(M, M.T)
        assert _bits(M) == _bits(np.triu(first) + np.triu(first, 1).T)
        # Independently: column k of M is RNEA's torque for a unit acceleration of joint k
        # less the torque at zero acceleration (RNEA is linear in it).
        zero = np.zeros(7)
        bias = pin.rnea(robot.model, robot.data, q, zero, zero)
        columns = [pin.rnea(robot.model, robot.data, q, zero, e) - bias for e in np.eye(7)]
        np.testing.assert_allclose(M, np.column_stack(columns), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("noise", [0.0, 1e-3])
@pytest.mark.parametrize("plan_path", [CIRCLE, TABLE_TOUCH], ids=["circle", "table_touch"])
def test_panda_runs_are_equal_with_the_plain_control(robot, monkeypatch, plan_path, noise):
    """The loop builds the fast path; the same run with the plain class logs the same arrays,
    bit for bit (timings aside)."""
    assert loop_module.JointTorqueControl is FusedJointTorqueControl
    plan = load_plan(plan_path)
    settings = ExecutorSettings(plant="panda", plots=False, seed=3, measurement_noise_std=noise)
    fast = execute(plan, settings, robot=robot)
    monkeypatch.setattr(loop_module, "JointTorqueControl", JointTorqueControl)
    plain = execute(plan, settings, robot=robot)
    assert fast.summary["status"] == plain.summary["status"]
    assert fast.summary["n_ticks"] == plain.summary["n_ticks"]
    timings = {"qp_solve_us", "tick_us"}
    assert set(fast.log.arrays) == set(plain.log.arrays)
    for name, array in fast.log.arrays.items():
        if name not in timings:
            assert _bits(array) == _bits(plain.log.arrays[name]), name
