"""Cut candidates from a filtration of the radius of curvature R(t) (Sect. 3.2, Eqs. (17)-(18)).

A peak of R(t) marks where the trajectory straightens out between two curling regions. The
filtration sweeps a horizontal level eps from ``eps_min = min R + span/20`` to
``eps_max = max R - span/20`` (Eq. (18)). At every level the samples with R > eps form runs; the
two ends of a run are the rising and falling crossings of one peak, so a run is one candidate,
never two. Runs nest as eps grows: a run splits where it passes a valley and dies just above its
peak. Each run that dies (or survives up to ``eps_max``, e.g. a plateau of clipped radii) gives a
candidate at its peak, with the highest level at which it is still crossed. A candidate is kept
if that level is at least ``mean(R) + std(R)`` (the paper's threshold).

Persistence follows the elder rule of 0-dimensional persistent homology of the superlevel sets:
a peak is "born" as its own run at the level where it splits off a run holding a higher peak
(or at ``eps_min`` for the highest peak), and persistence = highest level - birth level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from model.errors import InvalidInputError

from ._validation import as_finite_array, as_positive_int

__all__ = ["Candidate", "Filtration", "filtration_candidates"]

# A radius profile whose span is below this fraction of its mean magnitude is constant up to
# rounding (an exact circle or helix): it has no peaks, hence no candidates.
_FLAT_RTOL = 1e-9


@dataclass(frozen=True)
class Candidate:
    """One cut candidate: a peak of R(t).

    Attributes
    ----------
    index : int
        Sample index of the peak (the middle of a plateau of equal maxima).
    max_level : float
        Highest filtration level (m) at which the peak is still crossed.
    birth_level : float
        Level (m) at which the peak's run became its own (elder rule).
    persistence : float
        ``max_level - birth_level`` (m).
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
        Tested levels eps (m), from ``eps_min`` to ``eps_max`` (Eq. (18)); empty for flat R.
    threshold : float
        ``mean(R) + std(R)`` (m): minimum ``max_level`` of a kept candidate.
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


def filtration_candidates(radius: ArrayLike, n_levels: int = 100, margin: int = 3) -> Filtration:
    """Cut candidates of a radius-of-curvature profile by filtration (Sect. 3.2, Eqs. (17)-(18)).

    Parameters
    ----------
    radius : array_like, shape (n_steps,)
        Radius of curvature R(t) (m) of the mean trajectory, already clipped (finite).
    n_levels : int, default 100
        Number of levels eps between ``eps_min`` and ``eps_max`` (>= 2).
    margin : int, default 3
        Candidates closer than ``margin`` samples to either end are dropped: the part they
        would cut off is too short to fit a plane.

    Returns
    -------
    Filtration
        Levels, threshold, kept and rejected candidates.

    Raises
    ------
    InvalidInputError
        If ``radius`` is not a finite 1-D array of at least 3 samples, or holds negative values.
    """
    r = as_finite_array(radius, "radius", ndim=1)
    n_levels = as_positive_int(n_levels, "n_levels", minimum=2)
    margin = as_positive_int(margin, "margin", minimum=1)
    if len(r) < 3:
        raise InvalidInputError(f"radius needs at least 3 samples, got {len(r)}")
    if np.any(r < 0):
        raise InvalidInputError("radius must be >= 0 (a radius of curvature, m)")
    threshold = float(r.mean() + r.std())
    lo, hi = float(r.min()), float(r.max())
    span = hi - lo
    if span <= _FLAT_RTOL * max(float(np.abs(r).mean()), np.finfo(float).tiny):
        return Filtration(np.empty(0), threshold, (), ())
    levels = np.linspace(lo + span / 20.0, hi - span / 20.0, n_levels)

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
