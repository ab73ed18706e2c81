"""The simulated Franka Panda: PyBullet, headless by default, driven by joint torques.

:class:`PandaSim` is the ideal :class:`~executor.plant.Plant`: its dynamics are the controller's
model (the same URDF), its actuators apply the torque commanded.

Why torque control: the arm is driven by computed torques (``τ = RNEA(q, q̇, q̈_des)``, see
:mod:`executor.loop`) clipped to the Panda's torque limits, so the executed accelerations and
torques are consequences of the rigid-body dynamics and the torque limits, not of a motor that
PyBullet's solver makes follow any command it is given. For that to be consistent with the
Pinocchio model used for the torques:

- the default velocity motors PyBullet puts on every joint are disabled (velocity control with
  zero force), otherwise they act as brakes;
- the URDF's joint damping and PyBullet's default link damping (0.04 linear and angular) are set
  to zero, because Pinocchio's inverse dynamics has neither;
- the fingers are held at the position Pinocchio locks them at (0 m, closed) by a position motor
  within their force limit.

PyBullet has no joint-acceleration readout, so the log takes it from velocity differences.
Contacts with scene boxes marked ``collision`` are read after every step with
``getContactPoints`` (:meth:`PandaSim.contacts`), the gap to them with ``getClosestPoints``
(:meth:`PandaSim.clearance`).
Each simulator owns a private physics client (``physicsClientId`` on every call), so several
can coexist in one process.

Cost of a step (the closed loop runs one per control tick). With no scene object the arm can
touch (self-collision is off in PyBullet by default), the URDF's collision meshes are not
loaded at all: there is nothing to collide with, and their bounding boxes would still be
updated every step (1-2 µs of a ~25 µs step, measured against filtering the collisions out).
The constraint solver's settings were measured and left at PyBullet's defaults:
``numSolverIterations`` 1, 10 or 50, ``enableConeFriction`` 0 or 1 and
``solverResidualThreshold`` 1e-7 or 1e-3 change neither the step time (within 1 µs, the noise)
nor the motion, because without contacts the solver only holds the fingers and, near a limit,
the joints. The finger position motor is kept: leaving the fingers free saves 3-6 µs but lets
the arm's accelerations slide them open (to their 4 cm limit), which the locked Pinocchio model
does not have; pinning them by equal joint limits saves ~1.5 µs and holds them 100 times less
tightly than the motor (1e-6 m against 1e-8 m under a shaken arm).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from executor.errors import SettingsError, SimulationError
from executor.plant import Contact, Plant

FINGER_JOINT_NAMES = ("panda_finger_joint1", "panda_finger_joint2")
# Position the reduced Pinocchio model locks the fingers at (m) and the force holding them (N,
# the URDF's effort limit).
_FINGER_POSITION = 0.0
_FINGER_FORCE = 100.0
GRAVITY = 9.81  # m/s^2, the value Pinocchio's RNEA uses


@dataclass(frozen=True)
class SceneBox:
    """A static box in the scene (a table, an obstacle).

    Parameters
    ----------
    half_extents : tuple of float
        Half sizes along x, y, z (m), each > 0.
    position : tuple of float
        Centre in the base frame (m).
    rgba : tuple of float
        Colour, each in [0, 1].
    name : str
        A label (a scenario's "table", "plate"); not used by the simulation.
    collision : bool
        Whether the arm can touch it. Off by default: scenario objects mark where a tool held at
        the TCP works (a plate to scoop from, a table to touch), and contact forces on the hand
        would be a disturbance the executor was not asked to measure.
    """

    half_extents: tuple[float, float, float]
    position: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    collision: bool = False
    name: str = ""

    @classmethod
    def from_dict(cls, spec: Mapping[str, object]) -> SceneBox:
        """Build a box from a dict: ``half_extents`` and ``position``, optionally ``rgba``,
        ``collision``, ``name`` and ``shape`` (only ``"box"``; scenarios' scenes pass as they are).

        Raises
        ------
        SettingsError
            On a missing or unknown key, a wrong length, a non-finite value, a half extent
            that is not positive or a colour outside [0, 1].
        """
        if not isinstance(spec, Mapping):
            raise SettingsError(f"a scene object must be a dict, got {spec!r}")
        unknown = set(spec) - {"half_extents", "position", "rgba", "collision", "name", "shape"}
        missing = {"half_extents", "position"} - set(spec)
        if unknown or missing:
            raise SettingsError(f"scene box {dict(spec)}: missing keys {sorted(missing)}, "
                                f"unknown keys {sorted(unknown)} (use half_extents, position, "
                                "rgba, collision, name, shape)")
        if spec.get("shape", "box") != "box":
            raise SettingsError(f"scene object {spec.get('name', '')!r}: only boxes are "
                                f"supported, got shape {spec['shape']!r}")
        half = _finite_tuple(spec["half_extents"], 3, "half_extents")
        position = _finite_tuple(spec["position"], 3, "position")
        rgba = _finite_tuple(spec.get("rgba", cls.rgba), 4, "rgba")
        if min(half) <= 0:
            raise SettingsError(f"scene box half_extents must be > 0 m, got {half}")
        if min(rgba) < 0 or max(rgba) > 1:
            raise SettingsError(f"scene box rgba must be in [0, 1], got {rgba}")
        collision = spec.get("collision", False)
        if not isinstance(collision, bool):
            raise SettingsError(f"scene box collision must be true or false, got {collision!r}")
        return cls(half, position, rgba, collision, str(spec.get("name", "")))


class PandaSim(Plant):
    """A Panda in PyBullet, stepped at a fixed rate under joint torque control.

    Parameters
    ----------
    urdf_path : path-like
        The Panda URDF (the same file as the Pinocchio model).
    joint_names : sequence of str
        Arm joints in the controller's order (``panda_joint1`` .. ``panda_joint7``).
    rate_hz : float
        Simulation and control rate (Hz); the time step is ``1 / rate_hz``.
    gui : bool
        Open PyBullet's GUI instead of the headless DIRECT mode.
    scene : sequence of dict or SceneBox
        Static boxes, see :meth:`SceneBox.from_dict`.

    Raises
    ------
    SettingsError
        On a bad rate or scene description.
    SimulationError
        If PyBullet cannot connect or load the URDF, or a joint name is missing.
    """

    def __init__(self, urdf_path: str | Path, joint_names: Sequence[str], rate_hz: float = 1000.0,
                 gui: bool = False, scene: Sequence[Mapping | SceneBox] = ()) -> None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise SettingsError(f"rate_hz must be a positive number, got {rate_hz}")
        boxes = [b if isinstance(b, SceneBox) else SceneBox.from_dict(b) for b in scene]
        self.dt = 1.0 / rate_hz
        self.urdf_path = Path(urdf_path)
        self._cid = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self._cid < 0:
            raise SimulationError("PyBullet could not connect (is another GUI already open?)")
        try:
            self._setup(Path(urdf_path), list(joint_names), gui, boxes)
        except BaseException:
            self.close()
            raise

    def _setup(self, urdf_path: Path, joint_names: list[str], gui: bool,
               boxes: list[SceneBox]) -> None:
        cid = self._cid
        pb.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSubSteps=0,
                                     deterministicOverlappingPairs=1, physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=cid)
        # Visual meshes are only parsed for the GUI: they cost most of the loading time.
        flags = pb.URDF_USE_INERTIA_FROM_FILE | (0 if gui else pb.URDF_IGNORE_VISUAL_SHAPES)
        touchable = self.touchable = any(box.collision for box in boxes)
        if not touchable:
            # Nothing to touch: no collision shapes at all (see the module docstring).
            flags |= pb.URDF_IGNORE_COLLISION_SHAPES
        try:
            self.body = pb.loadURDF(str(urdf_path), useFixedBase=True, flags=flags,
                                    physicsClientId=cid)
        except pb.error as exc:
            raise SimulationError(f"PyBullet could not load {urdf_path}: {exc}") from exc
        by_name = {}
        for j in range(pb.getNumJoints(self.body, physicsClientId=cid)):
            info = pb.getJointInfo(self.body, j, physicsClientId=cid)
            by_name[info[1].decode()] = j
        missing = [n for n in (*joint_names, *FINGER_JOINT_NAMES) if n not in by_name]
        if missing:
            raise SimulationError(f"{urdf_path} has no joints {missing}")
        self.joint_names = joint_names
        self.joint_indices = [by_name[n] for n in joint_names]
        self.finger_indices = [by_name[n] for n in FINGER_JOINT_NAMES]
        self.link_index = {pb.getJointInfo(self.body, j, physicsClientId=cid)[12].decode(): j
                           for j in by_name.values()}
        for link in range(-1, pb.getNumJoints(self.body, physicsClientId=cid)):
            pb.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0,
                              jointDamping=0.0, physicsClientId=cid)
        n = len(self.joint_indices)
        pb.setJointMotorControlArray(self.body, self.joint_indices, pb.VELOCITY_CONTROL,
                                     forces=[0.0] * n, physicsClientId=cid)
        pb.setJointMotorControlArray(self.body, self.finger_indices, pb.POSITION_CONTROL,
                                     targetPositions=[_FINGER_POSITION] * 2,
                                     forces=[_FINGER_FORCE] * 2, physicsClientId=cid)
        self.link_names = {j: name for name, j in self.link_index.items()}
        self.link_names[-1] = pb.getBodyInfo(self.body, physicsClientId=cid)[0].decode()
        self.body_names: dict[int, str] = {}
        for i, box in enumerate(boxes):
            collision = (pb.createCollisionShape(pb.GEOM_BOX, halfExtents=box.half_extents,
                                                 physicsClientId=cid) if box.collision else -1)
            visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=box.half_extents,
                                          rgbaColor=box.rgba, physicsClientId=cid)
            body = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=collision,
                                      baseVisualShapeIndex=visual, basePosition=box.position,
                                      physicsClientId=cid)
            self.body_names[body] = box.name or f"box {i}"
        self._touchable_bodies = [b for b, box in zip(self.body_names, boxes, strict=True)
                                  if box.collision]
        self._n_joints = n
        self.n_steps = 0

    @property
    def description(self) -> dict:
        """The ideal plant: the controller's URDF, torques applied as commanded."""
        return {"name": "ideal", "urdf": self.urdf_path.name, "rate_hz": 1.0 / self.dt}

    # -- state ----------------------------------------------------------------------------------

    def reset(self, q: Sequence[float], dq: Sequence[float] | None = None) -> None:
        """Teleport the arm to ``q`` (rad) with velocity ``dq`` (rad/s, default 0)."""
        dq = np.zeros(len(self.joint_indices)) if dq is None else dq
        cid = self._cid
        for j, qj, vj in zip(self.joint_indices, q, dq, strict=True):
            pb.resetJointState(self.body, j, float(qj), float(vj), physicsClientId=cid)
        for j in self.finger_indices:
            pb.resetJointState(self.body, j, _FINGER_POSITION, 0.0, physicsClientId=cid)

    def state(self) -> tuple[list[float], list[float]]:
        """Joint positions (rad) and velocities (rad/s), each a list of 7 floats."""
        states = pb.getJointStates(self.body, self.joint_indices, physicsClientId=self._cid)
        return [s[0] for s in states], [s[1] for s in states]

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions (rad) and velocities (rad/s), each an array of shape ``(7,)``."""
        q, dq = self.state()
        return np.array(q), np.array(dq)

    def contacts(self) -> list[Contact]:
        """Contacts between the arm and scene bodies after the last step."""
        if not self.touchable:
            return []
        out = []
        for point in pb.getContactPoints(bodyA=self.body, physicsClientId=self._cid):
            body = point[2]
            if body == self.body:
                continue
            out.append(Contact(self.link_names.get(point[3], str(point[3])),
                               self.body_names.get(body, f"body {body}"), float(point[8]),
                               float(point[9])))
        return out

    def clearance(self, max_distance_m: float) -> Contact | None:
        """The closest pair of arm link and collidable box within ``max_distance_m`` (m)."""
        best = None
        for body in self._touchable_bodies:
            for point in pb.getClosestPoints(self.body, body, max_distance_m,
                                             physicsClientId=self._cid):
                if best is None or point[8] < best[8]:
                    best = point
        if best is None:
            return None
        return Contact(self.link_names.get(best[3], str(best[3])),
                       self.body_names.get(best[2], f"body {best[2]}"), float(best[8]), 0.0)

    def link_position(self, link_name: str) -> np.ndarray:
        """World position of a link frame (m), shape ``(3,)``, from PyBullet's kinematics."""
        if link_name not in self.link_index:
            raise SimulationError(f"no link {link_name!r}; links: {sorted(self.link_index)}")
        state = pb.getLinkState(self.body, self.link_index[link_name],
                                computeForwardKinematics=True, physicsClientId=self._cid)
        return np.array(state[4])

    def n_contacts(self) -> int:
        """Number of contact points involving the robot after the last step."""
        return len(pb.getContactPoints(bodyA=self.body, physicsClientId=self._cid))

    # -- actuation ------------------------------------------------------------------------------

    def step(self, torques: np.ndarray | Sequence[float]) -> list[float]:
        """Apply joint torques (N m), shape ``(7,)``, for one time step and advance.

        Parameters
        ----------
        torques : numpy.ndarray or list of float, shape (7,)
            A list is passed to PyBullet as it is (the control loop computes one).

        Returns
        -------
        list of float
            The torques applied: the command (an ideal actuator).

        Raises
        ------
        SimulationError
            If a torque is not finite (PyBullet would propagate it into the state).
        """
        forces = torques.tolist() if isinstance(torques, np.ndarray) else list(torques)
        # NaN or +-inf anywhere makes the sum non-finite (cheaper than np.isfinite on 7 values);
        # only an overflowing sum of finite values needs the element-wise test.
        if len(forces) != self._n_joints or not (math.isfinite(sum(forces))
                                                 or all(map(math.isfinite, forces))):
            raise SimulationError(f"need {self._n_joints} finite joint torques, got {forces} at "
                                  f"step {self.n_steps}")
        pb.setJointMotorControlArray(self.body, self.joint_indices, pb.TORQUE_CONTROL,
                                     forces=forces, physicsClientId=self._cid)
        pb.stepSimulation(physicsClientId=self._cid)
        self.n_steps += 1
        return forces

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if getattr(self, "_cid", -1) >= 0:
            try:
                pb.disconnect(physicsClientId=self._cid)
            except pb.error:
                pass
            self._cid = -1

    def __del__(self) -> None:
        self.close()


def _finite_tuple(value: object, size: int, name: str) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SettingsError(f"scene box {name} must be {size} numbers, got {value!r}") from exc
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise SettingsError(f"scene box {name} must be {size} finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)
