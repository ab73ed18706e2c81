"""The realistic plant's parts (executor.plant_inertials, plant_friction, plant_panda), each
against an independent evaluation: the generated URDF read back by PyBullet and Pinocchio, the
friction law re-typed from the publication, the actuation interface step by step, gravity
differences in closed form."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest
from scipy.special import expit

from controllers.panda import PandaModel, panda_urdf_path
from executor.errors import SettingsError, SimulationError
from executor.plant_friction import GazFriction
from executor.plant_inertials import (
    IDENTIFIED_INERTIALS,
    SCALED_LINKS,
    Inertial,
    Payload,
    is_physical,
    plant_urdf,
)
from executor.plant_panda import TAU_RATE_MAX
from executor.plants import controller_model, make_plant, mismatch_factors
from executor.settings import ExecutorSettings
from executor.sim import GRAVITY

# Gaz et al., RA-L 2019, friction parameters (A, phi, alpha per joint), typed again from the
# authors' published table so that a slip in the module's copy fails here.
PUBLISHED = np.array([
    [0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489],
    [0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526],
    [5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336]])


def test_every_identified_tensor_is_physical():
    for name, inertial in IDENTIFIED_INERTIALS.items():
        assert is_physical(inertial), name
    # The check can fail: a negative diagonal (as in some public conversions) and a tensor
    # breaking the triangle inequality are refused.
    assert not is_physical(Inertial(1.0, (0, 0, 0), (-0.01, 0.02, 0.02, 0, 0, 0)))
    assert not is_physical(Inertial(1.0, (0, 0, 0), (0.01, 0.01, 0.05, 0, 0, 0)))


def _pybullet_dynamics(urdf):
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE
                           | pb.URDF_IGNORE_VISUAL_SHAPES | pb.URDF_IGNORE_COLLISION_SHAPES,
                           physicsClientId=cid)
        out = {}
        for j in range(pb.getNumJoints(body, physicsClientId=cid)):
            name = pb.getJointInfo(body, j, physicsClientId=cid)[12].decode()
            info = pb.getDynamicsInfo(body, j, physicsClientId=cid)
            out[name] = (info[0], np.array(info[2]), np.array(info[3]))
        return out
    finally:
        pb.disconnect(physicsClientId=cid)


def test_the_generated_urdf_carries_the_identified_values_through_pybullet():
    scale = {"panda_link3": 1.2, "panda_link6": 0.9}
    dyn = _pybullet_dynamics(plant_urdf(panda_urdf_path(), mass_scale=scale,
                                        payload=Payload(0.3, (0.0, 0.0, 0.12))))
    for name in SCALED_LINKS:
        ident, f = IDENTIFIED_INERTIALS[name], scale.get(name, 1.0)
        mass, diag, com = dyn[name]
        assert mass == pytest.approx(f * ident.mass, rel=1e-9)
        np.testing.assert_allclose(com, ident.com, atol=1e-9)
        # PyBullet keeps the principal moments (its inertial frame is rotated onto them).
        np.testing.assert_allclose(np.sort(diag), np.sort(np.linalg.eigvalsh(f * ident.tensor())),
                                   rtol=1e-6, atol=1e-12)
    assert dyn["payload"][0] == pytest.approx(0.3)


def test_the_generated_urdf_carries_the_identified_values_through_pinocchio(robot):
    full = pin.buildModelFromUrdf(str(plant_urdf(panda_urdf_path())))
    for i in range(1, 7):  # links 1..6 are alone on their joints
        ident, inertia = IDENTIFIED_INERTIALS[f"panda_link{i}"], full.inertias[i]
        assert inertia.mass == pytest.approx(ident.mass, rel=1e-12)
        np.testing.assert_allclose(inertia.lever, ident.com, atol=1e-12)
        np.testing.assert_allclose(inertia.inertia, ident.tensor(), atol=1e-12)
    # The finding stated in docs/design.md: example-robot-data's URDF (the controller's model)
    # carries the same identified inertials, so the rigid-body part does not differ. If a new
    # version of that file changes them, this fails and the note must be revisited.
    model = pin.buildModelFromUrdf(str(panda_urdf_path()))
    for i in range(1, 8):
        assert model.inertias[i].isApprox(full.inertias[i], 1e-9)


def test_friction_is_the_published_law_at_sampled_velocities():
    a, phi, alpha = PUBLISHED
    friction = GazFriction()
    rng = np.random.default_rng(11)
    for dq in [np.zeros(7), *rng.uniform(-2.5, 2.5, (20, 7))]:
        law = a * (expit(alpha * (dq + phi)) - expit(alpha * phi))
        np.testing.assert_allclose(friction.torque(dq), law, rtol=1e-12, atol=1e-15)
    assert np.all(friction.torque(np.full(7, 2.0)) > 0) and np.all(
        friction.torque(np.full(7, -2.0)) < 0)  # it opposes motion
    dq = rng.uniform(-2.5, 2.5, 7)
    np.testing.assert_allclose(friction.torque_list(dq.tolist()), friction.torque(dq),
                               rtol=1e-13, atol=1e-15)  # the loop's fast path
    np.testing.assert_allclose(GazFriction(np.full(7, 1.1)).torque(np.ones(7)),
                               1.1 * friction.torque(np.ones(7)))


def test_the_plant_subtracts_the_friction_every_step(robot):
    """One step: PyBullet's new velocity is Pinocchio's forward dynamics under the motor torque
    minus the law's friction at the old velocity (semi-implicit Euler)."""
    rng = np.random.default_rng(5)
    with make_plant(ExecutorSettings(plant="panda"), robot) as plant:
        for _ in range(3):
            q = rng.uniform(robot.limits.q_min + 0.3, robot.limits.q_max - 0.3)
            dq = rng.uniform(-1.0, 1.0, 7)
            plant.reset(q, dq)
            tau = pin.rnea(robot.model, robot.data, q, dq, np.zeros(7))
            acted = plant.step(tau)  # the first command after a reset acts at once
            np.testing.assert_allclose(acted, tau)
            expected = pin.aba(robot.model, robot.data, q, dq, tau - GazFriction().torque(dq))
            _, dq1 = plant.read()
            np.testing.assert_allclose((dq1 - dq) / plant.dt, expected, atol=2e-3)


