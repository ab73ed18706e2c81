"""Cartesian paths on axes that show them as they are.

A set of paths that lies in a plane normal to a base axis (the handwriting board, planar demos)
is drawn in that plane, with equal scales; any other set in 3-D with equal scales on x, y and z.
Limits come from the paths alone: helper lines (writhe segments, axes of curls) are clipped to
the paths' box, so they never stretch an axis. Every axis is labelled with its unit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

AXIS_NAMES = ("x", "y", "z")
#: A set is planar when its spread along a base axis is below this fraction of its largest spread.
PLANAR_TOLERANCE = 0.02
_MARGIN = 0.05  # of the largest spread, around the paths' box
_END_ON = 0.05  # a line whose in-plane extent is below this fraction of its length is end-on


@dataclass(frozen=True)
class PathView:
    """How a set of paths is drawn (make one with :meth:`of`).

    Attributes
    ----------
    low, high : ndarray, shape (3,)
        m, the box the axes show: the paths' bounding box plus a margin.
    flat_axis : int or None
        The base axis (0, 1, 2 = x, y, z) normal to the paths' plane, or None for 3-D.
    """

    low: np.ndarray
    high: np.ndarray
    flat_axis: int | None

    @classmethod
    def of(cls, paths: Sequence[np.ndarray]) -> PathView:
        """The view of ``paths``, each ``(n_i, 2 or 3)`` m (2-D paths lie in z = 0)."""
        points = np.concatenate([as_xyz(p).reshape(-1, 3) for p in paths])
        low, high = points.min(axis=0), points.max(axis=0)
        spread = high - low
        largest = max(float(spread.max()), 1e-9)
        flat = int(np.argmin(spread))
        flat_axis = flat if spread[flat] <= PLANAR_TOLERANCE * largest else None
        margin = _MARGIN * largest
        return cls(low - margin, high + margin, flat_axis)

    @property
    def planar(self) -> bool:
        """True when the paths are drawn in their plane."""
        return self.flat_axis is not None

    @property
    def shown(self) -> tuple[int, ...]:
        """The base axes shown, horizontal first (all three in 3-D)."""
        if self.flat_axis is None:
            return (0, 1, 2)
        # Seen from behind the robot: y to the left on a board x = const, z up whenever shown.
        return {0: (1, 2), 1: (0, 2), 2: (0, 1)}[self.flat_axis]

    def plane_note(self) -> str:
        """Where the plane is, for a title: ``"plane x = 0.5 m"`` (empty in 3-D)."""
        if self.flat_axis is None:
            return ""
        k = self.flat_axis
        return f"plane {AXIS_NAMES[k]} = {0.5 * (self.low[k] + self.high[k]):.3g} m"

    def add_axes(self, fig: Figure, *position: int) -> Axes:
        """Axes at ``fig.add_subplot(*position)`` showing this view: labels, limits, aspect."""
        if self.flat_axis is None:
            # A cube about the box's centre on a cubic box: one scale for x, y and z.
            centre, half = 0.5 * (self.low + self.high), 0.5 * np.max(self.high - self.low)
            ax = fig.add_subplot(*position, projection="3d")
            ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", xlim=centre[0] + [-half, half],
                   ylim=centre[1] + [-half, half], zlim=centre[2] + [-half, half])
            ax.set_box_aspect((1.0, 1.0, 1.0))
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.set_major_locator(MaxNLocator(5))
            return ax
        ax = fig.add_subplot(*position)
        h, v = self.shown
        ax.set(xlabel=f"{AXIS_NAMES[h]} (m)", ylabel=f"{AXIS_NAMES[v]} (m)",
               xlim=(self.low[h], self.high[h]), ylim=(self.low[v], self.high[v]))
        if self.flat_axis == 0:
            ax.invert_xaxis()  # looking along +x, +y is on the left
        ax.set_aspect("equal", adjustable="box")
        return ax

    def finish(self, fig: Figure, colour_key: tuple[ScalarMappable, str] | None = None) -> None:
        """Lay out a figure of such axes, with a colour bar ``(mappable, label)`` if given.

        Planar views use the compressed layout (made for fixed aspects); 3-D ones fixed
        margins, because matplotlib's layout engines crop the labels of 3-D axes.
        """
        right = 0.95 if colour_key is None else 0.9
        if self.planar:
            fig.set_layout_engine("compressed")
        else:
            fig.subplots_adjust(left=0.0, right=right, bottom=0.04, top=0.86, wspace=0.05)
        if colour_key is not None:
            mappable, label = colour_key
            if self.planar:
                bar = fig.colorbar(mappable, ax=fig.axes, shrink=0.85)
            else:
                bar = fig.colorbar(mappable, cax=fig.add_axes((right + 0.02, 0.15, 0.012, 0.65)))
            bar.set_label(label)

    def coords(self, points: np.ndarray) -> tuple[np.ndarray, ...]:
        """The shown coordinates of ``points`` ``(n, 2 or 3)``, one array per shown axis."""
        p = as_xyz(np.asarray(points, dtype=float)).reshape(-1, 3)
        return tuple(p[:, k] for k in self.shown)

    def plot(self, ax: Axes, points: np.ndarray, *args, **kwargs) -> list:
        """``ax.plot`` of a path ``(n, 2 or 3)`` in this view."""
        return ax.plot(*self.coords(points), *args, **kwargs)

    def scatter(self, ax: Axes, points: np.ndarray, **kwargs):
        """``ax.scatter`` of points ``(n, 2 or 3)`` in this view."""
        return ax.scatter(*self.coords(points), **kwargs)

    def helper_lines(self, ax: Axes, lines: Sequence[np.ndarray], label: str, **kwargs) -> int:
        """Draw every line of ``lines`` (each ``(2, 3)``) clipped to the view's box.

        In a planar view a line along the plane's normal is seen end-on and drawn as a ring at
        its foot. The first line drawn carries ``label``, which also says how many lines are
        seen end-on or lie outside the view (an empty legend entry if all do). Returns the
        number drawn.
        """
        artists, end_on = [], 0
        for ends in lines:
            drawn, seen_end_on = self.helper_line(ax, ends, **kwargs)
            artists += drawn
            end_on += bool(drawn) and seen_end_on
        notes = []
        if end_on:
            notes.append("normal to the plane, seen end-on" if end_on == len(artists)
                         else f"{end_on} seen end-on")
        if len(artists) < len(lines):
            notes.append(f"{len(lines) - len(artists)} of {len(lines)} outside the view")
        full = f"{label} ({'; '.join(notes)})" if notes else label
        if artists:
            artists[0].set_label(full)
        else:
            ax.plot(*([] for _ in self.shown), label=full, **kwargs)
        return len(artists)

    def helper_line(self, ax: Axes, ends: np.ndarray, **kwargs) -> tuple[list, bool]:
        """A straight line between ``ends`` ``(2, 3)``, clipped to the view's box.

        Returns the artists drawn (none for a line outside the box) and whether the line was
        seen end-on (drawn as a ring at its foot in a planar view).
        """
        clipped = clip_to_box(np.asarray(ends, dtype=float), self.low, self.high)
        if clipped is None:
            return [], False
        if self.flat_axis is not None:
            direction = clipped[1] - clipped[0]
            along = np.delete(direction, self.flat_axis)
            if np.linalg.norm(along) <= _END_ON * max(np.linalg.norm(direction), 1e-12):
                style = {k: v for k, v in kwargs.items() if k not in ("lw", "linewidth")}
                foot = clipped.mean(axis=0, keepdims=True)
                return ax.plot(*self.coords(foot), "o", ms=8, mfc="none", mew=2, **style), True
        return self.plot(ax, clipped, **kwargs), False


def as_xyz(p: np.ndarray) -> np.ndarray:
    """Positions ``(..., 2 or 3)`` as ``(..., 3)``; planar data get z = 0."""
    p = np.asarray(p, dtype=float)
    return p if p.shape[-1] == 3 else np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], -1)


def clip_to_box(ends: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray | None:
    """The part of the segment ``ends`` ``(2, 3)`` inside the box ``[low, high]`` (Liang-Barsky).

    Returns the clipped ``(2, 3)`` ends, or None when the segment misses the box.
    """
    start, direction = ends[0], ends[1] - ends[0]
    t0, t1 = 0.0, 1.0
    for k in range(3):
        if abs(direction[k]) < 1e-15:
            if not low[k] <= start[k] <= high[k]:
                return None
            continue
        a = (low[k] - start[k]) / direction[k]
        b = (high[k] - start[k]) / direction[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 > t1:
            return None
    return np.stack([start + t0 * direction, start + t1 * direction])
