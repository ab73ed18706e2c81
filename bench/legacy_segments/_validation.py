"""Input checks shared by the model's entry points.

Every public function converts and checks its arguments here, so bad input stops at the
boundary with an :class:`~model.errors.InvalidInputError` that says what to fix, and nothing
downstream ever sees NaN.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from model.errors import InvalidInputError

__all__ = [
    "as_finite_array",
    "as_points",
    "as_increasing_times",
    "as_positive_int",
    "as_nonnegative_float",
    "as_positive_float",
    "check_rng",
]


def as_finite_array(
    x,
    name: str,
    ndim: int | Sequence[int] | None = None,
    last: int | Sequence[int] | None = None,
    min_ndim: int | None = None,
) -> np.ndarray:
    """Convert ``x`` to a float64 array and check its dimensions and finiteness.

    Parameters
    ----------
    x : array_like
        The input.
    name : str
        Argument name used in error messages.
    ndim : int or sequence of int, optional
        Allowed numbers of dimensions.
    last : int or sequence of int, optional
        Allowed sizes of the last axis.
    min_ndim : int, optional
        Minimum number of dimensions.

    Returns
    -------
    numpy.ndarray
        ``x`` as float64.

    Raises
    ------
    InvalidInputError
        If ``x`` is not numeric, has the wrong shape, or holds NaN/inf.
    """
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric array, got {type(x).__name__}") from exc
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if arr.ndim not in allowed:
            raise InvalidInputError(
                f"{name} must have {' or '.join(map(str, allowed))} dimension(s), "
                f"got shape {arr.shape}"
            )
    if min_ndim is not None and arr.ndim < min_ndim:
        raise InvalidInputError(
            f"{name} must have at least {min_ndim} dimension(s), got shape {arr.shape}"
        )
    if last is not None:
        allowed = (last,) if isinstance(last, int) else tuple(last)
        if arr.ndim == 0 or arr.shape[-1] not in allowed:
            raise InvalidInputError(
                f"{name} must have last axis of size {' or '.join(map(str, allowed))}, "
                f"got shape {arr.shape}"
            )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} holds NaN or inf; remove or interpolate those entries")
    return arr


def as_points(x, name: str, min_points: int = 1) -> np.ndarray:
    """Check a polyline ``(n_points, 3)``; 2-D points ``(n_points, 2)`` are padded with z = 0.

    Raises
    ------
    InvalidInputError
        On a wrong shape, NaN/inf, or fewer than ``min_points`` points.
    """
    arr = as_finite_array(x, name, ndim=2, last=(2, 3))
    if arr.shape[1] == 2:
        arr = np.column_stack([arr, np.zeros(len(arr))])
    if len(arr) < min_points:
        raise InvalidInputError(f"{name} needs at least {min_points} points, got {len(arr)}")
    return np.ascontiguousarray(arr)


def as_increasing_times(t, name: str = "times", n: int | None = None) -> np.ndarray:
    """Check a strictly increasing 1-D time vector (s), optionally of length ``n``.

    Raises
    ------
    InvalidInputError
        If ``t`` is not 1-D, has the wrong length, holds NaN/inf, or does not increase.
    """
    arr = as_finite_array(t, name, ndim=1)
    if n is not None and len(arr) != n:
        raise InvalidInputError(f"{name} has {len(arr)} entries but the data has {n} steps")
    if len(arr) >= 2 and np.any(np.diff(arr) <= 0):
        bad = int(np.argmax(np.diff(arr) <= 0))
        raise InvalidInputError(
            f"{name} must be strictly increasing; entry {bad + 1} ({arr[bad + 1]!r}) "
            f"does not exceed entry {bad} ({arr[bad]!r})"
        )
    return arr


def as_positive_int(x, name: str, minimum: int = 1) -> int:
    """Check an integer ``>= minimum``."""
    if isinstance(x, bool) or not isinstance(x, int | np.integer):
        raise InvalidInputError(f"{name} must be an integer, got {x!r}")
    if x < minimum:
        raise InvalidInputError(f"{name} must be >= {minimum}, got {x}")
    return int(x)


def as_nonnegative_float(x, name: str) -> float:
    """Check a finite float ``>= 0``."""
    try:
        val = float(x)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a number, got {x!r}") from exc
    if not np.isfinite(val) or val < 0:
        raise InvalidInputError(f"{name} must be finite and >= 0, got {x!r}")
    return val


def as_positive_float(x, name: str) -> float:
    """Check a finite float ``> 0``."""
    val = as_nonnegative_float(x, name)
    if val == 0:
        raise InvalidInputError(f"{name} must be > 0, got {x!r}")
    return val


def check_rng(rng) -> np.random.Generator:
    """Require a :class:`numpy.random.Generator` (seeded by the caller for reproducibility)."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError(
            f"rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(0)), "
            f"got {type(rng).__name__}"
        )
    return rng


