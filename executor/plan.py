"""Cartesian plans: TCP positions (and optionally orientations) over time, in the base frame.

A :class:`Plan` is what any planner hands the executor: strictly increasing times (s), TCP
positions (m) and, optionally, unit quaternions ``(x, y, z, w)``. It loads from arrays, from a CSV
file with header ``t,x,y,z`` (optionally ``qx,qy,qz,qw``) or from an NPZ archive with ``t``,
``position`` and optionally ``orientation``. :class:`executor.reference.PlanCurve` interpolates it
(C2), so the reference on the control grid has the velocity, acceleration and jerk the shaper
and the time scaling need.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from executor.errors import PlanError
from executor.reference import PlanCurve, SampledPlan

POSITION_COLUMNS = ("t", "x", "y", "z")
ORIENTATION_COLUMNS = ("qx", "qy", "qz", "qw")

# Quaternions further than this from unit norm are rejected rather than silently renormalized:
# they are more likely a column mix-up than rounding.
_QUATERNION_NORM_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class Plan:
    """A Cartesian TCP plan in the robot base frame.

    Parameters
    ----------
    t : numpy.ndarray, shape (n_points,)
        Strictly increasing times (s), ``n_points >= 2``.
    position : numpy.ndarray, shape (n_points, 3)
        TCP positions (m).
    orientation : numpy.ndarray, shape (n_points, 4), optional
        TCP orientations as unit quaternions ``(x, y, z, w)``; None leaves the orientation free.
    source : str
        Where the plan came from (a file name), used in error messages.

    Raises
    ------
    PlanError
        On a wrong shape, NaN or infinity, non-increasing times or non-unit quaternions.
    """

    t: np.ndarray
    position: np.ndarray
    orientation: np.ndarray | None = None
    source: str = "plan arrays"

    def __post_init__(self) -> None:
        where = self.source
        t = _as_float(self.t, "t", where)
        position = _as_float(self.position, "position", where)
        if t.ndim != 1 or t.size < 2:
            raise PlanError(f"{where}: t must be a 1-D array of at least 2 times (s), "
                            f"got shape {t.shape}")
        if position.shape != (t.size, 3):
            raise PlanError(f"{where}: position must have shape ({t.size}, 3) to match t, "
                            f"got {position.shape}")
        _check_finite(t[:, None], "t", where)
        _check_finite(position, "position", where)
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise PlanError(f"{where}: times must be strictly increasing, but t[{k + 1}] = "
                            f"{t[k + 1]:g} s follows t[{k}] = {t[k]:g} s")
        orientation = None
        if self.orientation is not None:
            orientation = _as_float(self.orientation, "orientation", where)
            if orientation.shape != (t.size, 4):
                raise PlanError(f"{where}: orientation must have shape ({t.size}, 4) "
                                f"(quaternions x, y, z, w), got {orientation.shape}")
            _check_finite(orientation, "orientation", where)
            norms = np.linalg.norm(orientation, axis=1)
            bad = np.abs(norms - 1.0) > _QUATERNION_NORM_TOL
            if np.any(bad):
                k = int(np.argmax(bad))
                raise PlanError(f"{where}: orientation row {k} has norm {norms[k]:.4g}; "
                                "quaternions (x, y, z, w) must have unit norm")
            orientation = orientation / norms[:, None]
        for arr in (t, position, orientation):
            if arr is not None:
                arr.flags.writeable = False
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "orientation", orientation)

    @property
    def duration(self) -> float:
        """Time from the first to the last point (s)."""
        return float(self.t[-1] - self.t[0])

    @property
    def n_points(self) -> int:
        """Number of plan points."""
        return int(self.t.size)

    def sample(self, rate_hz: float, time_scale: float = 1.0) -> SampledPlan:
        """Resample the plan onto a control grid, optionally slowed down by ``time_scale``.

        ``PlanCurve(plan).sample(rate_hz, time_scale)``: see
        :meth:`executor.reference.PlanCurve.sample`.
        """
        return PlanCurve(self).sample(rate_hz, time_scale)

    def to_csv(self, path: str | Path) -> None:
        """Write the plan as CSV with header ``t,x,y,z`` (plus ``qx,qy,qz,qw`` if oriented).

        Parameters
        ----------
        path : str or pathlib.Path
            Destination file (overwritten).
        """
        columns = {"t": self.t, "x": self.position[:, 0], "y": self.position[:, 1],
                   "z": self.position[:, 2]}
        if self.orientation is not None:
            columns.update(zip(ORIENTATION_COLUMNS, self.orientation.T, strict=True))
        # pandas writes Python's shortest repr of each float, which round-trips exactly.
        pd.DataFrame(columns).to_csv(path, index=False)

    def to_npz(self, path: str | Path) -> None:
        """Write the plan as NPZ with arrays ``t``, ``position`` (and ``orientation``).

        Parameters
        ----------
        path : str or pathlib.Path
            Destination file (overwritten).
        """
        arrays = {"t": self.t, "position": self.position}
        if self.orientation is not None:
            arrays["orientation"] = self.orientation
        with open(path, "wb") as fh:
            np.savez(fh, **arrays)


def circle_plan(center: tuple[float, float, float] = (0.45, 0.0, 0.45), radius: float = 0.05,
                frequency_hz: float = 0.25, turns: float = 2.0, ease_s: float = 1.0,
                rate_hz: float = 100.0) -> Plan:
    """A circle in the base frame's y-z plane (facing the robot) that starts and ends at rest.

    The phase advances at ``2 pi frequency_hz`` rad/s, reached from rest and brought back to
    rest by quintic smoothstep ramps of the angular rate lasting ``ease_s`` each (the rate's
    first and second derivatives vanish at both ends of a ramp, so the acceleration is
    continuous and the jerk bounded). The ramps add ``ease_s`` to the duration:
    ``T = turns / frequency_hz + ease_s``.

    Parameters
    ----------
    center : tuple of float
        Circle centre (m).
    radius : float
        Radius (m); the default draws a circle 10 cm across.
    frequency_hz : float
        Turns per second at full speed (Hz).
    turns : float
        Number of turns, > 0.
    ease_s : float
        Duration of each ramp (s), in ``[0, turns / frequency_hz]`` (0 starts and stops
        abruptly).
    rate_hz : float
        Sampling rate of the plan points (Hz).

    Returns
    -------
    Plan
        Positions only; starts at ``center + (0, radius, 0)``.

    Raises
    ------
    PlanError
        On a non-positive radius, frequency, number of turns or rate, or an ease time out of
        range.
    """
    if not (radius > 0 and frequency_hz > 0 and turns > 0 and rate_hz > 0
            and 0 <= ease_s <= turns / frequency_hz):
        raise PlanError(f"circle_plan: need radius, frequency_hz, turns, rate_hz > 0 and "
                        f"0 <= ease_s <= turns / frequency_hz, got {radius}, {frequency_hz}, "
                        f"{turns}, {rate_hz}, {ease_s}")
    omega = 2.0 * np.pi * frequency_hz
    duration = turns / frequency_hz + ease_s
    t = np.linspace(0.0, duration, int(round(duration * rate_hz)) + 1)
    if ease_s > 0:
        ramp = _smoothstep_integral
        u_in = np.clip(t / ease_s, 0.0, 1.0)
        u_out = np.clip((duration - t) / ease_s, 0.0, 1.0)
        total = omega * (duration - ease_s)
        phase = np.where(
            t < ease_s, omega * ease_s * ramp(u_in),
            np.where(t > duration - ease_s, total - omega * ease_s * ramp(u_out),
                     omega * (t - 0.5 * ease_s)))
    else:
        phase = omega * t
    position = np.asarray(center, float) + radius * np.column_stack(
        [np.zeros_like(t), np.cos(phase), np.sin(phase)])
    return Plan(t, position, source=f"circle_plan(radius={radius}, frequency_hz={frequency_hz})")


def load_plan(path: str | Path) -> Plan:
    """Load a plan from a ``.csv`` or ``.npz`` file.

    CSV: header ``t,x,y,z`` or ``t,x,y,z,qx,qy,qz,qw`` (any column order), one row per point,
    seconds and metres in the base frame. NPZ: arrays ``t`` (n,), ``position`` (n, 3) and
    optionally ``orientation`` (n, 4), quaternions ``(x, y, z, w)``.

    Parameters
    ----------
    path : str or pathlib.Path
        Plan file.

    Returns
    -------
    Plan

    Raises
    ------
    PlanError
        If the file is missing, has an unknown suffix or malformed content; the message names
        the file and the problem.
    """
    path = Path(path)
    if not path.is_file():
        raise PlanError(f"{path}: no such plan file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _load_csv(path)
    if suffix == ".npz":
        return _load_npz(path)
    raise PlanError(f"{path}: unknown plan format {suffix!r}; use .csv (t,x,y,z[,qx,qy,qz,qw]) "
                    "or .npz (t, position[, orientation])")


def _load_csv(path: Path) -> Plan:
    try:
        frame = pd.read_csv(path, skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise PlanError(f"{path}: not a readable CSV plan ({exc})") from exc
    columns = [str(c).strip() for c in frame.columns]
    frame.columns = columns
    wanted = set(POSITION_COLUMNS)
    if set(ORIENTATION_COLUMNS) & set(columns):
        wanted |= set(ORIENTATION_COLUMNS)
    if set(columns) != wanted or len(columns) != len(wanted):
        raise PlanError(
            f"{path}: columns {columns}; expected header t,x,y,z or t,x,y,z,qx,qy,qz,qw "
            f"(missing {sorted(wanted - set(columns))}, unexpected "
            f"{sorted(set(columns) - wanted)})"
        )
    numeric = frame.apply(pd.to_numeric, errors="coerce")
    not_numeric = numeric.isna() & frame.notna()
    if not_numeric.to_numpy().any():
        row, col = np.argwhere(not_numeric.to_numpy())[0]
        raise PlanError(f"{path}: row {row + 1} column {columns[col]!r} is not a number "
                        f"({frame.iat[row, col]!r})")
    orientation = None
    if "qx" in columns:
        orientation = numeric[list(ORIENTATION_COLUMNS)].to_numpy(float)
    return Plan(
        t=numeric["t"].to_numpy(float),
        position=numeric[["x", "y", "z"]].to_numpy(float),
        orientation=orientation,
        source=str(path),
    )


def _load_npz(path: Path) -> Plan:
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {key: archive[key] for key in archive.files}
    except (OSError, ValueError) as exc:
        raise PlanError(f"{path}: not a readable NPZ plan ({exc})") from exc
    missing = {"t", "position"} - set(arrays)
    unexpected = set(arrays) - {"t", "position", "orientation"}
    if missing or unexpected:
        raise PlanError(f"{path}: arrays {sorted(arrays)}; expected t, position and optionally "
                        f"orientation (missing {sorted(missing)}, unexpected "
                        f"{sorted(unexpected)})")
    return Plan(t=arrays["t"], position=arrays["position"],
                orientation=arrays.get("orientation"), source=str(path))


def _smoothstep_integral(u: np.ndarray) -> np.ndarray:
    """Integral from 0 to ``u`` of the quintic smoothstep ``6u^5 - 15u^4 + 10u^3``."""
    return u**6 - 3.0 * u**5 + 2.5 * u**4


def _as_float(value: object, name: str, where: str) -> np.ndarray:
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PlanError(f"{where}: {name} must be numeric ({exc})") from exc


def _check_finite(values: np.ndarray, name: str, where: str) -> None:
    bad = ~np.isfinite(values)
    if np.any(bad):
        row = int(np.argwhere(bad)[0][0])
        raise PlanError(f"{where}: {name} row {row} is {values[row].tolist()}; NaN and "
                        "infinity are not allowed")


__all__ = ["ORIENTATION_COLUMNS", "POSITION_COLUMNS", "Plan", "SampledPlan", "circle_plan",
           "load_plan"]
