"""The acceleration-deficit observer: it cancels what the model lacks, within its bound."""

from __future__ import annotations

import numpy as np
import pytest

from executor.disturbance import AccelerationObserver
from executor.joint_control import JointTorqueControl
from executor.plant_friction import GazFriction

DT = 1e-3


def _one_joint(observer, disturbance, inertia, kp=2500.0, kd=100.0, v_ref=0.0, n=3000,
               delay=1):
    """A single joint ``m ddq = m c - tau_d(dq)`` under computed torque ``c = u + z`` with
    ``u = kp (q_ref - q) + kd (v_ref - dq)`` on the ramp ``q_ref = v_ref t``, the command of tick
    ``k`` acting in step ``k + delay`` (semi-implicit Euler, as PyBullet); returns the last
    position error (rad), the last ``z`` and the disturbance's acceleration at the end."""
    q = dq = 0.0
    sent = [0.0] * (delay + 1)
    M = np.array([[inertia]])
    for k in range(n):
        z = observer.update([dq], M)[0] if observer is not None else 0.0
        u = kp * (v_ref * k * DT - q) + kd * (v_ref - dq)
        c = u + z
        if observer is not None:
            observer.sent([c])
        sent = [*sent[1:], c]
        acting = sent[0] if k >= delay else c
        dq += DT * (acting - disturbance(dq) / inertia)
        q += DT * dq
    return v_ref * n * DT - q, z, disturbance(dq) / inertia


def test_a_constant_disturbance_is_estimated_as_the_closed_form_low_pass():
    """With the model exact but for a constant ``w``, the deficit is ``w`` on every tick once
    the history is full, so ``z_k = w (1 - (1 - beta)^(k - D))``."""
    w, tau, delay = 3.0, 0.02, 1
    obs = AccelerationObserver(DT, [100.0], tau, delay)
    beta = DT / (tau + DT)
    dq, c_hist, zs = 0.0, [], []
    for k in range(200):
        zs.append(obs.update([dq], np.eye(1))[0])
        c = 1.0 + zs[-1]  # any command: the deficit does not depend on it
        obs.sent([c])
        c_hist.append(c)
        if k >= delay:
            dq += DT * (c_hist[k - delay] - w)
        else:
            dq += DT * (c - w)
    k = np.arange(200)
    want = np.where(k > delay, w * (1.0 - (1.0 - beta) ** np.maximum(k - delay, 0)), 0.0)
    np.testing.assert_allclose(zs, want, atol=1e-9)


@pytest.mark.parametrize("joint", [4, 6])
def test_gaz_friction_on_one_joint_is_cancelled_in_steady_state(joint):
    """At a constant reference velocity the friction is constant: ``z`` converges to
    ``tau_f(v) / m`` and the tracking error to zero, where computed torque alone keeps the
    closed-form steady error ``tau_f(v) / (m kp)``."""
    law = GazFriction()
    friction = lambda v: float(law.torque(np.full(7, v))[joint])  # noqa: E731
    m, v, kp = 0.01, 0.3, 2500.0
    plain_error, _, w = _one_joint(None, friction, m, kp=kp, v_ref=v)
    assert plain_error == pytest.approx(w / kp, rel=1e-6)
    assert abs(w) > 5.0  # tens of rad/s^2 of "model acceleration": what the clip used to eat
    error, z, w = _one_joint(AccelerationObserver(DT, [1.0], 0.03, 1), friction, m, kp=kp,
                             v_ref=v)
    assert z == pytest.approx(w, rel=1e-6)
    assert abs(error) < 1e-6 * abs(plain_error) + 1e-12


def test_the_bound_holds_for_a_blocked_joint_and_keeps_the_direction():
    """A blocked arm (no acceleration whatever is sent): the deficit grows with ``z`` itself;
    the compensating torque ``M z`` stays within ``d_max`` on every joint, at the bound on one,
    and ``z`` keeps the direction of the unbounded estimate."""
    M = np.array([[2.0, 0.5], [0.5, 0.1]])
    d_max = [1.0, 0.2]
    obs = AccelerationObserver(DT, d_max, 0.01, 1)
    u = [3.0, -1.0]
    for _ in range(2000):
        z = obs.update([0.0, 0.0], M)
        obs.sent([a + b for a, b in zip(u, z, strict=True)])
        torque = M @ np.array(z)
        assert np.all(np.abs(torque) <= np.array(d_max) * (1 + 1e-12))
    assert obs.n_bounded > 0
    assert np.max(np.abs(torque) / d_max) == pytest.approx(1.0, rel=1e-12)
    # Unbounded, z would grow along u (the deficit of a blocked arm is what was sent).
    cos = np.dot(z, u) / (np.linalg.norm(z) * np.linalg.norm(u))
    assert cos > 0.99


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="d_max > 0"):
        AccelerationObserver(DT, [0.0])
    with pytest.raises(ValueError):
        AccelerationObserver(0.0, [1.0])


def _control_with_estimate(robot, z, tau_rate_max=None):
    """Computed torque with an observer whose estimate is ``z`` and stays there (T -> inf)."""
    obs = AccelerationObserver(DT, 1e3 * robot.limits.tau_max, 1e12, 0)
    control = JointTorqueControl(robot, 900.0, 60.0, DT, tau_rate_max=tau_rate_max, observer=obs)
    q = robot.q_neutral
    control.command(q.tolist(), [0.0] * 7, q.tolist(), [0.0] * 7, [0.0] * 7)
    obs.z = list(z)
    return control


def test_the_torque_is_rnea_of_the_command_plus_the_estimate(robot):
    z = np.array([0.5, -0.2, 0.3, 0.1, 4.0, -3.0, 20.0])
    control = _control_with_estimate(robot, z)
    q = robot.q_neutral
    q_ref = q + 1e-4
    dq, dq_ref, dq_next = np.full(7, 0.05), np.full(7, 0.05), np.full(7, 0.051)
    u, tau_cmd, _, limited = control.command(q.tolist(), dq.tolist(), q_ref.tolist(),
                                             dq_ref.tolist(), dq_next.tolist())
    want = (dq_next - dq_ref) / DT + 900.0 * (q_ref - q) + 60.0 * (dq_ref - dq)
    assert not limited
    np.testing.assert_allclose(u, want, rtol=1e-12)  # the clip sees u, not u + z
    z_used = np.asarray(control.observer.z)
    np.testing.assert_allclose(tau_cmd, robot.inverse_dynamics(q, dq, want + z_used),
                               rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(control.sent, want + z_used, rtol=1e-12)


def test_the_torque_bounds_apply_to_the_total_with_the_estimate(robot):
    """An estimate whose torque alone takes joint 7 beyond its rate box: the QP cuts ``u`` so
    that the total torque is within the box."""
    rate = 1000.0
    z = np.zeros(7)
    z[6] = 200.0  # ~1.3 N m on joint 7 at once, the box is 0.98 N m per tick
    control = _control_with_estimate(robot, z, tau_rate_max=rate)
    tau_prev = np.array(control._tau_prev)
    q = robot.q_neutral
    u, tau_cmd, tau, limited = control.command(q.tolist(), [0.0] * 7, q.tolist(), [0.0] * 7,
                                               [0.0] * 7)
    assert limited and control.n_torque_limited == 1
    step = np.abs(np.asarray(tau_cmd) - tau_prev)
    assert np.all(step <= 0.98 * rate * DT * (1 + 1e-6))
    np.testing.assert_allclose(tau_cmd, robot.inverse_dynamics(
        q, np.zeros(7), np.asarray(u) + np.asarray(control.observer.z)), atol=1e-8)
