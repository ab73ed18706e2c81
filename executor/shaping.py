"""Online shaping of the Cartesian reference: ruckig, one update per control tick.

:class:`CartesianShaper` runs ruckig online, one state-to-state update per tick from the shaped
state to the reference's state at the next tick, with a minimum duration of one tick. A
reference that respects the limits is then reproduced exactly at the ticks; where it does not
(the start from rest of a plan that begins in motion, or a plan executed unscaled), the shaper
plans a jerk-limited junction to a later reference state it can reach on time, so the reference
is delayed locally and rejoined, never smoothed into another path. The limits are the per-axis
box of :class:`executor.limits.CartesianLimits`; slowing a plan down before execution is
:mod:`executor.timescaling`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ruckig

from executor.errors import SettingsError, ShapingError
from executor.limits import CartesianLimits
from executor.plan import SampledPlan

_N_AXES = 3
# Relative slack when comparing ruckig's trajectory duration with one tick (rounding only).
_DURATION_RTOL = 1e-9
# Ticks between searches for a junction when none was found (each search is ~20 ruckig calls).
_RETRY_TICKS = 50
_RUCKIG_OK = (ruckig.Result.Working, ruckig.Result.Finished)


@dataclass
class ShapedState:
    """The shaped TCP reference at one tick.

    Attributes
    ----------
    position, velocity, acceleration : numpy.ndarray, shape (3,)
        Shaped TCP state (m, m/s, m/s^2).
    limited : bool
        True if the shaper could not reproduce the reference at this tick (it is joining it
        from a state the reference did not come from, or the reference exceeds the limits).
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    limited: bool


def holdable_targets(velocity: np.ndarray, acceleration: np.ndarray, v_box: float,
                      a_box: float, j_box: float) -> tuple[np.ndarray, np.ndarray]:
    """Clip reference velocities and accelerations to target states ruckig accepts.

    A target must lie in the box and be reachable and holdable under the jerk limit: ramping
    the acceleration between 0 and ``a`` changes the velocity by ``a^2 / (2 j)``, before the
    target (if ``a`` brakes) or after it (if ``a`` pushes on), so ``|v| + a^2 / (2 j)`` must
    stay within ``v_box``; otherwise ruckig rejects the target ("will inevitably have reached a
    velocity ... that will exceed its maximum"). Only references the limits bind on change.

    Parameters
    ----------
    velocity, acceleration : numpy.ndarray, shape (n_steps, 3)
        Reference velocities (m/s) and accelerations (m/s^2).
    v_box, a_box, j_box : float
        Per-axis limits (m/s, m/s^2, m/s^3).
    """
    # A hair inside the bounds: ruckig checks them with its own rounding.
    v_in = v_box * (1.0 - 1e-9)
    v = np.clip(velocity, -v_in, v_in)
    a = np.clip(acceleration, -a_box, a_box)
    cap = np.sqrt(2.0 * j_box * np.maximum(v_in - np.abs(v), 0.0)) * (1.0 - 1e-9)
    return v, np.sign(a) * np.minimum(np.abs(a), cap)


