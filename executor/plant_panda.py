"""The realistic plant: a Panda that is not the controller's model (preset ``panda``).

:class:`PandaPlant` is :class:`~executor.sim.PandaSim` loaded from the generated plant URDF
(:func:`executor.plant_inertials.plant_urdf`: identified inertials, optional payload, optional
mass scaling) and driven through the actuation of Franka's torque interface:

1. **One period of delay.** The torque computed from the state measured at tick ``k`` acts
   during step ``k + 1`` (a 1 kHz interface: the command arrives one period after the state it
   was computed from).
2. **Torque-rate limit.** The torque acting changes by at most :data:`TAU_RATE_MAX` (N m/s, per
   joint) per second: libfranka's ``kMaxTorqueRate`` (``rate_limiting.h``), 1000 N m/s.
3. **Torque limit.** Then clipped to the Panda's joint torque limits (Franka's datasheet, the
   controller's ``tau_max``: 87 N m joints 1-4, 12 N m joints 5-7).
4. **Joint friction.** The Gaz et al. law (:class:`executor.plant_friction.GazFriction`) at the
   true joint velocity is subtracted every step: the joints feel ``tau_motor - tau_f(qd)``.

:meth:`PandaPlant.step` returns the motor torque after 1-3 (what the interface applied); the
friction is the arm's own and is reported in :attr:`PandaPlant.friction_last`.

This class is the plain, staged implementation; the ``panda`` preset builds
:class:`executor.plant_fused.FusedPandaPlant`, the same step fused into one pass over the
joints and tested bit-identical to this one.

On a real Panda the rate limit applies to the user's torque, gravity being compensated by the
robot itself; here the controller's torque includes gravity, so the limit acts on the total. At
rest the two differ only by the gravity torque's own rate, which is small at the speeds planned.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from executor.errors import SimulationError
from executor.plant_friction import GazFriction
from executor.sim import PandaSim, SceneBox

#: libfranka's torque-rate limit (N m/s per joint, ``kMaxTorqueRate``).
TAU_RATE_MAX = 1000.0
#: Periods between the state a torque is computed from and the step it acts in.
DELAY_PERIODS = 1


class PandaPlant(PandaSim):
    """A Panda with identified dynamics, friction and Franka's actuation interface.

    Parameters
    ----------
    urdf_path : path-like
        The plant's URDF (generated, see :func:`executor.plant_inertials.plant_urdf`).
    joint_names : sequence of str
        Arm joints in the controller's order.
    tau_max : sequence of float
        Joint torque limits (N m), shape ``(7,)``.
    rate_hz, gui, scene
        As for :class:`~executor.sim.PandaSim`.
    friction : GazFriction, optional
        The joint friction (default: the identified law).
    tau_rate_max : float
        Torque-rate limit (N m/s), > 0.
    parameters : dict
        Extra parameters for :attr:`description` (payload, mismatch factors).
    """

    def __init__(self, urdf_path: str | Path, joint_names: Sequence[str],
                 tau_max: Sequence[float], rate_hz: float = 1000.0, gui: bool = False,
                 scene: Sequence[Mapping | SceneBox] = (), *, friction: GazFriction | None = None,
                 tau_rate_max: float = TAU_RATE_MAX, parameters: Mapping | None = None) -> None:
        super().__init__(urdf_path, joint_names, rate_hz, gui, scene)
        self.friction = GazFriction() if friction is None else friction
        self.tau_max = np.asarray(tau_max, dtype=float)
        self.tau_rate_max = float(tau_rate_max)
        self.parameters = dict(parameters or {})
        self._dtau = self.tau_rate_max * self.dt
        self._tau_max_list = self.tau_max.tolist()
        self._pending: list[float] | None = None
        self._acting: list[float] | None = None
        self._dq: list[float] | None = None
        self.friction_last = [0.0] * len(self.joint_indices)

    @property
    def description(self) -> dict:
        """The preset's name and every parameter of the plant."""
        return {"name": "panda", "urdf": self.urdf_path.name, "rate_hz": 1.0 / self.dt,
                "inertials": "identified (Gaz et al. 2019 via MuJoCo Menagerie panda.xml)",
                "friction": self.friction.describe(), "delay_periods": DELAY_PERIODS,
                "tau_rate_max_nm_s": self.tau_rate_max, "tau_max_nm": self.tau_max.tolist(),
                **self.parameters}

    def reset(self, q: Sequence[float], dq: Sequence[float] | None = None) -> None:
        """Place the arm and clear the interface's history (no command in flight)."""
        super().reset(q, dq)
        self._pending = self._acting = self._dq = None

    def state(self) -> tuple[list[float], list[float]]:
        """The joint state (see :class:`~executor.sim.PandaSim`); kept for the next step's
        friction, so that a loop reading the state after every step pays one readout."""
        q, dq = super().state()
        self._dq = dq
        return q, dq

    def step(self, torques: np.ndarray | Sequence[float]) -> list[float]:
        """Queue ``torques`` (N m) and advance one period under the previous command.

        The first command after :meth:`reset` also acts in its own period (as if the arm had
        been holding it). Returns the motor torques that acted (N m).
        """
        cmd = torques.tolist() if isinstance(torques, np.ndarray) else [float(x) for x in torques]
        limits = self._tau_max_list
        if len(cmd) != len(limits) or not (math.isfinite(sum(cmd))
                                           or all(map(math.isfinite, cmd))):
            raise SimulationError(f"need {len(limits)} finite joint torques, got {cmd} at step "
                                  f"{self.n_steps}")
        if self._pending is None:
            self._pending = cmd
            self._acting = [-m if x < -m else m if x > m else x
                            for x, m in zip(cmd, limits, strict=True)]
        target, self._pending, d = self._pending, cmd, self._dtau
        acting = []
        # Comparisons, not min/max (as in the controller): rate box, then the torque limits.
        for x, a, m in zip(target, self._acting, limits, strict=True):
            x = a + d if x > a + d else a - d if x < a - d else x
            acting.append(-m if x < -m else m if x > m else x)
        self._acting = acting
        dq = self._dq if self._dq is not None else PandaSim.state(self)[1]
        self._dq = None
        try:
            self.friction_last = friction = self.friction.torque_list(dq)
        except OverflowError as exc:  # exp overflows below about -41 rad/s (joint 6)
            raise SimulationError(_runaway(dq, self.n_steps)) from exc
        super().step([a - f for a, f in zip(acting, friction, strict=True)])
        return acting


def _runaway(dq: Sequence[float], n_steps: int) -> str:
    return (f"joint velocities {list(dq)} rad/s at step {n_steps} are beyond the friction law's "
            "range: the arm ran away")


__all__ = ["DELAY_PERIODS", "TAU_RATE_MAX", "PandaPlant"]
