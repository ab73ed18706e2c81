"""Many executions in one process sharing what does not depend on the plan (RolloutSession).

:func:`executor.execution.execute` builds everything a run needs and tears it down afterwards:
the controller's model (unless given one), and the plant (a PyBullet client connected, the
plant's URDF located or generated and loaded, its joints configured). For a batch of rollouts of
the same plant (an experiment's REPS updates, the batch runner's worker processes) that set-up
is the same every time. A :class:`RolloutSession` keeps the model and the last plant and hands
the plant to the next execution whose plant settings are equal (:func:`plant_key`), reset:

- the arm is placed by the control loop's own start (:meth:`executor.plant.Plant.reset`: joint
  positions and velocities, the fingers, and for the realistic plant its interface history: no
  command in flight, no torque acting);
- the step counter and the last friction torque are cleared here, so a reused plant is
  indistinguishable from a new one (both only ever reported, never fed back).

Everything else of a run (reference, time scaling, shaper, controller, estimator, joint control,
brake, watchdog, recorder) is built anew by :func:`~executor.execution.execute` as before: those
hold per-run state. A plant whose execution raised is closed and dropped, not reused. The GUI
plant and a plant with touchable scene bodies are never kept (:func:`plant_key`).

Equality with the plain path is tested on whole runs, bit for bit, a run after a faulted one
included (``tests/test_reuse.py``); docs/design.md ("Executor: rollouts that reuse their
simulator") has the measurements.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from controllers.panda import PandaModel
from executor.execution import ExecutionResult, execute
from executor.plan import Plan
from executor.plant import Plant
from executor.plants import make_plant
from executor.runfolder import RunFolder
from executor.settings import ExecutorSettings


def plant_key(settings: ExecutorSettings, robot: PandaModel) -> tuple | None:
    """What the plant of a run is built from (:func:`executor.plants.make_plant`), or None for
    a plant that is not kept: the GUI's, and one with a scene body the arm can touch (Bullet
    keeps its contact points from step to step, with their impulses: state a reset does not
    clear, so such a plant is built for every run as before).

    Two runs with equal keys get equal plants: the preset, the rate, the scene, the payload,
    the controller's URDF and joints, and the ``mismatch`` with the seed that draws its
    factors (only when there is a mismatch: without one the seed does not enter the plant).
    """
    if settings.gui or any(box.get("collision", False) if isinstance(box, dict)
                           else getattr(box, "collision", False) for box in settings.scene):
        return None
    scene = repr(settings.scene)
    mismatch_seed = settings.seed if settings.mismatch > 0 else None
    return (settings.plant, float(settings.rate_hz), scene, float(settings.payload_mass_kg),
            tuple(float(x) for x in settings.payload_com_m), float(settings.mismatch),
            mismatch_seed, str(robot.urdf_path), tuple(robot.joint_names))


class RolloutSession:
    """Executes plans like :func:`executor.execution.execute`, reusing its model and plant.

    Parameters
    ----------
    robot : PandaModel, optional
        The controller's model to reuse (default: built once, at the first execution).

    Notes
    -----
    One session per process and thread: it holds one PyBullet client. :meth:`close` (or the
    session used as a context manager) disconnects it.
    """

    def __init__(self, robot: PandaModel | None = None) -> None:
        self._robot = robot
        self._key: tuple | None = None
        self._plant: Plant | None = None
        self.n_built = 0  # plants built so far (how often reuse was not possible)

    @property
    def robot(self) -> PandaModel:
        """The controller's model of runs without a known payload (built on first use)."""
        if self._robot is None:
            self._robot = PandaModel()
        return self._robot

    def execute(self, plan: Plan, settings: ExecutorSettings | None = None,
                out_dir: str | Path | RunFolder | None = None, *,
                overwrite: bool = False) -> ExecutionResult:
        """:func:`executor.execution.execute` on this session's model and kept plant.

        Same arguments (without ``robot``), same result and errors.
        """
        settings = ExecutorSettings() if settings is None else settings
        return execute(plan, settings, out_dir, robot=self.robot, overwrite=overwrite,
                       plants=self._lease)

    @contextlib.contextmanager
    def _lease(self, settings: ExecutorSettings, robot: PandaModel) -> Iterator[Plant]:
        """The plant of a run: the kept one when its key matches, else a new one (kept)."""
        key = plant_key(settings, robot)
        if key is None:
            with make_plant(settings, robot) as plant:
                yield plant
            return
        if key != self._key or self._plant is None:
            self.close()
            self._plant = make_plant(settings, robot)
            self._key = key
            self.n_built += 1
        plant = self._plant
        _clear_counters(plant)
        try:
            yield plant
        except BaseException:
            self.close()  # whatever broke the run may have left the simulator in a bad state
            raise

    def close(self) -> None:
        """Disconnect the kept plant (idempotent)."""
        if self._plant is not None:
            self._plant.close()
        self._plant, self._key = None, None

    def __enter__(self) -> RolloutSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _clear_counters(plant: Plant) -> None:
    """What a plant reports but its next run must not inherit (the loop resets the rest)."""
    if hasattr(plant, "n_steps"):
        plant.n_steps = 0
    if hasattr(plant, "friction_last"):
        plant.friction_last = [0.0] * len(plant.friction_last)


__all__ = ["RolloutSession", "plant_key"]
