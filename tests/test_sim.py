"""The simulated Panda (executor.sim.PandaSim, the ideal plant) against Pinocchio."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from executor.errors import SettingsError, SimulationError
from executor.plant import Plant
from executor.plants import PLANTS, make_plant
from executor.sim import PandaSim, SceneBox


def test_pybullet_and_pinocchio_agree_on_the_tcp(robot):
    """The TCP of Pinocchio's FK against PyBullet's own link kinematics."""
    rng = np.random.default_rng(3)
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        for _ in range(5):
            q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
            sim.reset(q)
            np.testing.assert_allclose(sim.link_position("panda_hand_tcp"), robot.fk(q)[0],
                                       atol=1e-6)
            measured, _ = sim.read()
            np.testing.assert_allclose(measured, q, atol=1e-12)
            as_lists = sim.state()
            assert all(isinstance(x, list) and len(x) == 7 for x in as_lists)
            np.testing.assert_array_equal(as_lists[0], measured)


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


def test_sim_step_takes_lists_returns_the_applied_torques_and_rejects_bad_ones(robot):
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        q, dq = robot.q_neutral, np.zeros(7)
        tau = robot.inverse_dynamics(q, dq, np.linspace(-2.0, 2.0, 7))
        sim.reset(q)
        assert sim.step(tau.tolist()) == tau.tolist()  # the ideal actuator applies the command
        _, from_list = sim.read()
        sim.reset(q)
        sim.step(tau)
        _, from_array = sim.read()
        np.testing.assert_array_equal(from_list, from_array)
        for bad in ([0.0] * 6, [0.0] * 6 + [np.nan], [np.inf] + [0.0] * 6):
            with pytest.raises(SimulationError, match="finite joint torques"):
                sim.step(bad)
        assert sim.n_steps == 2


def test_the_ideal_plant_is_a_plant_and_says_so(robot):
    assert set(PLANTS) >= {"ideal"}
    from executor.settings import ExecutorSettings

    with make_plant(ExecutorSettings(rate_hz=500.0), robot) as plant:
        assert isinstance(plant, Plant) and plant.dt == pytest.approx(2e-3)
        assert plant.description["name"] == "ideal" and plant.description["rate_hz"] == 500.0
        assert not plant.touchable and plant.contacts() == [] and plant.clearance(1.0) is None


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


def test_scene_boxes_are_created(robot):
    box = {"half_extents": [0.3, 0.3, 0.02], "position": [0.5, 0.0, -0.02],
           "rgba": [0.5, 0.4, 0.3, 1.0], "collision": True}
    with PandaSim(robot.urdf_path, robot.joint_names, scene=[box]) as sim:
        assert pb.getNumBodies(physicsClientId=sim._cid) == 2
        aabb_min, aabb_max = pb.getAABB(1, physicsClientId=sim._cid)
        np.testing.assert_allclose(aabb_min, [0.2, -0.3, -0.04], atol=0.01)
        np.testing.assert_allclose(aabb_max, [0.8, 0.3, 0.0], atol=0.01)


@pytest.mark.parametrize("collision", [False, True])
def test_contacts_and_clearance_name_the_link_and_the_body(robot, collision):
    hand, _ = robot.fk(robot.q_neutral)
    box = {"half_extents": [0.05] * 3, "position": list(hand), "collision": collision,
           "name": "cube"}
    with PandaSim(robot.urdf_path, robot.joint_names, scene=[box]) as sim:
        sim.reset(robot.q_neutral)
        pb.performCollisionDetection(physicsClientId=sim._cid)
        contacts = sim.contacts()
        gap = sim.clearance(0.1)
        assert sim.touchable == collision
    assert bool(contacts) == collision and (gap is not None) == collision
    if collision:
        assert {c.body for c in contacts} == {"cube"}
        assert all(c.link.startswith("panda_") for c in contacts)
        assert gap.body == "cube" and gap.distance_m < 0.0  # the hand is inside the cube


def test_clearance_is_the_distance_to_the_box(robot):
    """A box below the hand: the gap PyBullet reports against the geometry, within a mm."""
    q = robot.q_neutral
    hand, _ = robot.fk(q)
    top = hand[2] - 0.08
    box = {"half_extents": [0.04, 0.04, 0.05], "position": [hand[0], hand[1], top - 0.05],
           "collision": True, "name": "slab"}
    with PandaSim(robot.urdf_path, robot.joint_names, scene=[box]) as sim:
        sim.reset(q)
        pb.performCollisionDetection(physicsClientId=sim._cid)
        gap = sim.clearance(0.5)
        # The lowest point of the hand's collision meshes, from PyBullet's bounding boxes.
        hand_links = [j for name, j in sim.link_index.items()
                      if "finger" in name or name == "panda_hand"]
        lowest = min(pb.getAABB(sim.body, j, physicsClientId=sim._cid)[0][2]
                     for j in hand_links)
        assert sim.clearance(0.01) is None
    assert gap is not None and gap.body == "slab" and "finger" in gap.link
    assert gap.distance_m == pytest.approx(lowest - top, abs=5e-3)


def test_scene_box_validation():
    with pytest.raises(SettingsError, match="half_extents"):
        SceneBox.from_dict({"half_extents": [0.1, 0.0, 0.1], "position": [0, 0, 0]})
    with pytest.raises(SettingsError, match="unknown keys"):
        SceneBox.from_dict({"half_extents": [0.1] * 3, "position": [0] * 3, "colour": 1})
    with pytest.raises(SettingsError, match="collision"):
        SceneBox.from_dict({"half_extents": [0.1] * 3, "position": [0] * 3, "collision": 1})
