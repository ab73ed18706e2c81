"""The plants a run can drive, by name (``ExecutorSettings.plant``).

``ideal``
    :class:`executor.sim.PandaSim`: the controller's own URDF in PyBullet, torques applied as
    commanded (plant = model). The reference for verification and for isolating the
    controller.
``panda``
    :class:`executor.plant_panda.PandaPlant`: the identified Panda (generated URDF with the
    identified inertials, optional payload, ``mismatch``), Gaz et al. joint friction, one
    period of delay, libfranka's torque-rate limit and the torque limits (docs/design.md,
    "Executor: the realistic plant"); built as :class:`executor.plant_fused.FusedPandaPlant`,
    its step fused for speed and tested bit-identical.

A plant that differs from the model implements :class:`executor.plant.Plant` and is added to
:data:`PLANTS`; :func:`make_plant` builds it for a run. :func:`controller_model` gives the
controller's model for a run (with the payload when the controller is told of it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from controllers.panda import PandaModel, panda_urdf_path
from executor.disturbance import DISTURBANCE_FRACTION, AccelerationObserver
from executor.plant import Plant
from executor.plant_friction import GazFriction
from executor.plant_fused import FusedPandaPlant
from executor.plant_inertials import SCALED_LINKS, load_payload, plant_urdf
from executor.plant_panda import DELAY_PERIODS, TAU_RATE_MAX, PandaPlant
from executor.sensing import DEFICIT_STEP_STD
from executor.sim import PandaSim

if TYPE_CHECKING:
    from executor.settings import ExecutorSettings

#: Second word of the seed of the ``mismatch`` draw: its own stream, so that adding it changes
#: no other random draw of a run.
MISMATCH_STREAM = 11


def _ideal(settings: ExecutorSettings, robot: PandaModel) -> Plant:
    return PandaSim(robot.urdf_path, robot.joint_names, settings.rate_hz, settings.gui,
                    settings.scene)


def mismatch_factors(scale: float, seed: int) -> tuple[dict[str, float], list[float]]:
    """Seeded factors in ``[1 - scale, 1 + scale]``: one per moving link (mass and inertia
    together) and one per joint's friction amplitude."""
    rng = np.random.default_rng([seed, MISMATCH_STREAM])
    links = rng.uniform(1.0 - scale, 1.0 + scale, len(SCALED_LINKS))
    joints = rng.uniform(1.0 - scale, 1.0 + scale, 7)
    return dict(zip(SCALED_LINKS, links.tolist(), strict=True)), joints.tolist()


def panda_plant(settings: ExecutorSettings, robot: PandaModel,
                cls: type[PandaPlant] = FusedPandaPlant) -> PandaPlant:
    """The ``panda`` preset for a run: the step of ``cls``, by default the fused fast path
    (:class:`executor.plant_fused.FusedPandaPlant`); :class:`~executor.plant_panda.PandaPlant`
    is the plain implementation it is tested bit-identical to."""
    payload = load_payload(settings.payload_mass_kg, settings.payload_com_m)
    mass_scale, friction_scale = (mismatch_factors(settings.mismatch, settings.seed)
                                  if settings.mismatch > 0 else ({}, [1.0] * 7))
    urdf = plant_urdf(panda_urdf_path(), payload=payload, mass_scale=mass_scale)
    parameters = {"payload_mass_kg": settings.payload_mass_kg,
                  "payload_com_m": list(settings.payload_com_m),
                  "payload_known": settings.payload_known, "mismatch": settings.mismatch,
                  "mismatch_mass_factors": mass_scale, "mismatch_friction_factors":
                  friction_scale}
    return cls(urdf, robot.joint_names, robot.limits.tau_max, settings.rate_hz,
               settings.gui, settings.scene, friction=GazFriction(friction_scale),
               parameters=parameters)


#: ``name -> (kp, kd)``: the computed-torque gains a run on the plant takes by default (1/s^2,
#: 1/s), critically damped (docs/design.md, "Executor: gains for the realistic plant").
PLANT_GAINS: dict[str, tuple[float, float]] = {"ideal": (900.0, 60.0), "panda": (2500.0, 100.0)}

#: ``name -> factory(settings, robot)``: a factory reads what it needs from the run's settings
#: (rate, GUI, scene, its own parameters) and the controller's model (URDF, joint names).
PLANTS: dict[str, Callable[[ExecutorSettings, PandaModel], Plant]] = {"ideal": _ideal,
                                                                       "panda": panda_plant}


def make_plant(settings: ExecutorSettings, robot: PandaModel) -> Plant:
    """Build the plant ``settings.plant`` of :data:`PLANTS` for a run.

    Parameters
    ----------
    settings : ExecutorSettings
        The run's settings (``plant``, ``rate_hz``, ``gui``, ``scene``, plant parameters).
    robot : PandaModel
        The controller's model: its URDF and joint order (a plant may load another URDF).

    Raises
    ------
    KeyError
        If ``settings.plant`` is not in :data:`PLANTS` (settings check names before this).
    """
    return PLANTS[settings.plant](settings, robot)


def controller_friction(settings: ExecutorSettings) -> GazFriction | None:
    """The friction the controller compensates: the identified law (unscaled: the controller
    does not know the ``mismatch``) on the ``panda`` plant with ``friction_feedforward``."""
    return GazFriction() if settings.plant == "panda" and settings.friction_feedforward else None


def controller_rate_limit(settings: ExecutorSettings) -> float | None:
    """The torque rate the controller keeps its commands within (N m/s): the interface's on
    the ``panda`` plant (libfranka's), none on the ideal one."""
    return TAU_RATE_MAX if settings.plant == "panda" else None


def controller_observer(settings: ExecutorSettings, robot: PandaModel, dt: float
                        ) -> AccelerationObserver | None:
    """The disturbance observer of the controller (docs/design.md, "Executor: gains for the
    realistic plant"): on the ``panda`` plant, where the model lacks the friction and the
    interface delays by :data:`~executor.plant_panda.DELAY_PERIODS`; none on the ideal plant
    (plant = model: nothing to compensate, the controller kept plain for verification)."""
    if settings.plant != "panda":
        return None
    return AccelerationObserver(dt, DISTURBANCE_FRACTION * robot.limits.tau_max,
                                delay_periods=DELAY_PERIODS)


def controller_deficit_step(settings: ExecutorSettings) -> float | None:
    """The deficit's change per tick the state estimator models (rad/s^2): where the controller
    has an observer (:func:`controller_observer`), the filter carries the deficit as a state
    (:class:`executor.sensing.DeficitKalmanFilter`, docs/design.md, "Executor: brake");
    None elsewhere."""
    return DEFICIT_STEP_STD if settings.plant == "panda" else None


def controller_model(settings: ExecutorSettings, robot: PandaModel | None = None) -> PandaModel:
    """The controller's model for a run: ``robot`` (default example-robot-data's Panda), or,
    when the payload is known to the controller, that URDF with the payload link added (its
    own inertials kept)."""
    payload = load_payload(settings.payload_mass_kg, settings.payload_com_m)
    if payload is None or not settings.payload_known:
        return PandaModel() if robot is None else robot
    source = panda_urdf_path() if robot is None else robot.urdf_path
    return PandaModel(plant_urdf(source, inertials={}, payload=payload))


__all__ = ["MISMATCH_STREAM", "PLANTS", "PLANT_GAINS", "controller_deficit_step",
           "controller_friction", "controller_model",
           "controller_observer", "controller_rate_limit", "make_plant",
           "mismatch_factors", "panda_plant"]
