"""Shaping the Cartesian reference: time scaling of a plan and online ruckig per control tick.

Two steps keep the TCP reference within the translation limits without distorting the plan:

1. :func:`time_scaling` slows the whole plan down, before execution, by the smallest factor that
   brings its peak velocity, acceleration and jerk within the limits (a quantity of derivative
   order ``n`` shrinks by ``s**n`` when the plan is slowed by ``s``). The peaks are the TCP's
   (:func:`cartesian_ratios`) and the joints', estimated by position IK along the plan
   (:func:`resolve_joint_path`, :func:`joint_ratios`): the Panda's joint acceleration limits
   bind long before its Cartesian ones.
2. :class:`CartesianShaper` runs ruckig online, one state-to-state update per tick from the
   shaped state to the reference's state at the next tick, with a minimum duration of one tick.
   A reference that respects the limits is then reproduced exactly at the ticks; where it does
   not (the start from rest of a plan that begins in motion, or a plan executed unscaled), the
   shaper plans a jerk-limited junction to a later reference state it can reach on time, so the
   reference is delayed locally and rejoined, never smoothed into another path.

Ruckig bounds each axis separately while the Panda's limits bound the norm of the TCP's
translational velocity, acceleration and jerk, so each axis gets the norm limit divided by
``sqrt(3)``: a box inside the ball, which guarantees the norm limits.

On a fault, :class:`JointBrake` (ruckig's velocity interface) brings the joints to rest within
their acceleration and jerk limits.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import ruckig
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation

from controllers.errors import ControllerError
from controllers.panda import PandaModel
from executor.errors import SettingsError, ShapingError
from executor.plan import Plan, SampledPlan

_N_AXES = 3
# Relative slack when comparing ruckig's trajectory duration with one tick (rounding only).
_DURATION_RTOL = 1e-9
# Ticks between searches for a junction when none was found (each search is ~20 ruckig calls).
_RETRY_TICKS = 50
_RUCKIG_OK = (ruckig.Result.Working, ruckig.Result.Finished)


@dataclass(frozen=True)
class CartesianLimits:
    """Limits on the norm of the TCP's translational motion.

    Parameters
    ----------
    v_max : float
        Velocity limit (m/s).
    a_max : float
        Acceleration limit (m/s^2).
    j_max : float
        Jerk limit (m/s^3).

    Raises
    ------
    SettingsError
        If a limit is not a finite positive number.
    """

    v_max: float
    a_max: float
    j_max: float

    def __post_init__(self) -> None:
        for name in ("v_max", "a_max", "j_max"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise SettingsError(f"CartesianLimits.{name} must be a finite number > 0, got "
                                    f"{value!r}")

    @property
    def per_axis(self) -> tuple[float, float, float]:
        """Per-axis bounds ``(v, a, j) / sqrt(3)`` whose box lies inside the norm ball."""
        k = 1.0 / np.sqrt(_N_AXES)
        return self.v_max * k, self.a_max * k, self.j_max * k


@dataclass(frozen=True)
class TimeScaling:
    """How much a plan is slowed down, and why.

    Attributes
    ----------
    factor : float
        Slow-down factor ``s >= 1`` (executed / planned duration).
    binding : str
        Name of the quantity that set the factor, or ``"none"`` if the plan was feasible.
    ratios : dict of str to float
        Peak / limit of every checked quantity at the plan's own timing.
    """

    factor: float
    binding: str
    ratios: dict[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        """One line for a log: the factor and the binding limit."""
        if self.factor == 1.0:
            return "plan feasible at its own timing: not slowed down"
        return (f"plan slowed down by a factor {self.factor:.4g}: {self.binding} was "
                f"{self.ratios[self.binding]:.4g} x its limit")


def time_scaling(ratios: Mapping[str, tuple[float, int]], margin: float = 0.95) -> TimeScaling:
    """Smallest uniform slow-down that brings every peak within its limit.

    Slowing a plan by ``s`` divides a quantity of derivative order ``n`` (1 velocity,
    2 acceleration, 3 jerk) by ``s**n``. If any peak exceeds its limit, the factor is chosen so
    that the worst quantity ends at ``margin`` times its limit; a feasible plan is left at its
    timing.

    Parameters
    ----------
    ratios : mapping of str to (float, int)
        ``name -> (peak / limit, derivative order)`` at the plan's own timing.
    margin : float
        Fraction of the limit the slowed plan may use, in ``(0, 1]``.

    Returns
    -------
    TimeScaling

    Raises
    ------
    SettingsError
        If ``margin`` is out of range, a ratio is negative or not finite, or an order is not
        1, 2 or 3.
    """
    if not (0.0 < margin <= 1.0):
        raise SettingsError(f"time-scaling margin must be in (0, 1], got {margin}")
    for name, (ratio, order) in ratios.items():
        if not (np.isfinite(ratio) and ratio >= 0.0) or order not in (1, 2, 3):
            raise SettingsError(f"time scaling: bad ratio {ratio!r} or order {order!r} for "
                                f"{name!r}")
    plain = {name: float(ratio) for name, (ratio, _) in ratios.items()}
    if not ratios or max(plain.values()) <= 1.0:
        return TimeScaling(1.0, "none", plain)
    factors = {name: (ratio / margin) ** (1.0 / order) for name, (ratio, order) in ratios.items()}
    binding = max(factors, key=factors.__getitem__)
    return TimeScaling(max(1.0, factors[binding]), binding, plain)


def cartesian_ratios(reference: SampledPlan,
                     limits: CartesianLimits) -> dict[str, tuple[float, int]]:
    """Peak / per-axis limit of a sampled plan's TCP velocity, acceleration and jerk.

    Parameters
    ----------
    reference : SampledPlan
        The plan sampled at its own timing (``time_scale = 1``).
    limits : CartesianLimits
        Norm limits; compared per axis against :attr:`CartesianLimits.per_axis`, the bounds
        the shaper enforces.

    Returns
    -------
    dict of str to (float, int)
        ``{"cartesian_velocity": (ratio, 1), "cartesian_acceleration": (ratio, 2),
        "cartesian_jerk": (ratio, 3)}``, ready for :func:`time_scaling`.
    """
    v_box, a_box, j_box = limits.per_axis
    return {
        "cartesian_velocity": (float(np.abs(reference.velocity).max()) / v_box, 1),
        "cartesian_acceleration": (float(np.abs(reference.acceleration).max()) / a_box, 2),
        "cartesian_jerk": (float(np.abs(reference.jerk).max()) / j_box, 3),
    }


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


def _holdable_targets(velocity: np.ndarray, acceleration: np.ndarray, v_box: float,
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
        velocity, acceleration = _holdable_targets(reference.velocity, reference.acceleration,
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


@dataclass(frozen=True)
class JointPath:
    """The plan resolved into joint space by position IK, to estimate joint peaks.

    Attributes
    ----------
    t : numpy.ndarray, shape (n_samples,)
        Plan times of the samples (s), from 0.
    q : numpy.ndarray, shape (n_samples, 7)
        Joint configurations (rad).
    unreachable_at : float or None
        Plan time (s) of the first sample IK could not reach, None if all were reached; the
        path then stops at the last reached sample.
    """

    t: np.ndarray
    q: np.ndarray
    unreachable_at: float | None


def resolve_joint_path(plan: Plan, robot: PandaModel, q_start: np.ndarray,
                       hold_rotation: np.ndarray | None = None, max_step_s: float = 0.02,
                       min_samples: int = 100, max_samples: int = 1000) -> JointPath:
    """Solve position IK along a plan, each sample warm-started from the previous one.

    Warm starting keeps the solution on one branch, close to the path the differential IK
    follows from the same start (both take the smallest joint motion), which is what makes its
    derivatives a usable estimate of the executed joint velocities and accelerations.

    Parameters
    ----------
    plan : Plan
        The plan at its own timing.
    robot : PandaModel
        Provides ``ik(position, rotation, q0)``.
    q_start : numpy.ndarray, shape (7,)
        Configuration at the plan's first point (rad).
    hold_rotation : numpy.ndarray, shape (3, 3), optional
        Orientation to hold when the plan has none (the differential IK holds the starting
        one); ignored for a plan with orientations.
    max_step_s : float
        Largest spacing of the samples (s).
    min_samples, max_samples : int
        Bounds on the number of samples (short plans are sampled more finely, long ones more
        coarsely).

    Returns
    -------
    JointPath
    """
    n = int(np.clip(np.ceil(plan.duration / max_step_s), min_samples, max_samples))
    grid = plan.sample(n / plan.duration)
    if plan.orientation is None:
        rotations = np.broadcast_to(hold_rotation, (grid.n_steps, 3, 3))
    else:
        rotations = Rotation.from_quat(grid.orientation).as_matrix()
    qs = np.empty((grid.n_steps, q_start.size))
    qs[0] = q_start
    for i in range(1, grid.n_steps):
        try:
            qs[i] = robot.ik(grid.position[i], rotations[i], q0=qs[i - 1], tol=1e-7)
        except ControllerError:
            return JointPath(grid.t[:i].copy(), qs[:i], float(grid.t[i]))
    return JointPath(grid.t, qs, None)


def joint_ratios(path: JointPath, v_max: np.ndarray, a_max: np.ndarray,
                 j_max: np.ndarray) -> dict[str, tuple[float, int]]:
    """Peak / limit of the joint velocity, acceleration and jerk along a joint path.

    The samples are interpolated by a quintic spline (C4, so the jerk is continuous) and its
    derivatives evaluated on a grid four times finer than the samples.

    Parameters
    ----------
    path : JointPath
        From :func:`resolve_joint_path`, at the plan's own timing.
    v_max, a_max, j_max : numpy.ndarray, shape (7,)
        Joint limits (rad/s, rad/s^2, rad/s^3).

    Returns
    -------
    dict of str to (float, int)
        ``{"joint_velocity": (ratio, 1), "joint_acceleration": (ratio, 2),
        "joint_jerk": (ratio, 3)}`` (the worst joint each), ready for :func:`time_scaling`;
        empty if the path has fewer than 6 samples.
    """
    if path.t.size < 6:
        return {}
    spline = make_interp_spline(path.t, path.q, k=5, axis=0)
    grid = np.linspace(path.t[0], path.t[-1], 4 * path.t.size)
    return {
        "joint_velocity": (float((np.abs(spline(grid, 1)) / v_max).max()), 1),
        "joint_acceleration": (float((np.abs(spline(grid, 2)) / a_max).max()), 2),
        "joint_jerk": (float((np.abs(spline(grid, 3)) / j_max).max()), 3),
    }


class JointBrake:
    """Bring the joints to rest within their acceleration and jerk limits (ruckig, online).

    Ruckig's velocity interface with a zero target velocity is the time-optimal jerk-limited
    stop; one update per control tick yields the joint reference to track while braking.

    Parameters
    ----------
    a_max, j_max : numpy.ndarray, shape (n_joints,)
        Joint acceleration (rad/s^2) and jerk (rad/s^3) limits.
    dt : float
        Control period (s).
    """

    def __init__(self, a_max: np.ndarray, j_max: np.ndarray, dt: float) -> None:
        n = int(np.size(a_max))
        self.a_max = np.asarray(a_max, float)
        self._otg = ruckig.Ruckig(n, dt)
        self._inp = ruckig.InputParameter(n)
        self._out = ruckig.OutputParameter(n)
        self._inp.control_interface = ruckig.ControlInterface.Velocity
        self._inp.max_velocity = [np.inf] * n
        self._inp.max_acceleration = self.a_max.tolist()
        self._inp.max_jerk = np.asarray(j_max, float).tolist()
        self._inp.target_velocity = [0.0] * n
        self._inp.target_acceleration = [0.0] * n
        self.done = False

    def start(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> None:
        """Start braking from joint state ``q`` (rad), ``dq`` (rad/s), ``ddq`` (rad/s^2).

        The acceleration is clipped to the limits: ruckig needs a state it can act from, and
        an over-limit measured acceleration is a transient it cannot be asked to keep.
        """
        self._inp.current_position = np.asarray(q, float).tolist()
        self._inp.current_velocity = np.asarray(dq, float).tolist()
        self._inp.current_acceleration = np.clip(ddq, -self.a_max, self.a_max).tolist()
        self._otg.reset()
        self.done = False

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The braking reference one period later: ``(q, dq, ddq)``, each ``(n_joints,)``.

        Raises
        ------
        ShapingError
            If ruckig rejects the state.
        """
        try:
            result = self._otg.update(self._inp, self._out)
        except ruckig.RuckigError as exc:
            raise ShapingError(f"ruckig could not plan the joint stop: {exc}") from exc
        out = self._out
        state = (np.array(out.new_position), np.array(out.new_velocity),
                 np.array(out.new_acceleration))
        out.pass_to_input(self._inp)
        self.done = result == ruckig.Result.Finished
        return state
