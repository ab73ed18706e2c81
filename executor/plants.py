"""The plants a run can drive, by name (``ExecutorSettings.plant``).

``ideal``
    :class:`executor.sim.PandaSim`: the controller's own URDF in PyBullet, torques applied as
    commanded (plant = model). The reference for verification and for isolating the
    controller.

A plant that differs from the model implements :class:`executor.plant.Plant` and is added to
:data:`PLANTS`; :func:`make_plant` builds it for a run.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from executor.plant import Plant
from executor.sim import PandaSim

if TYPE_CHECKING:
    from controllers.panda import PandaModel
    from executor.settings import ExecutorSettings


def _ideal(settings: ExecutorSettings, robot: PandaModel) -> Plant:
    return PandaSim(robot.urdf_path, robot.joint_names, settings.rate_hz, settings.gui,
                    settings.scene)


#: ``name -> factory(settings, robot)``: a factory reads what it needs from the run's settings
#: (rate, GUI, scene, its own parameters) and the controller's model (URDF, joint names).
PLANTS: dict[str, Callable[[ExecutorSettings, PandaModel], Plant]] = {"ideal": _ideal}


def make_plant(settings: ExecutorSettings, robot: PandaModel) -> Plant:
    """Build the plant ``settings.plant`` of :data:`PLANTS` for a run.

    Parameters
    ----------
    settings : ExecutorSettings
        The run's settings (``plant``, ``rate_hz``, ``gui``, ``scene``).
    robot : PandaModel
        The controller's model: its URDF and joint order (a plant may load another URDF).

    Raises
    ------
    KeyError
        If ``settings.plant`` is not in :data:`PLANTS` (settings check names before this).
    """
    return PLANTS[settings.plant](settings, robot)


__all__ = ["PLANTS", "make_plant"]
