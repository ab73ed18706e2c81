"""Cut candidates from a filtration of a profile along the trajectory (Sect. 3.2, Eqs. (17)-(18)).

The paper filters the radius of curvature R(t): a peak of R marks where the trajectory
straightens out between two curling regions. The same filtration runs on the turning rate of the
unit binormal, whose peaks mark where the osculating plane turns (docs/design.md, "Segment
discovery"). For a profile x(t) the filtration sweeps a horizontal level eps from
``eps_min = min x + span/20`` to ``eps_max = max x - span/20`` (Eq. (18)). At every level the
samples with x > eps form runs; the two ends of a run are the rising and falling crossings of one
peak, so a run is one candidate, never two. Runs nest as eps grows: a run splits where it passes a
valley and dies just above its peak. Each run that dies (or survives up to ``eps_max``, e.g. a
plateau) gives a candidate at its peak, with the highest level at which it is still crossed. A
candidate is kept if that level is at least ``mean(x) + std(x)`` (the paper's threshold), or
reaches ``eps_max`` when mean + std lies above it: a profile that sits near its maximum with a
few dips has mean + std > eps_max, and without that rule no candidate could pass at all.

``log_scale=True`` runs the filtration on log x and reports levels in the units of x (levels
spaced geometrically, threshold exp(mean(log x) + std(log x))). R spans decades (centimetre
curls, metre-long nearly straight stretches), and on a linear scale the single largest radius
sets every level.

Persistence follows the elder rule of 0-dimensional persistent homology of the superlevel sets:
a peak is "born" as its own run at the level where it splits off a run holding a higher peak
(or at ``eps_min`` for the highest peak), and persistence = highest level - birth level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_positive_int
from .errors import InvalidInputError

__all__ = ["Candidate", "Filtration", "filtration_candidates"]

# A profile whose span is below this fraction of its mean magnitude (of its log, on the log
# scale) is constant up to rounding (an exact circle or helix): it has no peaks, no candidates.
_FLAT_RTOL = 1e-9


@dataclass(frozen=True)
class Candidate:
    """One cut candidate: a peak of R(t).

    Attributes
    ----------
    index : int
        Sample index of the peak (the middle of a plateau of equal maxima).
    max_level : float
        Highest filtration level at which the peak is still crossed (units of the profile).
    birth_level : float
        Level at which the peak's run became its own (elder rule).
    persistence : float
        ``max_level - birth_level`` on the filtration's scale: a difference of the profile, or
        ``log(max_level / birth_level)`` with ``log_scale``.
    """

    index: int
    max_level: float
    birth_level: float
    persistence: float


@dataclass(frozen=True)
class Filtration:
    """Result of the filtration of R(t).

    Attributes
    ----------
    levels : ndarray, shape (n_levels,)
        Tested levels eps, from ``eps_min`` to ``eps_max`` (Eq. (18)); empty for a flat profile.
    threshold : float
        Minimum ``max_level`` of a kept candidate: mean + std of the profile (on the log scale
        with ``log_scale``), lowered to ``eps_max`` when it lies above.
    candidates : tuple of Candidate
        Kept candidates, sorted by index, de-duplicated, at least ``margin`` samples from
        either end.
    rejected : tuple of Candidate
        Peaks found but dropped (below the threshold or too close to an end), for plots.
    """

    levels: np.ndarray
    threshold: float
    candidates: tuple[Candidate, ...]
    rejected: tuple[Candidate, ...]

    @property
    def indices(self) -> np.ndarray:
        """Sample indices of the kept candidates, shape (n_candidates,)."""
        return np.array([c.index for c in self.candidates], dtype=int)


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop (exclusive) indices of the runs of True in a 1-D boolean array."""
    edges = np.diff(np.concatenate([[0], mask.view(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _peak_index(radius: np.ndarray, start: int, stop: int) -> int:
    """Index of the maximum of ``radius[start:stop]``; the middle one if several tie."""
    seg = radius[start:stop]
    ties = np.flatnonzero(seg == seg.max())
    return start + int(ties[(len(ties) - 1) // 2])


def filtration_candidates(
    profile: ArrayLike, n_levels: int = 100, margin: int = 3, *, log_scale: bool = False
) -> Filtration:
    """Cut candidates of a profile along the trajectory by filtration (Sect. 3.2, Eqs. (17)-(18)).

    Parameters
    ----------
    profile : array_like, shape (n_steps,)
        The profile x(t): the radius of curvature R(t) (m, with ``log_scale``) or the turning
        rate of the unit binormal (rad per sample) of the mean trajectory; finite.
    n_levels : int, default 100
        Number of levels eps between ``eps_min`` and ``eps_max`` (>= 2).
    margin : int, default 3
        Candidates closer than ``margin`` samples to either end are dropped: the part they
        would cut off is too short to fit a plane.
    log_scale : bool, default False
        Filter log x (x must then be > 0); levels are reported in the units of x.

    Returns
    -------
    Filtration
        Levels, threshold, kept and rejected candidates.

    Raises
    ------
    InvalidInputError
        If ``profile`` is not a finite 1-D array of at least 3 samples, or is not > 0 with
        ``log_scale``.
    """
    x = as_finite_array(profile, "profile", ndim=1)
    n_levels = as_positive_int(n_levels, "n_levels", minimum=2)
    margin = as_positive_int(margin, "margin", minimum=1)
    if len(x) < 3:
        raise InvalidInputError(f"profile needs at least 3 samples, got {len(x)}")
    if log_scale:
        if np.any(x <= 0):
            raise InvalidInputError("a profile filtered on the log scale must be > 0")
        # Flat up to rounding: the log profile varies by less than _FLAT_RTOL.
        result = _filtration(np.log(x), n_levels, margin, flat=_FLAT_RTOL)
        return Filtration(
            np.exp(result.levels),
            float(np.exp(result.threshold)),
            tuple(_exp_candidate(c) for c in result.candidates),
            tuple(_exp_candidate(c) for c in result.rejected),
        )
    return _filtration(x, n_levels, margin,
                       flat=_FLAT_RTOL * max(float(np.abs(x).mean()), np.finfo(float).tiny))


def _exp_candidate(c: Candidate) -> Candidate:
    return Candidate(c.index, float(np.exp(c.max_level)), float(np.exp(c.birth_level)),
                     c.persistence)


def _filtration(r: np.ndarray, n_levels: int, margin: int, flat: float) -> Filtration:
    threshold = float(r.mean() + r.std())
    lo, hi = float(r.min()), float(r.max())
    span = hi - lo
    if span <= flat:
        return Filtration(np.empty(0), threshold, (), ())
    levels = np.linspace(lo + span / 20.0, hi - span / 20.0, n_levels)
    threshold = min(threshold, float(levels[-1]))

    runs = [_runs(r > eps) for eps in levels]
    found: dict[int, Candidate] = {}
    for k, (starts, stops) in enumerate(runs):
        next_max = levels[k + 1] if k + 1 < n_levels else np.inf
        for start, stop in zip(starts, stops, strict=True):
            if r[start:stop].max() > next_max:
                continue  # the run is still crossed at the next level
            peak = _peak_index(r, int(start), int(stop))
            birth = _birth_level(r, levels, runs, k, peak)
            found.setdefault(
                peak, Candidate(peak, float(levels[k]), birth, float(levels[k] - birth))
            )
    kept, rejected = [], []
    for cand in sorted(found.values(), key=lambda c: c.index):
        inside = margin <= cand.index <= len(r) - 1 - margin
        (kept if inside and cand.max_level >= threshold else rejected).append(cand)
    return Filtration(levels, threshold, tuple(kept), tuple(rejected))


def _birth_level(r, levels, runs, k_death: int, peak: int) -> float:
    """Lowest level from which the run holding ``peak`` holds no higher peak (elder rule)."""
    birth = float(levels[k_death])
    for k in range(k_death, -1, -1):
        starts, stops = runs[k]
        j = int(np.searchsorted(starts, peak, side="right")) - 1
        seg = r[starts[j] : stops[j]]
        higher = seg.max() > r[peak] or (
            seg.max() == r[peak] and _peak_index(r, starts[j], stops[j]) != peak
        )
        if higher:
            break
        birth = float(levels[k])
    return birth
