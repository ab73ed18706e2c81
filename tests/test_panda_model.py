"""The Panda model against independent references: PyBullet, the URDF text, finite differences."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from controllers import InvalidConfigurationError, PandaModel, UnreachableTargetError
from controllers.panda_description import panda_urdf_path


@pytest.fixture(scope="module")
def bullet(robot):
    cid = p.connect(p.DIRECT)
    body = p.loadURDF(str(robot.urdf_path), useFixedBase=True,
                      flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
    p.setGravity(0, 0, -9.81, physicsClientId=cid)
    joints = {}
    links = {}
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        info = p.getJointInfo(body, j, physicsClientId=cid)
        joints[info[1].decode()] = (j, info[2])
        links[info[12].decode()] = j
    yield cid, body, joints, links
    p.disconnect(cid)


def random_configurations(robot, rng, n):
    return rng.uniform(robot.limits.q_min, robot.limits.q_max, size=(n, robot.nq))


def test_urdf_path_resolves_and_override_is_checked(tmp_path):
    path = panda_urdf_path()
    assert path.is_file() and path.name == "panda.urdf"
    with pytest.raises(InvalidConfigurationError, match="does not exist"):
        PandaModel(urdf_path=tmp_path / "missing.urdf")
    with pytest.raises(InvalidConfigurationError, match="no frame"):
        PandaModel(tcp_frame="no_such_frame")


def test_model_is_the_7dof_arm_with_tcp(robot):
    assert robot.nq == 7 == robot.model.nv
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert robot.model.frames[robot.tcp_frame_id].name == "panda_hand_tcp"
    assert robot.q_neutral.shape == (7,)
    assert np.all(robot.q_neutral > robot.limits.q_min)
    assert np.all(robot.q_neutral < robot.limits.q_max)


def test_limits_match_urdf_text_and_franka_figures(robot):
    root = ET.parse(robot.urdf_path).getroot()
    lim = robot.limits
    for i, name in enumerate(robot.joint_names):
        joint = root.find(f"joint[@name='{name}']")
        tag = joint.find("limit").attrib
        assert lim.q_min[i] == pytest.approx(float(tag["lower"]))
        assert lim.q_max[i] == pytest.approx(float(tag["upper"]))
        # The URDF carries Franka's velocity and torque limits too: the two sources agree.
        assert lim.v_max[i] == pytest.approx(float(tag["velocity"]))
        assert lim.tau_max[i] == pytest.approx(float(tag["effort"]))
    np.testing.assert_allclose(lim.a_max, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_allclose(lim.j_max, [7500, 3750, 5000, 6250, 7500, 10000, 10000])
    assert (lim.cartesian_v_max, lim.cartesian_a_max, lim.cartesian_j_max) == (1.7, 13.0, 6500.0)
    with pytest.raises(ValueError):
        lim.q_max[0] = 0.0  # shared limits are read-only


def test_fk_matches_pybullet(robot, bullet):
    cid, body, joints, links = bullet
    rng = np.random.default_rng(0)
    for q in random_configurations(robot, rng, 25):
        for name, qi in zip(robot.joint_names, q, strict=True):
            p.resetJointState(body, joints[name][0], qi, physicsClientId=cid)
        # PyBullet keeps the fixed TCP joint as a link whose frame is the TCP frame.
        state = p.getLinkState(body, links["panda_hand_tcp"], computeForwardKinematics=True,
                               physicsClientId=cid)
        pos, rot = robot.fk(q)
        np.testing.assert_allclose(pos, state[4], atol=1e-6)
        R_bullet = np.reshape(p.getMatrixFromQuaternion(state[5]), (3, 3))
        np.testing.assert_allclose(rot, R_bullet, atol=1e-6)


def test_inverse_dynamics_matches_pybullet(robot, bullet):
    cid, body, joints, _ = bullet
    movable = sorted((j for j, kind in joints.values() if kind != p.JOINT_FIXED))
    assert len(movable) == 9  # fingers included, locked at 0 in our model
    rng = np.random.default_rng(1)
    for q in random_configurations(robot, rng, 10):
        dq, ddq = rng.normal(size=(2, 7))
        pad = [0.0, 0.0]
        tau_bullet = p.calculateInverseDynamics(body, list(q) + pad, list(dq) + pad,
                                                list(ddq) + pad, physicsClientId=cid)
        np.testing.assert_allclose(robot.inverse_dynamics(q, dq, ddq), tau_bullet[:7],
                                   atol=1e-6)


def test_jacobian_matches_finite_differences(robot):
    rng = np.random.default_rng(2)
    h = 1e-6
    for q in random_configurations(robot, rng, 5):
        J = robot.jacobian(q)
        J_fd = np.empty((6, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = h
            (p_plus, R_plus), (p_minus, R_minus) = robot.fk(q + dq), robot.fk(q - dq)
            J_fd[:3, i] = (p_plus - p_minus) / (2 * h)
            # World-frame angular velocity: log3(R(q + h) R(q - h)^T) / 2h.
            J_fd[3:, i] = pin.log3(R_plus @ R_minus.T) / (2 * h)
        np.testing.assert_allclose(J, J_fd, atol=1e-6)
        dq = rng.normal(size=7)
        np.testing.assert_allclose(robot.tcp_velocity(q, dq), J_fd[:3] @ dq, atol=1e-5)


def test_tcp_acceleration_is_second_derivative_of_position(robot):
    rng = np.random.default_rng(3)
    h = 1e-4
    for q in random_configurations(robot, rng, 5):
        dq, ddq = rng.normal(size=(2, 7))

        def path(t, q=q, dq=dq, ddq=ddq):
            return robot.fk(q + dq * t + 0.5 * ddq * t * t)[0]

        fd = (path(h) - 2 * path(0.0) + path(-h)) / (h * h)
        np.testing.assert_allclose(robot.tcp_acceleration(q, dq, ddq), fd, atol=1e-4)


def test_ik_reaches_reachable_poses_within_limits(robot):
    rng = np.random.default_rng(4)
    for _ in range(5):
        q_true = np.clip(robot.q_neutral + rng.normal(scale=0.3, size=7), robot.limits.q_min,
                         robot.limits.q_max)
        pos, rot = robot.fk(q_true)
        q = robot.ik(pos, rot)
        assert np.all(q >= robot.limits.q_min) and np.all(q <= robot.limits.q_max)
        pos_ik, rot_ik = robot.fk(q)
        np.testing.assert_allclose(pos_ik, pos, atol=1e-6)
        assert np.linalg.norm(pin.log3(rot @ rot_ik.T)) < 1e-6
    # Position only: the orientation is free.
    target = robot.fk(robot.q_neutral)[0] + [0.1, -0.1, 0.05]
    np.testing.assert_allclose(robot.fk(robot.ik(target))[0], target, atol=1e-6)


def test_ik_unreachable_reports_remaining_error_in_mm(robot):
    with pytest.raises(UnreachableTargetError, match=r"\d+\.\d+ mm"):
        robot.ik([2.0, 0.0, 0.5], max_iter=50)


@pytest.mark.parametrize("bad", [np.full(7, np.nan), np.zeros(6), np.zeros((7, 1)), "abc",
                                 [0, 0, 0, math.inf, 0, 0, 0]])
def test_bad_configurations_raise(robot, bad):
    for fn in (robot.fk, robot.jacobian):
        with pytest.raises(InvalidConfigurationError):
            fn(bad)
    with pytest.raises(InvalidConfigurationError):
        robot.inverse_dynamics(bad, np.zeros(7), np.zeros(7))
    with pytest.raises(InvalidConfigurationError):
        robot.tcp_acceleration(np.zeros(7), bad, np.zeros(7))


def test_ik_rejects_bad_targets(robot):
    with pytest.raises(InvalidConfigurationError):
        robot.ik([np.nan, 0.0, 0.5])
    with pytest.raises(InvalidConfigurationError, match="rotation"):
        robot.ik([0.4, 0.0, 0.5], rotation=2 * np.eye(3))


def test_the_spd_solve_is_scipys_bit_for_bit():
    """The IK's damped normal equations (J J^T + lam I) x = e, n = 3 and 6, lam 1e-9..1e3."""
    import scipy.linalg

    from controllers.panda import solve_spd

    rng = np.random.default_rng(8)
    for n in (3, 6):
        for _ in range(2000):
            J = rng.normal(size=(n, 7)) * rng.uniform(0.01, 2.0)
            a = J @ J.T + 10.0 ** rng.uniform(-9, 3) * np.eye(n)
            b = rng.normal(size=n) * 10.0 ** rng.uniform(-8, 0)
            np.testing.assert_array_equal(solve_spd(a, b),
                                          scipy.linalg.solve(a, b, assume_a="pos"))
    with pytest.raises(np.linalg.LinAlgError):  # not positive definite: scipy's error
        solve_spd(-np.eye(3), np.ones(3))


