"""The joint control's fast path against the plain class, tick by tick and over whole runs on
the realistic plant, with and without encoder noise (docs/design.md, "Cost").

Bit for bit, but where the observer's bound binds: there the fast path's ``M z`` (one RNEA
without gravity) differs from the plain class's ``M @ z`` by rounding, and so does the factor
``z`` is scaled back by; from such a tick on the two agree to :data:`RTOL` (the discrete
outcomes, which joints and ticks are cut and bounded, exactly)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import executor.loop as loop_module
from executor.deficit_sensing import DeficitSensing
from executor.disturbance import DISTURBANCE_FRACTION, AccelerationObserver
from executor.execution import execute
from executor.joint_control import JointTorqueControl
from executor.joint_control_fused import FusedJointTorqueControl
from executor.noise_margin import noise_margins
from executor.plan import load_plan
from executor.plant_friction import GazFriction
from executor.sensing import DEFICIT_STEP_STD, DeficitKalmanFilter
from executor.settings import ExecutorSettings
from tests.executor_helpers import CIRCLE, TABLE_TOUCH

DT = 1e-3
#: Agreement after a tick at which the observer's bound binds, relative to ``|x| + 1``: ``M z``
#: differs by rounding (below 3e-15 relative, measured; 5e-15 on the ticks' outputs), and on
#: ticks the torque limits cut the torque QP's solution moves by the conditioning of ``M``
#: (its constraints) on top: 2.3e-10 measured over these ticks.
RTOL, RTOL_TORQUE_QP = 1e-13, 1e-8


def _bits(x) -> bytes:
    """The exact bytes of a float sequence (distinguishes -0.0 from 0.0, equal NaNs equal)."""
    return np.asarray(x, dtype=float).tobytes()


def _floats(control: JointTorqueControl, out) -> list:
    """The float outputs and state of a tick, for a comparison to a tolerance."""
    obs = control.observer
    return [np.asarray(x, dtype=float) for x in (
        *out[:3], control.u, control.sent,
        [] if control._tau_prev is None else control._tau_prev, control.a_max,
        *(() if obs is None else (obs.z, *obs._sent, [] if obs._dq is None else obs._dq)))]


def _counts(control: JointTorqueControl, out) -> tuple:
    """The discrete outcomes of a tick: exactly equal in both."""
    obs = control.observer
    return (out[3], control.n_limited, control.n_torque_limited, control._tau_prev is None,
            None if obs is None else (obs.n_bounded, len(obs._sent), obs._dq is None))


def _state(control: JointTorqueControl) -> tuple:
    obs = control.observer
    observed = () if obs is None else (_bits(obs.z), obs.n_bounded, [_bits(c) for c in obs._sent],
                                       None if obs._dq is None else _bits(obs._dq))
    return (_bits(control.u), _bits(control.sent), control.n_limited, control.n_torque_limited,
            None if control._tau_prev is None else _bits(control._tau_prev), _bits(control.a_max),
            observed)


def _pair(robot, observer: bool, rate: float | None, friction: bool, margins=(0.0, 0.0),
          d_fraction: float = DISTURBANCE_FRACTION, noise: float = 0.0):
    def build(cls):
        obs = (AccelerationObserver(DT, d_fraction * robot.limits.tau_max, delay_periods=1)
               if observer else None)
        est = None
        if noise:
            # The deficit filter the loop attaches under noise, and its margins: the tracking
            # reserve then runs (built at the reset, as the loop's start does).
            est = DeficitKalmanFilter(noise, 2.0, DT, np.random.default_rng(0),
                                      deficit_step_std=DEFICIT_STEP_STD)
            margins_ = noise_margins(noise, est.gain, obs.time_constant, DT)
        else:
            margins_ = margins
        control = cls(robot, 2500.0, 100.0, DT, GazFriction() if friction else None, rate, obs,
                      *margins_)
        if est is not None:
            DeficitSensing(est, obs, robot.model, robot.data)
            control.reset()
            assert control._tracking is not None
        return control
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
    "panda preset, 3 mrad, tracking reserve": dict(observer=True, rate=1000.0, friction=False,
                                                   noise=3e-3),
    "panda preset, 1 mrad, tracking reserve, friction": dict(observer=True, rate=1000.0,
                                                             friction=True, noise=1e-3),
    "ideal preset": dict(observer=False, rate=None, friction=False),
    "rate limit only": dict(observer=False, rate=1000.0, friction=True),
}


@pytest.mark.parametrize("name", CONFIGS)
def test_the_fast_path_is_the_plain_control(robot, name):
    """Bit for bit until the observer's bound first binds, to :data:`RTOL` from then on."""
    plain, fused = _pair(robot, **CONFIGS[name])
    rng = np.random.default_rng(7)
    seen = {"limited": 0, "torque": 0, "bounded": 0, "reserve exact": 0, "reserve test": 0}
    exact, worst = True, 0.0
    rtol = RTOL if CONFIGS[name]["rate"] is None else RTOL_TORQUE_QP
    for k, tick in enumerate(_ticks(robot, rng, 600)):
        if k % 150 == 149:
            for control in (plain, fused):
                control.reset(None if k % 300 else [0.5] * 7)
        elif k % 100 == 60:
            for control in (plain, fused):
                control.braking(0.8)
        if plain.observer is not None and plain.observer.source is not None:
            # The deficit filter's reading, the same for both (the loop sets it by sensing).
            deficit = (rng.normal(0.0, 2.0, 7) * rng.choice([1.0, 1.0, 300.0])).tolist()
            plain.observer.source.deficit = fused.observer.source.deficit = deficit
        torque_before = plain.n_torque_limited
        bounded_before = 0 if plain.observer is None else plain.observer.n_bounded
        a, b = plain.command(*tick), fused.command(*tick)
        exact = exact and not (plain.observer is not None
                               and plain.observer.n_bounded > bounded_before)
        if exact:
            assert (_bits(a[0]), _bits(a[1]), _bits(a[2]), a[3]) == (
                _bits(b[0]), _bits(b[1]), _bits(b[2]), b[3]), k
            assert _state(plain) == _state(fused), k
        else:
            assert _counts(plain, a) == _counts(fused, b), k
            for x, y in zip(_floats(plain, a), _floats(fused, b), strict=True):
                same = (x == y) | (np.isnan(x) & np.isnan(y))  # infinities, NaNs
                error = np.where(same, 0.0, np.abs(y - x) / (np.abs(x) + 1.0))
                assert np.all(error <= rtol), k
                worst = max(worst, float(np.max(error, initial=0.0)))
        seen["limited"] += a[3]
        if plain._sent_box is None and plain._tracking is not None:
            seen["reserve test"] += plain._tracking_box is not None
            seen["reserve exact"] += plain._brake_bounds is not None
        seen["torque"] += plain.n_torque_limited > torque_before
        seen["bounded"] += plain.observer is not None and plain.observer.n_bounded > bounded_before
    # The random ticks reached the branches compared.
    print(name, seen, "largest difference after a bound:", worst)
    assert seen["limited"] > 100
    if CONFIGS[name]["rate"] is not None:
        assert seen["torque"] > 10
    if CONFIGS[name]["observer"]:
        assert seen["bounded"] > 10
    if CONFIGS[name].get("noise"):
        # The tracking reserve's exact cut (these ticks are far off; its cheap test passes on
        # quiet ticks, compared over the whole noisy runs below).
        assert seen["reserve exact"] > 100


