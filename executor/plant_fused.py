"""The realistic plant's step fused into one pass over the joints (the 1 kHz loop's fast path).

:class:`FusedPandaPlant` is :class:`executor.plant_panda.PandaPlant` (the plain, staged
implementation and the reference) with :meth:`~FusedPandaPlant.step` rewritten for speed, same
arithmetic in the same order, so that it is bit-identical to the plain step (tested, step by
step and on whole runs, in ``tests/test_plant_fused.py``):

- one Python loop per step over flat per-joint constants does the rate box, the torque limits,
  the Gaz et al. friction law and the motor-minus-friction torque, instead of three list
  passes with ``zip(..., strict=True)`` (the lengths are checked once, on the command);
- the constants are precomputed: ``-tau_max`` and ``-alpha`` (negation is exact, so
  ``exp((-alpha) (qd + phi))`` is the plain law's ``exp(-alpha (qd + phi))`` to the bit);
- the joint state is read by ``getJointStates`` directly (the call of
  :meth:`executor.sim.PandaSim.state`), not through the plain plant's override and the base
  method: one frame less per tick, about 3 µs of the loop's tick (measured);
- the joint torques go to PyBullet directly (``setJointMotorControlArray`` and
  ``stepSimulation``, the calls of :meth:`executor.sim.PandaSim.step`) without the second
  validation of the net torque; only a non-finite sum sends it through
  :meth:`~executor.sim.PandaSim.step`, which raises the same :class:`SimulationError`.

Measured in docs/design.md ("Executor: the realistic plant", "Cost").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from operator import itemgetter
from pathlib import Path

import numpy as np
import pybullet as pb

from executor.errors import SimulationError
from executor.plant_friction import GazFriction
from executor.plant_panda import TAU_RATE_MAX, PandaPlant, _runaway
from executor.sim import PandaSim, SceneBox

_exp, _isfinite = math.exp, math.isfinite
_set_motors, _step_simulation = pb.setJointMotorControlArray, pb.stepSimulation
_joint_states = pb.getJointStates
_first, _second = itemgetter(0), itemgetter(1)
_TORQUE_CONTROL = pb.TORQUE_CONTROL


class FusedPandaPlant(PandaPlant):
    """:class:`~executor.plant_panda.PandaPlant` with the fused step of the module docstring.

    Parameters are those of :class:`~executor.plant_panda.PandaPlant`. The friction law's
    constants are read once, at construction: replacing :attr:`friction` afterwards is not
    supported (build a new plant).
    """

    def __init__(self, urdf_path: str | Path, joint_names: Sequence[str],
                 tau_max: Sequence[float], rate_hz: float = 1000.0, gui: bool = False,
                 scene: Sequence[Mapping | SceneBox] = (), *, friction: GazFriction | None = None,
                 tau_rate_max: float = TAU_RATE_MAX, parameters: Mapping | None = None) -> None:
        super().__init__(urdf_path, joint_names, tau_max, rate_hz, gui, scene,
                         friction=friction, tau_rate_max=tau_rate_max, parameters=parameters)
        a, phi, alpha, offset = self.friction.per_joint()
        self._neg_tau_max = [-m for m in self._tau_max_list]
        self._gaz = (a, phi, [-x for x in alpha], offset)
        # The per-joint constants of the step's loop as one tuple per joint (one zip of four).
        self._joint_constants = tuple(zip(self._tau_max_list, self._neg_tau_max, a, phi,
                                          self._gaz[2], offset, strict=True))

    def state(self) -> tuple[list[float], list[float]]:
        """As :meth:`executor.plant_panda.PandaPlant.state`: the joint state, the velocity kept
        for the next step's friction; PyBullet called directly."""
        states = _joint_states(self.body, self.joint_indices, physicsClientId=self._cid)
        dq = self._dq = list(map(_second, states))
        return list(map(_first, states)), dq

    def step(self, torques: np.ndarray | Sequence[float]) -> list[float]:
        """As :meth:`executor.plant_panda.PandaPlant.step` (bit-identical), in one pass."""
        cmd = torques.tolist() if isinstance(torques, np.ndarray) else list(map(float, torques))
        hi_lim, lo_lim = self._tau_max_list, self._neg_tau_max
        if len(cmd) != len(hi_lim) or not (_isfinite(sum(cmd)) or all(map(_isfinite, cmd))):
            raise SimulationError(f"need {len(hi_lim)} finite joint torques, got {cmd} at step "
                                  f"{self.n_steps}")
        target = self._pending
        if target is None:  # the first command after a reset acts in its own period
            target = cmd
            self._acting = [lo if x < lo else hi if x > hi else x
                            for x, lo, hi in zip(cmd, lo_lim, hi_lim, strict=False)]
        self._pending = cmd
        dq = self._dq if self._dq is not None else PandaSim.state(self)[1]
        self._dq = None
        d = self._dtau
        acting, friction, net = [], [], []
        # Bound methods and one tuple of constants per joint: fewer lookups and a zip of four
        # rather than nine in the 1 kHz loop (the same operations).
        act, fric, push = acting.append, friction.append, net.append
        try:
            # Comparisons, not min/max (a NaN fails them and stays NaN), in the plain step's
            # order: rate box, torque limits, then the friction at the true velocity. Not
            # strict: the command's length is checked above, the rest have the joint count by
            # construction (strict=True measured at ~1 us of this ~8 us loop).
            for x, a, v, (hi, lo, amp, p, na, o) in zip(target, self._acting, dq,
                                                        self._joint_constants, strict=False):
                top = a + d
                if x > top:
                    x = top
                else:
                    bottom = a - d
                    if x < bottom:
                        x = bottom
                if x < lo:
                    x = lo
                elif x > hi:
                    x = hi
                f = amp / (1.0 + _exp(na * (v + p))) - o
                act(x)
                fric(f)
                push(x - f)
        except OverflowError as exc:  # exp overflows for a runaway arm, as in the plain step
            # Leave the interface as the plain step does: the new torques acting, no friction.
            self._acting = _limited(target, self._acting, d, lo_lim, hi_lim)
            raise SimulationError(_runaway(dq, self.n_steps)) from exc
        self._acting, self.friction_last = acting, friction
        if not _isfinite(sum(net)):
            PandaSim.step(self, net)  # raises (or, for an overflowing sum only, steps)
            return acting
        _set_motors(self.body, self.joint_indices, _TORQUE_CONTROL, forces=net,
                    physicsClientId=self._cid)
        _step_simulation(physicsClientId=self._cid)
        self.n_steps += 1
        return acting


def _limited(target: list[float], acting: list[float], d: float, lo_lim: list[float],
             hi_lim: list[float]) -> list[float]:
    """The rate box around ``acting``, then the torque limits (the cold path's full list)."""
    out = []
    for x, a, lo, hi in zip(target, acting, lo_lim, hi_lim, strict=True):
        x = a + d if x > a + d else a - d if x < a - d else x
        out.append(lo if x < lo else hi if x > hi else x)
    return out


__all__ = ["FusedPandaPlant"]
