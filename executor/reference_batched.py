"""The chain shaper -> QP of the loop's ticks, one at a time or computed a batch ahead.

The differential-IK QP runs at its own integrated joint reference ``q_ref`` toward the shaped
reference's targets: the measured state never enters the chain shaper -> QP, which is open loop
with respect to the plant. :class:`ReferenceChain` is that chain one tick at a time (the shaped
target of a tick, then the QP's joint reference toward it); :class:`BatchedReference` runs the
same calls ``batch`` ticks ahead of the loop, in the same order on the same values, and hands
each tick out when the loop (:mod:`executor.loop`) reaches it:

- the shaped target of the tick and whether the shaper was limited (:meth:`~BatchedReference.
  target`), then the QP's joint reference and its timing (:meth:`~BatchedReference.command`);
- an error raised by the chain at tick ``j`` (the ``unreachable``
  :class:`~executor.faults.Fault`, a :class:`~executor.errors.ShapingError`, a controller
  error, anything else) is raised again by the call of tick ``j`` that raised it, so the loop
  maps it to the same fault, status code and tick as one tick at a time; nothing is computed
  past it;
- the shaper's and the controller's counters (``n_limited``, ``n_junctions``, ``at_rest``,
  ``n_shortcut``, ``n_steps``) are snapshots per tick: ``at_rest`` is the last handed-out
  tick's, and ``discard`` (on a stop, at the end of the run) drops the ticks computed ahead
  and sets the counters of the shaper and the controller back to the last handed-out tick's,
  which is what the run's summary reads.

Why: inside the loop every Pinocchio and LAPACK call of the QP follows a PyBullet step, the
joint control and the recording, which have evicted its code and data from the caches; a batch
of QPs in a row runs them warm, as :class:`~executor.shaping_batched.BatchedShaper` does for
ruckig (and the tick's other steps, no longer interleaved with the QP, get cheaper too).
Measured in docs/design.md ("Cost"). The runs are the per-tick chain's bit for bit
(tests/test_reference_batched.py: tick by tick and whole runs). A run that stops early has
computed up to ``batch - 1`` ticks it does not use.

The log's ``qp_solve_us`` is the tick's own QP call, ``tick_us`` the time of the tick's shaping
and QP, measured where they ran (in the batch).
"""

from __future__ import annotations

import time

from executor.faults import Fault
from executor.prepare import RunSetup
from executor.runlog import FINISH, SETTLE, TRACK

#: Ticks of the chain computed at once (~3 ms of shaping and QP: what a run that stops or ends
#: early computed and does not use; 32 to 256 measured alike, docs/design.md, "Cost").
BATCH_TICKS = 64
#: The counters of the shaper and of the controller snapshot per tick (in a row's order).
SHAPER_COUNTERS = ("n_limited", "n_junctions", "at_rest")
CONTROLLER_COUNTERS = ("n_shortcut", "n_steps")
_ZERO3 = (0.0, 0.0, 0.0)
_perf_counter = time.perf_counter
# A row: (target, command, tick_us, error, *shaper counters, *controller counters), one flat
# tuple (the rows outlive the young generation: few objects, little collector work).
_TARGET, _COMMAND, _TICK_US, _ERROR, _COUNTERS, _AT_REST = 0, 1, 2, 3, 4, 6