def test_commands_act_one_period_late_and_within_the_rate_and_torque_limits(robot):
    with make_plant(ExecutorSettings(plant="panda"), robot) as plant:
        plant.reset(robot.q_neutral)
        dt, step = plant.dt, TAU_RATE_MAX * plant.dt
        assert step == pytest.approx(1.0)  # libfranka: 1000 N m/s at 1 kHz
        zero, big = np.zeros(7), np.full(7, 30.0)
        np.testing.assert_allclose(plant.step(zero), zero)
        np.testing.assert_allclose(plant.step(big), zero)  # in flight for one period
        acted = [np.array(plant.step(big)) for _ in range(40)]
        np.testing.assert_allclose(acted[0], np.full(7, step))
        np.testing.assert_allclose(acted[9], np.full(7, 10 * step))
        np.testing.assert_allclose(acted[-1], [30, 30, 30, 30, 12, 12, 12])  # torque limits
        rates = np.abs(np.diff(np.array([zero, zero, *acted]), axis=0)) / dt
        assert rates.max() <= TAU_RATE_MAX * (1 + 1e-9)
        with pytest.raises(SimulationError, match="finite"):
            plant.step([np.nan] * 7)


def _gravity(model: PandaModel, q):
    return pin.computeGeneralizedGravity(model.model, model.data, q)