def test_the_compensating_torque_is_the_mass_matrix_times_z(robot):
    """The fast path's ``M(q) z`` (RNEA without gravity at rest) against crba's symmetric
    mass matrix times ``z``, at random configurations and estimates, and columns of M."""
    _, fused = _pair(robot, observer=True, rate=1000.0, friction=False)
    rng = np.random.default_rng(5)
    lim = robot.limits
    for _ in range(200):
        q = rng.uniform(lim.q_min, lim.q_max)
        z = rng.normal(0.0, 10.0, 7) * rng.choice([1e-3, 1.0, 1e3])
        M = fused._inertia(q)
        got = pin.rnea(fused._inertial, fused._inertial_data, q, fused._at_rest, z)
        assert np.max(np.abs(got - M @ z)) <= 1e-14 * np.max(np.abs(M) @ np.abs(z))
        k = rng.integers(7)
        column = pin.rnea(fused._inertial, fused._inertial_data, q, fused._at_rest,
                          np.eye(7)[k])
        np.testing.assert_allclose(column, M[:, k], rtol=1e-13, atol=1e-15)
    # The gravity-free copy is the controller's model but for gravity.
    assert np.linalg.norm(robot.model.gravity.linear) > 9.0
    assert np.linalg.norm(fused._inertial.gravity.linear) == 0.0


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


def test_the_feedforward_is_the_friction_law_bit_for_bit(robot):
    """The fused feedforward (floats around numpy's exp) is GazFriction.torque to the bit, at
    rest, at random and at large velocities, with a scaled law too; another friction class
    keeps its own torque."""
    rng = np.random.default_rng(11)
    for scale in (None, rng.uniform(0.8, 1.2, 7)):
        law = GazFriction(scale)
        fused = FusedJointTorqueControl(robot, 2500.0, 100.0, DT, law, 1000.0)
        velocities = [np.zeros(7), *rng.uniform(-2.6, 2.6, (500, 7)),
                      *rng.uniform(-50.0, 50.0, (50, 7))]
        for dq in velocities:
            got = np.array(fused._feedforward(dq.tolist()))
            want = law.torque(dq)
            assert np.array_equal(got, want), (dq, got - want)

    class Doubled(GazFriction):
        def torque(self, dq):
            return 2.0 * super().torque(dq)

    assert FusedJointTorqueControl(robot, 2500.0, 100.0, DT, Doubled(), 1000.0)._gaz is None