def test_ik_along_a_path_is_unchanged_by_the_lapack_solve(robot, monkeypatch):
    """Warm-started IK along a curve (as the time scaling runs it), against scipy's solve."""
    import scipy.linalg

    import controllers.panda as panda

    t = np.linspace(0.0, 1.0, 60)
    path = np.array([0.45, 0.0, 0.45]) + 0.1 * np.stack(
        [np.sin(2 * np.pi * t), np.cos(2 * np.pi * t) - 1.0, 0.5 * t], axis=1)
    q0 = robot.ik(path[0])
    R = robot.fk(q0)[1]

    def solve_path():
        qs, q = [], q0
        for p_ in path[1:]:
            q = robot.ik(p_, R, q0=q, tol=1e-7)
            qs.append(q)
        return np.array(qs)

    fast = solve_path()
    monkeypatch.setattr(panda, "solve_spd",
                        lambda a, b: scipy.linalg.solve(a, b, assume_a="pos"))
    np.testing.assert_array_equal(solve_path(), fast)


def test_the_rotation_check_decides_as_numpy_allclose():
    """Near-rotations perturbed around the tolerance, and reflections, against NumPy."""
    from scipy.spatial.transform import Rotation

    from controllers.panda import is_rotation

    rng = np.random.default_rng(9)
    rotations = Rotation.random(3000, random_state=10).as_matrix()
    decided = {True: 0, False: 0}
    for R in rotations:
        M = R + rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-8, -4)
        if rng.uniform() < 0.2:
            M = -M  # a reflection (det < 0) whatever its orthogonality
        residual = np.abs(M.T @ M - np.eye(3)) - (1e-6 + 1e-5 * np.eye(3))
        if np.min(np.abs(residual)) < 1e-12:
            continue  # on the boundary itself rounding may decide either way
        expected = bool(np.allclose(M.T @ M, np.eye(3), atol=1e-6) and np.linalg.det(M) > 0)
        assert is_rotation(M.tolist()) is expected
        decided[expected] += 1
    assert min(decided.values()) > 300  # both outcomes well represented