def test_gravity_differs_by_the_payloads_closed_form_torque(robot):
    """g_plant(q) - g_model(q) = J_p(q)^T m g e_z, J_p the Jacobian of the payload's point."""
    payload = Payload(0.4, (0.02, -0.01, 0.12))
    plant_model = PandaModel(plant_urdf(panda_urdf_path(), payload=payload))
    hand = robot.model.getFrameId("panda_hand")
    rng = np.random.default_rng(2)
    for _ in range(4):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        pin.computeJointJacobians(robot.model, robot.data, q)
        jac = pin.getFrameJacobian(robot.model, robot.data, hand, pin.LOCAL)
        # Velocity of the payload point in the hand frame: v + w x r, then rotated to world.
        r = np.array(payload.com_m)
        j_point = robot.data.oMf[hand].rotation @ (jac[:3] - pin.skew(r) @ jac[3:])
        expected = j_point.T @ np.array([0.0, 0.0, payload.mass_kg * GRAVITY])
        np.testing.assert_allclose(_gravity(plant_model, q) - _gravity(robot, q), expected,
                                   atol=1e-9)


def test_gravity_differs_by_the_mismatchs_closed_form_torque(robot):
    """Scaling a link's mass by f adds (f - 1) m J_c^T g e_z (J_c: its CoM's Jacobian)."""
    factors, _ = mismatch_factors(0.2, seed=4)
    plant_model = PandaModel(plant_urdf(panda_urdf_path(), mass_scale=factors))
    rng = np.random.default_rng(9)
    for _ in range(3):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        pin.computeJointJacobians(robot.model, robot.data, q)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        expected = np.zeros(7)
        for name, f in factors.items():
            ident = IDENTIFIED_INERTIALS[name]
            frame = robot.model.getFrameId(name)
            jac = pin.getFrameJacobian(robot.model, robot.data, frame, pin.LOCAL)
            j_com = robot.data.oMf[frame].rotation @ (jac[:3] - pin.skew(np.array(ident.com))
                                                      @ jac[3:])
            expected += (f - 1.0) * ident.mass * GRAVITY * j_com[2]
        np.testing.assert_allclose(_gravity(plant_model, q) - _gravity(robot, q), expected,
                                   atol=1e-9)


def test_mismatch_is_seeded_and_bounded():
    a, b = mismatch_factors(0.1, 3), mismatch_factors(0.1, 3)
    assert a == b and a != mismatch_factors(0.1, 4)
    values = [*a[0].values(), *a[1]]
    assert len(values) == 14 and all(0.9 <= v <= 1.1 for v in values)


def test_the_plants_parameters_are_described(robot):
    settings = ExecutorSettings(plant="panda", mismatch=0.1, payload_mass_kg=0.2, seed=1)
    with make_plant(settings, robot) as plant:
        d = plant.description
    assert d["name"] == "panda" and d["tau_rate_max_nm_s"] == 1000.0 and d["delay_periods"] == 1
    assert d["payload_mass_kg"] == 0.2 and d["mismatch"] == 0.1
    assert d["mismatch_friction_factors"] == mismatch_factors(0.1, 1)[1]
    assert d["friction"]["A_nm"][3] == pytest.approx(1.2794 * d["mismatch_friction_factors"][3])


def test_a_known_payload_is_in_the_controllers_model(robot):
    known = ExecutorSettings(plant="panda", payload_mass_kg=0.5, payload_known=True)
    unknown = ExecutorSettings(plant="panda", payload_mass_kg=0.5)
    mass = lambda m: sum(i.mass for i in m.model.inertias)  # noqa: E731
    assert mass(controller_model(known, robot)) == pytest.approx(mass(robot) + 0.5)
    assert controller_model(unknown, robot) is robot


@pytest.mark.parametrize("kwargs, match", [
    ({"plant": "ideal", "mismatch": 0.1}, "need plant='panda'"),
    ({"plant": "panda", "mismatch": 0.9}, "mismatch"),
    ({"plant": "panda", "payload_mass_kg": 5.0}, "payload_mass_kg"),
    ({"plant": "panda", "payload_com_m": (0, 0, 2.0)}, "payload_com_m"),
    ({"plant": "panda", "payload_com_m": (0, 0)}, "payload_com_m"),
    ({"plant": "panda", "payload_known": "yes"}, "payload_known"),
])
def test_bad_plant_settings_are_refused(kwargs, match):
    with pytest.raises(SettingsError, match=match):
        ExecutorSettings(**kwargs)
