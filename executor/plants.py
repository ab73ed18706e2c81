"""The plants a run can drive, by name (``ExecutorSettings.plant``).

``ideal``
    :class:`executor.sim.PandaSim`: the controller's own URDF in PyBullet, torques applied as
    commanded (plant = model). The reference for verification and for isolating the
    controller.

A plant that differs from the model implements :class:`executor.plant.Plant` and is added to
:data:`PLANTS`; :func:`make_plant` builds it for a run.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from executor.plant import Plant
from executor.sim import PandaSim


def _ideal(urdf_path: Path, joint_names: Sequence[str], rate_hz: float, gui: bool,
           scene: Sequence[Mapping[str, Any]]) -> Plant:
    return PandaSim(urdf_path, joint_names, rate_hz, gui, scene)


#: ``name -> factory(urdf_path, joint_names, rate_hz, gui, scene)``.
PLANTS: dict[str, Callable[..., Plant]] = {"ideal": _ideal}


def make_plant(name: str, urdf_path: Path, joint_names: Sequence[str], rate_hz: float,
               gui: bool = False, scene: Sequence[Mapping[str, Any]] = ()) -> Plant:
    """Build the plant ``name`` of :data:`PLANTS`.

    Parameters
    ----------
    name : str
    urdf_path : pathlib.Path
        The controller's URDF (a plant may load another).
    joint_names : sequence of str
        Arm joints in the controller's order.
    rate_hz : float
        Step rate (Hz).
    gui : bool
        Show the simulator's GUI.
    scene : sequence of dict
        Static boxes (:class:`executor.sim.SceneBox`).

    Raises
    ------
    KeyError
        If ``name`` is not in :data:`PLANTS` (settings check names before this).
    """
    return PLANTS[name](urdf_path, joint_names, rate_hz, gui, scene)


__all__ = ["PLANTS", "make_plant"]