class ReferenceChain:
    """The chain shaper -> QP one tick at a time: the loop's per-tick path.

    Parameters
    ----------
    setup : RunSetup
        The run's reference: plan length, settling ticks, orientations, angular velocities,
        the first unreachable tick.
    shaper : CartesianShaper or BatchedShaper
        Freshly reset; from now on advanced by this object only.
    controller : DiffIKController
        Reset at the start configuration by the loop; from now on commanded by this object
        only.

    Attributes
    ----------
    tick_us : float
        Time of the last tick's :meth:`target` and :meth:`command` (µs).
    """

    def __init__(self, setup: RunSetup, shaper, controller) -> None:
        self.shaper, self.controller = shaper, controller
        self._n_ref, self._inv_dt = setup.reference.n_steps, 1.0 / setup.reference.dt
        self._rotations, self._omegas = setup.rotations, setup.omega
        self._unreachable = setup.unreachable_tick
        self._unreachable_at_s = setup.unreachable_at_s
        self._held = (setup.reference.position[0].tolist(), _ZERO3, _ZERO3)
        self._t0 = self.tick_us = 0.0

    @property
    def at_rest(self) -> bool:
        """The shaper's, after the last tick."""
        return self.shaper.at_rest

    def reset(self, q_ref: list) -> None:
        """Tick 0, the QP's reference at ``q_ref`` (rad): nothing to do one tick at a time."""

    def target(self, i: int, k: int, phase: int) -> tuple:
        """The shaped TCP target of tick ``i`` (reference tick ``k``, phase code ``phase``):
        ``((position, velocity, acceleration), limited)`` (m, m/s, m/s^2).

        Held while settling; ruckig's next state while tracking and finishing.

        Raises
        ------
        Fault
            ``unreachable`` from the plan's first tick IK found no configuration for.
        ShapingError
            If the shaper raised it.
        """
        self._t0 = _perf_counter()
        if phase == SETTLE:
            return self._held, False
        if self._unreachable is not None and k + 1 >= self._unreachable:
            raise Fault("unreachable", f"IK finds no configuration for the plan from t = "
                        f"{self._unreachable_at_s:.3f} s (plan time) on: stopping where it "
                        "leaves the workspace", i)
        position, velocity, acceleration, limited = self.shaper.advance(k + 1)
        return (position, velocity, acceleration), limited

    def command(self, k: int, phase: int, q_ref: list, position: list,
                target_position: list) -> tuple:
        """The QP's joint reference toward the tick's target: ``(q_next, dq, qp_us)`` (rad,
        rad/s, µs of the QP call); sets :attr:`tick_us`.

        The QP's command is held for one period, so the feedforward that lands exactly on the
        next shaped point is the secant velocity, and the target is this tick's ``position``.

        Raises
        ------
        ControllerError
            If the controller raised it.
        """
        kr = min(max(k, 0), self._n_ref - 1)
        rotations, omegas, inv_dt = self._rotations, self._omegas, self._inv_dt
        secant = [(b - a) * inv_dt for a, b in zip(position, target_position, strict=True)]
        command = self.controller.command(
            q_ref, position, secant, None if rotations is None else rotations[kr],
            None if omegas is None or phase != TRACK else omegas[kr].tolist())
        self.tick_us = 1e6 * (_perf_counter() - self._t0)
        return command

    def discard(self) -> None:
        """A stop or the run's end: nothing computed ahead, nothing to drop."""


