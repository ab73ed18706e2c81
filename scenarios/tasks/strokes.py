"""Human-like synthetic demonstrations: overlapping minimum-jerk strokes through via points.

Kinesthetic teaching is modelled by the stroke-superposition model of human arm movement
(Flash & Hogan 1985; Flash & Henis 1991): a motion through via points ``p_0 ... p_K`` is the sum
of K point-to-point minimum-jerk strokes,

    y(t) = p_0 + sum_k (p_{k+1} - p_k) s((t - t_k) / D_k),   s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,

with ``tau`` clipped to [0, 1]. Each stroke starts before the previous one has finished, by a
fraction ``o_k`` in [0, 0.5] of the shorter of the two (onset ``t_{k+1} = t_k + D_k - o_k
min(D_k, D_{k+1})``), so the hand does not stop at via points but rounds them off, which is what
makes the curls smooth. Because ``o_k <= 0.5``, when stroke k ends every earlier stroke has ended
and only stroke k + 1 is under way, so a long stroke never drags the hand past several short ones
and the motion passes within ``s(o_k) |p_{k+2} - p_{k+1}|`` of each via point. The result is C2,
starts and ends at rest and has bell-shaped speed profiles; without overlap it passes exactly
through every via point, at rest.

Human variability enters through the scenario's via points (where the person happens to move)
and through this module: each stroke lasts ``D_k = (base_duration + |p_{k+1} - p_k| / mean_speed)
* exp(U(-speed_jitter, speed_jitter))`` s (longer strokes take longer, with a Fitts-like offset;
the jitter is bounded so that no stroke is implausibly fast), each overlap is jittered uniformly
by ``+- overlap_jitter``, the recording starts and ends with a short rest of random length, and
the recorder adds white Gaussian sensor noise (``noise_std``, 0.5 mm by default) at a fixed
sampling rate. Every draw comes from the Generator passed in; demonstration
``k`` of a set uses its own child generator ``rng.spawn(n)[k]``, split again into context, motion
and noise streams, so a noise-free set (``noise_std = 0``) has exactly the motions of the noisy
one and the first ``m`` demonstrations of a set of ``n`` are those of a set of ``m``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from scenarios.demos.container import Demos, as_generator
from scenarios.errors import ScenarioInputError

SYNTHETIC_SOURCE = "synthetic (seeded)"


def minimum_jerk(tau: np.ndarray, order: int = 0) -> np.ndarray:
    """Normalized minimum-jerk profile ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` or a derivative.

    The rest-to-rest motion from 0 to 1 in unit time minimizing the integral of the squared jerk
    (Flash & Hogan 1985). ``tau`` is clipped to [0, 1], so the profile is 0 before and 1 after the
    stroke and its first two derivatives vanish there.

    Parameters
    ----------
    tau : ndarray
        Normalized time, any shape.
    order : {0, 1, 2}
        Derivative order with respect to ``tau``.

    Returns
    -------
    ndarray
        Same shape as ``tau``.
    """
    tau = np.clip(tau, 0.0, 1.0)
    if order == 0:
        return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    if order == 1:
        return 30.0 * tau**2 * (1.0 - tau) ** 2
    if order == 2:
        return 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    raise ScenarioInputError(f"order must be 0, 1 or 2, got {order!r}")


@dataclass(frozen=True, eq=False)
class StrokePlan:
    """A motion as overlapping minimum-jerk strokes between consecutive via points.

    Parameters
    ----------
    via_points : ndarray
        ``(n_strokes + 1, d)`` m; stroke ``k`` moves by ``via_points[k + 1] - via_points[k]``.
    onsets : ndarray
        ``(n_strokes,)`` s, start time of each stroke.
    durations : ndarray
        ``(n_strokes,)`` s, duration of each stroke (> 0).
    """

    via_points: np.ndarray
    onsets: np.ndarray
    durations: np.ndarray

    def __post_init__(self) -> None:
        via = np.asarray(self.via_points, dtype=float)
        onsets = np.asarray(self.onsets, dtype=float)
        durations = np.asarray(self.durations, dtype=float)
        if via.ndim != 2 or via.shape[0] < 2:
            raise ScenarioInputError(f"via_points has shape {via.shape}; expected (n_strokes+1, d)")
        n = via.shape[0] - 1
        if onsets.shape != (n,) or durations.shape != (n,):
            raise ScenarioInputError(
                f"onsets {onsets.shape} and durations {durations.shape} must both be ({n},)"
            )
        if not (np.isfinite(via).all() and np.isfinite(onsets).all() and (durations > 0).all()):
            raise ScenarioInputError("via points and onsets must be finite, durations > 0")
        object.__setattr__(self, "via_points", via)
        object.__setattr__(self, "onsets", onsets)
        object.__setattr__(self, "durations", durations)

    @property
    def end_time(self) -> float:
        """s, when the last stroke finishes."""
        return float(np.max(self.onsets + self.durations))

    def shifted(self, delay: float) -> StrokePlan:
        """The same motion started ``delay`` s later."""
        return StrokePlan(self.via_points, self.onsets + delay, self.durations)

    def evaluate(self, times: np.ndarray, order: int = 0) -> np.ndarray:
        """Position (order 0, m), velocity (1, m/s) or acceleration (2, m/s^2) at ``times``.

        Parameters
        ----------
        times : ndarray
            ``(n_steps,)`` s.
        order : {0, 1, 2}
            Time-derivative order.

        Returns
        -------
        ndarray
            ``(n_steps, d)``.
        """
        times = np.asarray(times, dtype=float)
        tau = (times[:, None] - self.onsets[None, :]) / self.durations[None, :]
        gains = minimum_jerk(tau, order) / self.durations[None, :] ** order
        out = gains @ np.diff(self.via_points, axis=0)
        return out + self.via_points[0] if order == 0 else out


def plan_strokes(
    via_points: np.ndarray,
    rng: np.random.Generator,
    *,
    mean_speed: float = 0.25,
    base_duration: float = 0.2,
    overlap: float | Sequence[float] | np.ndarray = 0.3,
    speed_jitter: float = 0.15,
    overlap_jitter: float = 0.05,
) -> StrokePlan:
    """Time a human-like motion through ``via_points`` (see the module docstring).

    Parameters
    ----------
    via_points : ndarray
        ``(n_strokes + 1, d)`` m.
    rng : numpy.random.Generator
        Source of the timing variability.
    mean_speed : float
        m/s, stroke length over its duration beyond ``base_duration``; the peak speed of one
        stroke is 1.875 times its average speed.
    base_duration : float
        s, duration of a vanishingly short stroke.
    overlap : float or array_like
        Fraction in [0, 0.5] of the shorter of two consecutive strokes during which both run; a
        scalar or one per junction ``(n_strokes - 1,)``. 0 stops at the via point.
    speed_jitter : float
        Half-width of the uniform jitter of the log of each stroke's duration (bounded, so that
        no stroke is implausibly fast).
    overlap_jitter : float
        Half-width of the uniform jitter added to each overlap (the result is kept in [0, 0.5]).

    Returns
    -------
    StrokePlan
        First onset at 0 s.
    """
    via = np.asarray(via_points, dtype=float)
    if via.ndim != 2 or via.shape[0] < 2 or not np.isfinite(via).all():
        raise ScenarioInputError(f"via_points must be finite (n_strokes+1, d), got {via.shape}")
    if mean_speed <= 0 or base_duration <= 0 or speed_jitter < 0 or overlap_jitter < 0:
        raise ScenarioInputError("mean_speed and base_duration must be > 0, jitters >= 0")
    n = via.shape[0] - 1
    overlaps = np.asarray(overlap, dtype=float)
    if overlaps.ndim > 1 or overlaps.size not in (1, n - 1):
        raise ScenarioInputError(f"overlap must be a scalar or ({n - 1},), got {overlaps.shape}")
    overlaps = np.broadcast_to(overlaps, (n - 1,))
    if ((overlaps < 0) | (overlaps > 0.5)).any():
        raise ScenarioInputError(f"overlaps must lie in [0, 0.5], got {overlaps}")
    lengths = np.linalg.norm(np.diff(via, axis=0), axis=1)
    durations = (base_duration + lengths / mean_speed) * np.exp(
        rng.uniform(-1, 1, n) * speed_jitter
    )
    jitter = rng.uniform(-overlap_jitter, overlap_jitter, overlaps.shape)
    overlaps = np.clip(overlaps + jitter, 0.0, 0.5)
    shorter = np.minimum(durations[:-1], durations[1:])
    onsets = np.concatenate([[0.0], np.cumsum(durations[:-1] - overlaps * shorter)])
    return StrokePlan(via, onsets, durations)


def record(
    plan: StrokePlan,
    rng: np.random.Generator,
    *,
    rate: float,
    hold: float,
    noise_std: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Sample ``plan`` like a recorder: uniform ``rate`` Hz from 0 s until ``hold`` s after the end.

    Returns
    -------
    times : ndarray
        ``(n_steps,)`` s, from 0.
    positions : ndarray
        ``(n_steps, d)`` m, with white Gaussian noise of ``noise_std`` m per coordinate.
    """
    n_steps = int(np.floor((plan.end_time + hold) * rate)) + 1
    times = np.arange(n_steps) / rate
    positions = plan.evaluate(times)
    if noise_std > 0:
        positions = positions + rng.normal(scale=noise_std, size=positions.shape)
    return times, positions


def synthesize(
    n_demos: int,
    rng: np.random.Generator | int | None,
    *,
    plan_demo: Callable[[np.ndarray | None, np.random.Generator], StrokePlan],
    draw_context: Callable[[np.random.Generator], np.ndarray | None],
    context_names: tuple[str, ...],
    rate: float,
    noise_std: float,
    rest: tuple[float, float] = (0.2, 0.5),
) -> Demos:
    """Draw a demonstration set: a context, a motion and a noisy recording per demonstration.

    Parameters
    ----------
    n_demos : int
        Number of demonstrations.
    rng : numpy.random.Generator, int or None
        Seed of every draw (None: the fixed default seed).
    plan_demo : callable
        ``plan_demo(context, rng) -> StrokePlan`` for one demonstration (first onset at 0).
    draw_context : callable
        ``draw_context(rng) -> (d_s,) array or None``.
    context_names : tuple of str
        Names of the context variables (empty without context).
    rate : float
        Hz, sampling rate of the recorder.
    noise_std : float
        m, standard deviation of the sensor noise.
    rest : (float, float)
        s, range of the uniform random rest before the motion and after it.

    Returns
    -------
    Demos
        With ``source == "synthetic (seeded)"``.
    """
    if not (np.isfinite(rate) and rate > 0 and np.isfinite(noise_std) and noise_std >= 0):
        raise ScenarioInputError(
            f"rate must be > 0 Hz and noise_std >= 0 m, got {rate}, {noise_std}"
        )
    rng = as_generator(rng)
    times, positions, contexts = [], [], []
    for child in rng.spawn(n_demos):
        context_rng, motion_rng, noise_rng = child.spawn(3)
        context = draw_context(context_rng)
        lead, hold = motion_rng.uniform(*rest, size=2)
        plan = plan_demo(context, motion_rng).shifted(lead)
        t, y = record(plan, noise_rng, rate=rate, hold=hold, noise_std=noise_std)
        times.append(t)
        positions.append(y)
        contexts.append(context)
    return Demos(
        times=times,
        positions=positions,
        contexts=None if contexts[0] is None else np.stack(contexts),
        context_names=context_names,
        source=SYNTHETIC_SOURCE,
    )


def horizontal_direction(vector: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Unit ``(3,)`` direction of the horizontal part of ``vector``; ``fallback`` if it vanishes."""
    flat = np.array([vector[0], vector[1], 0.0])
    norm = np.linalg.norm(flat)
    return flat / norm if norm > 1e-9 else np.asarray(fallback, dtype=float)