class CartesianShaper:
    """Online ruckig over the three TCP translations, one update per control tick.

    Parameters
    ----------
    reference : SampledPlan
        The (time-scaled) reference on the control grid.
    limits : CartesianLimits
        Norm limits, enforced as the per-axis box :attr:`CartesianLimits.per_axis`.
    junction_fraction : float
        Fraction of the acceleration and jerk limits a junction to the reference may use, in
        ``(0, 1]``; a small fraction joins gently, later (the full limits are the fallback).

    Attributes
    ----------
    n_limited : int
        Ticks at which the shaped state differed from the reference's.
    n_junctions : int
        Junctions planned (1 for a plan that starts in motion, 0 for one that starts at rest).
    at_rest : bool
        True once, after the reference's end, the shaped state has come to rest at the last
        reference position.

    Notes
    -----
    Call :meth:`reset` with the state at tick 0, then :meth:`step` with ``k = 1, 2, ...`` in
    order; ``step(k)`` returns the shaped state at tick ``k``. While locked on the reference
    each update goes from the reference's state at ``k - 1`` to its state at ``k`` with a
    minimum duration of one tick, which reproduces a feasible reference exactly. Otherwise a
    junction is computed once (offline ruckig, fixed duration) to the earliest reference tick it
    reaches on time and played back, because re-planning a fixed-duration junction every tick is
    numerically fragile. Past the reference's last tick the state is brought to rest at the last
    position within the limits.
    """

    def __init__(self, reference: SampledPlan, limits: CartesianLimits,
                 junction_fraction: float = 0.25) -> None:
        if not (0.0 < junction_fraction <= 1.0):
            raise SettingsError(f"junction_fraction must be in (0, 1], got {junction_fraction}")
        self.reference = reference
        self.limits = limits
        self.junction_fraction = junction_fraction
        self.dt = reference.dt
        self._otg = ruckig.Ruckig(_N_AXES, self.dt)
        self._inp = ruckig.InputParameter(_N_AXES)
        self._out = ruckig.OutputParameter(_N_AXES)
        self._offline = ruckig.Ruckig(_N_AXES)
        self._probe = ruckig.InputParameter(_N_AXES)
        self._probe_traj = ruckig.Trajectory(_N_AXES)
        self._junction = ruckig.Trajectory(_N_AXES)
        v_box, a_box, j_box = limits.per_axis
        self._v_box, self._a_box, self._j_box = v_box, a_box, j_box
        # Ruckig takes lists; converting once here saves most of the per-tick overhead. It also
        # refuses targets beyond its limits: such a reference is shaped (limited) anyway, and
        # clipping its velocity and acceleration only changes the junction planned to it.
        velocity, acceleration = holdable_targets(reference.velocity, reference.acceleration,
                                                   v_box, a_box, j_box)
        self._targets = (reference.position.tolist(), velocity.tolist(), acceleration.tolist())
        for inp in (self._inp, self._probe):
            inp.max_velocity = [v_box] * _N_AXES
            inp.max_acceleration = [a_box] * _N_AXES
            inp.max_jerk = [j_box] * _N_AXES
            # Time synchronization is what lets minimum_duration pin the arrival time.
            inp.synchronization = ruckig.Synchronization.Time
        self.reset(reference.position[0])

    def reset(self, position: np.ndarray, velocity: np.ndarray | None = None,
              acceleration: np.ndarray | None = None) -> None:
        """Set the shaped state at tick 0.

        Parameters
        ----------
        position : numpy.ndarray, shape (3,)
            TCP position (m).
        velocity, acceleration : numpy.ndarray, shape (3,), optional
            TCP velocity (m/s) and acceleration (m/s^2); default at rest.
        """
        zero = np.zeros(_N_AXES)
        self._inp.current_position = np.asarray(position, float).tolist()
        self._inp.current_velocity = (zero if velocity is None else velocity).tolist()
        self._inp.current_acceleration = (zero if acceleration is None else acceleration).tolist()
        self._otg.reset()
        self._locked = False
        self._join_start: int | None = None
        self._join: int | None = None
        self._retry_at = 0
        self._last_k = 0
        self.n_limited = 0
        self.n_junctions = 0
        self.at_rest = False

    def step(self, k: int) -> ShapedState:
        """Advance the shaped state from tick ``k - 1`` to tick ``k``.

        Parameters
        ----------
        k : int
            Tick index, one more than at the previous call.

        Returns
        -------
        ShapedState

        Raises
        ------
        ShapingError
            If ticks are skipped or ruckig rejects its input.
        """
        position, velocity, acceleration, limited = self.advance(k)
        return ShapedState(np.array(position), np.array(velocity), np.array(acceleration),
                           limited)

    def advance(self, k: int) -> tuple[list[float], list[float], list[float], bool]:
        """:meth:`step` as plain lists ``(position, velocity, acceleration, limited)``.

        For the control loop, which works on lists: ruckig hands them out, and the three
        arrays of a :class:`ShapedState` (about 1 µs each) would only be converted back. The
        lists are new at every call.
        """
        if k != self._last_k + 1:
            raise ShapingError(f"shaper stepped to tick {k} after tick {self._last_k}; call "
                               "step(k) with consecutive k after reset()")
        self._last_k = k
        inp = self._inp
        if k >= self.reference.n_steps:
            self._to_rest()
            return self._emit(limited=False)
        if not self._locked and self._join is None and k - 1 >= self._retry_at:
            self._plan_junction(k - 1)
        if self._join is not None:
            position, velocity, acceleration = self._junction.at_time((k - self._join_start)
                                                                      * self.dt)
            inp.current_position, inp.current_velocity = position, velocity
            inp.current_acceleration = acceleration
            if k == self._join:
                self._locked, self._join = True, None
            return self._emit(limited=not self._locked, from_input=True)
        # Locked (or chasing while no junction exists): one tick to the next reference state.
        self._set_target(inp, k)
        inp.minimum_duration = self.dt
        self._update()
        if self._out.trajectory.duration > self.dt * (1.0 + _DURATION_RTOL):
            # The reference moved further than the limits allow in one tick: rejoin it.
            self._locked = False
        return self._emit(limited=not self._locked)

    def _emit(self, limited: bool, from_input: bool = False
              ) -> tuple[list[float], list[float], list[float], bool]:
        self.n_limited += limited
        if from_input:
            src = self._inp
            return (src.current_position, src.current_velocity, src.current_acceleration,
                    limited)
        out = self._out
        state = out.new_position, out.new_velocity, out.new_acceleration, limited
        out.pass_to_input(self._inp)
        return state

    def _to_rest(self) -> None:
        inp = self._inp
        inp.target_position = self.reference.position[-1].tolist()
        inp.target_velocity = [0.0] * _N_AXES
        inp.target_acceleration = [0.0] * _N_AXES
        inp.minimum_duration = None
        self.at_rest = self._update() == ruckig.Result.Finished

    def _set_target(self, inp: ruckig.InputParameter, k: int) -> None:
        inp.target_position = self._targets[0][k]
        inp.target_velocity = self._targets[1][k]
        inp.target_acceleration = self._targets[2][k]

    def _update(self) -> ruckig.Result:
        try:
            result = self._otg.update(self._inp, self._out)
        except ruckig.RuckigError as exc:
            raise ShapingError(f"ruckig rejected the Cartesian reference at tick "
                               f"{self._last_k}: {exc}") from exc
        if result not in _RUCKIG_OK:
            raise ShapingError(f"ruckig failed at tick {self._last_k}: {result}")
        return result

    def _plan_junction(self, k_from: int) -> None:
        """Plan a junction from the current state (tick ``k_from``) onto the reference."""
        probe = self._probe
        for fraction in (self.junction_fraction, 1.0):
            probe.max_acceleration = [fraction * self._a_box] * _N_AXES
            probe.max_jerk = [fraction * self._j_box] * _N_AXES
            join = self._find_join(k_from)
            if join == k_from + 1:
                # Already on the reference (e.g. a plan starting at rest): no junction needed.
                self._locked = True
                return
            # A fixed-duration profile can fail to synchronize where the time-optimal one
            # exists; a few ticks later it usually succeeds.
            for candidate in range(join, min(join + 5, self.reference.n_steps)) if join else ():
                self._load_current_state(probe)
                probe.minimum_duration = (candidate - k_from) * self.dt
                self._set_target(probe, candidate)
                try:
                    self._offline.calculate(probe, self._junction)
                except ruckig.RuckigError:
                    continue
                finally:
                    probe.minimum_duration = None
                if self._junction.duration <= _probe_tolerance(candidate - k_from, self.dt):
                    self._join_start, self._join = k_from, candidate
                    self.n_junctions += 1
                    return
        # Nothing reachable on time: chase the reference tick by tick and look again later.
        self._retry_at = k_from + _RETRY_TICKS

    def _load_current_state(self, probe: ruckig.InputParameter) -> None:
        probe.current_position = self._inp.current_position
        probe.current_velocity = self._inp.current_velocity
        probe.current_acceleration = self._inp.current_acceleration

    def _reachable(self, k_from: int, k_to: int) -> bool:
        """Whether the reference state at ``k_to`` is reachable from the current state on time."""
        probe = self._probe
        self._load_current_state(probe)
        self._set_target(probe, k_to)
        try:
            self._offline.calculate(probe, self._probe_traj)
        except ruckig.RuckigError:
            return False
        return self._probe_traj.duration <= _probe_tolerance(k_to - k_from, self.dt)

    def _find_join(self, k_from: int) -> int | None:
        """An early reference tick the state at ``k_from`` can reach exactly on time.

        Galloping then bisection over the offset: the returned tick is always reachable and
        usually the earliest one (reachability is monotone in practice, not in theory).
        """
        last = self.reference.n_steps - 1
        if k_from >= last:
            return None
        lo, offset = 0, 1
        while k_from + offset < last and not self._reachable(k_from, k_from + offset):
            lo, offset = offset, 2 * offset
        hi = min(offset, last - k_from)
        if not self._reachable(k_from, k_from + hi):
            return None
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self._reachable(k_from, k_from + mid):
                hi = mid
            else:
                lo = mid
        return k_from + hi


def _probe_tolerance(n_ticks: int, dt: float) -> float:
    """Longest trajectory duration (s) that still counts as arriving within ``n_ticks``."""
    return n_ticks * dt * (1.0 + _DURATION_RTOL)


__all__ = ["CartesianShaper", "ShapedState", "holdable_targets"]