class BatchedReference(ReferenceChain):
    """:class:`ReferenceChain` run ``batch`` ticks ahead of the loop.

    Parameters
    ----------
    setup, shaper, controller
        As :class:`ReferenceChain`.
    n_ticks : int
        The loop's last tick + 1 (its recorder's capacity): nothing is computed past it.
    batch : int
        Ticks computed at once, >= 1.

    Attributes
    ----------
    tick_us : float
        The last handed-out tick's shaping and QP time, measured in its batch (µs).
    """

    def __init__(self, setup: RunSetup, shaper, controller, n_ticks: int,
                 batch: int = BATCH_TICKS) -> None:
        if batch < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        super().__init__(setup, shaper, controller)
        self.batch, self.n_ticks = int(batch), int(n_ticks)
        self._n_settle = setup.n_settle
        self.reset(setup.q_start.tolist())

    @property
    def at_rest(self) -> bool:
        """The shaper's, after the last handed-out tick."""
        return self._row[_AT_REST]

    def reset(self, q_ref: list) -> None:
        """Tick 0: the QP's reference at ``q_ref`` (rad), the target at the plan's first point;
        nothing computed ahead, the counters as the shaper and the controller have them now."""
        self._q_ref, self._position = list(q_ref), self._held[0]
        self._rows: list = []
        self._start = self._end = self._next = 0
        shaper, controller = self.shaper, self.controller
        self._row = (None,) * _COUNTERS + (shaper.n_limited, shaper.n_junctions, shaper.at_rest,
                                           getattr(controller, "n_shortcut", 0),
                                           controller.n_steps)

    def target(self, i: int, k: int = 0, phase: int = 0) -> tuple:
        """:meth:`ReferenceChain.target` of tick ``i``, computed ahead (``k`` and ``phase``
        follow from ``i``). Ticks are handed out in order from 0, each target before its
        :meth:`command`.

        Raises
        ------
        Fault, ShapingError
            Where the chain raised it, at the same tick (and anything else it raised there).
        """
        if i != self._next:
            raise ValueError(f"reference asked for tick {i} after tick {self._next - 1}; "
                             "ticks are handed out in order after reset()")
        if i >= self._end:
            self._compute(i)
        self._next = i + 1
        self._row = row = self._rows[i - self._start]
        if row[_TARGET] is None:  # the shaper's step raised
            raise row[_ERROR]
        return row[_TARGET]

    def command(self, k: int = 0, phase: int = 0, q_ref: list | None = None,
                position: list | None = None, target_position: list | None = None) -> tuple:
        """:meth:`ReferenceChain.command` of the last tick handed out, computed ahead from the
        batch's own ``q_ref`` and targets (the loop's, by construction: the arguments are not
        used); sets :attr:`tick_us`.

        Raises
        ------
        ControllerError
            Where the controller raised it, at the same tick (and anything else it raised).
        """
        row = self._row
        if row[_ERROR] is not None:
            raise row[_ERROR]
        if row[_COMMAND] is None:
            raise ValueError("command asked for before the first target")
        self.tick_us = row[_TICK_US]
        return row[_COMMAND]

    def discard(self) -> None:
        """Drop the ticks computed ahead and set the shaper's and the controller's counters
        back to the last handed-out tick's (a stop: the chain is abandoned; the run's end)."""
        self._rows, self._start, self._end = [], self._next, self._next
        counters = self._row[_COUNTERS:]
        for name, value in zip(SHAPER_COUNTERS, counters, strict=False):
            setattr(self.shaper, name, value)
        for name, value in zip(CONTROLLER_COUNTERS, counters[len(SHAPER_COUNTERS):],
                               strict=True):
            if hasattr(self.controller, name):
                setattr(self.controller, name, value)

    def _compute(self, i0: int) -> None:
        """Ticks ``i0, i0 + 1, ...`` up to a batch (or the loop's end), or up to and including
        one that raised: each tick :meth:`ReferenceChain.target` then its command."""
        shaper, controller = self.shaper, self.controller
        n_settle, n_ref = self._n_settle, self._n_ref
        target_of, command_of = ReferenceChain.target, ReferenceChain.command
        q_ref, position = self._q_ref, self._position
        rows = []
        append = rows.append
        for i in range(i0, min(i0 + self.batch, self.n_ticks)):
            k = i - n_settle
            phase = SETTLE if k < 0 else TRACK if k < n_ref else FINISH
            target = command = error = None
            try:
                target = target_of(self, i, k, phase)
                command = command_of(self, k, phase, q_ref, position, target[0][0])
            except Exception as exc:  # whatever it is, raised again at its tick
                error = exc
            append((target, command, self.tick_us, error, shaper.n_limited, shaper.n_junctions,
                    shaper.at_rest, getattr(controller, "n_shortcut", 0), controller.n_steps))
            if error is not None:
                break
            q_ref, position = command[0], target[0][0]
        self._q_ref, self._position = q_ref, position
        self._rows, self._start, self._end = rows, i0, i0 + len(rows)


__all__ = ["BATCH_TICKS", "BatchedReference", "ReferenceChain"]