def as_demos(demos, times=None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Check demonstrations and their times; return per-demo ``(times_i, positions_i)``.

    Parameters
    ----------
    demos : array_like (n_demos, n_steps, n_dofs) or list of array_like (n_steps_i, n_dofs)
        Demonstrated trajectories.
    times : None, array_like (n_steps,), array_like (n_demos, n_steps), or list of (n_steps_i,)
        Sample times (s) of each demo; None gives each demo uniform times over [0, 1] s.
        One 1-D vector is shared by all demos (they must then have equal lengths).

    Returns
    -------
    times : list of numpy.ndarray, each (n_steps_i,)
        Strictly increasing times, shifted to start at 0 s.
    positions : list of numpy.ndarray, each (n_steps_i, n_dofs)

    Raises
    ------
    InvalidInputError
        On wrong dimensions, mismatched n_dofs or lengths, NaN/inf, or non-increasing times.
    """
    if isinstance(demos, list | tuple):
        ys = [as_finite_array(y, f"demos[{k}]", ndim=2) for k, y in enumerate(demos)]
    else:
        arr = as_finite_array(demos, "demos", ndim=3)
        ys = list(arr)
    if not ys:
        raise InvalidInputError("demos is empty")
    n_dofs = ys[0].shape[1]
    for k, y in enumerate(ys):
        if y.shape[1] != n_dofs or n_dofs == 0:
            raise InvalidInputError(
                f"demos[{k}] has {y.shape[1]} DoFs but demos[0] has {n_dofs}; all demos must "
                f"share one (n_steps_i, n_dofs) layout"
            )
    if times is None:
        grids = {n: np.linspace(0.0, 1.0, n) for n in {len(y) for y in ys}}
        ts = [grids[len(y)] for y in ys]
    elif isinstance(times, list | tuple) and len(times) and np.ndim(times[0]) == 1:
        if len(times) != len(ys):
            raise InvalidInputError(f"times lists {len(times)} demos but demos has {len(ys)}")
        ts = [as_increasing_times(t, f"times[{k}]", n=len(y)) for k, (t, y) in
              enumerate(zip(times, ys, strict=True))]
    else:
        t = as_finite_array(times, "times", ndim=(1, 2))
        if t.ndim == 1:
            shared = as_increasing_times(t, "times")
            for k, y in enumerate(ys):
                if len(y) != len(shared):
                    raise InvalidInputError(
                        f"times has {len(shared)} entries but demos[{k}] has {len(y)} steps"
                    )
            ts = [shared] * len(ys)  # one object: the fit sees a shared grid
        else:
            if len(t) != len(ys):
                raise InvalidInputError(f"times has {len(t)} rows but demos has {len(ys)}")
            ts = [as_increasing_times(tk, f"times[{k}]", n=len(y)) for k, (tk, y) in
                  enumerate(zip(t, ys, strict=True))]
    shifted = {}
    for k, (t, y) in enumerate(zip(ts, ys, strict=True)):
        if len(y) < 2:
            raise InvalidInputError(f"demos[{k}] has {len(y)} step(s); a demo needs >= 2")
        if id(t) not in shifted:
            shifted[id(t)] = t - t[0]
        ts[k] = shifted[id(t)]
    return ts, ys


def as_via_points(via_points, n_dofs: int, duration: float):
    """Check ProMP via-points ``[(t, y, cov), ...]``.

    Returns
    -------
    times : numpy.ndarray, shape (k,)
        Via-point times (s) in any order, each within [0, duration].
    y : numpy.ndarray, shape (k * n_dofs,)
        Positions stacked per via-point.
    covs : list of numpy.ndarray, each (n_dofs, n_dofs)
        Symmetric PSD covariances (a scalar c means c I).
    """
    try:
        vps = list(via_points)
    except TypeError as exc:
        raise InvalidInputError("via_points must be an iterable of (t, y, cov)") from exc
    if not vps:
        raise InvalidInputError("via_points is empty")
    times, ys, covs = [], [], []
    for k, vp in enumerate(vps):
        if not isinstance(vp, Sequence) or len(vp) != 3:
            raise InvalidInputError(f"via_points[{k}] must be (t, y, cov), got {vp!r}")
        t = float(as_finite_array(vp[0], f"via_points[{k}] time", ndim=0))
        if not -1e-9 <= t <= duration * (1 + 1e-9):
            raise InvalidInputError(f"via_points[{k}] time {t} s is outside [0, {duration}] s")
        ys.append(as_finite_array(vp[1], f"via_points[{k}] y", ndim=1, last=n_dofs))
        c = as_finite_array(vp[2], f"via_points[{k}] cov", ndim=(0, 2))
        c = c * np.eye(n_dofs) if c.ndim == 0 else c
        if c.shape != (n_dofs, n_dofs) or np.any(np.linalg.eigvalsh(0.5 * (c + c.T)) < 0):
            raise InvalidInputError(
                f"via_points[{k}] cov must be a PSD ({n_dofs}, {n_dofs}) matrix or a scalar >= 0"
            )
        times.append(min(max(t, 0.0), duration))
        covs.append(0.5 * (c + c.T))
    return np.array(times), np.concatenate(ys), covs
