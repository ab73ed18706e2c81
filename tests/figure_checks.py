"""What a figure must show to be read without its code: the checks of tests/test_figures.py.

:func:`figure_problems` inspects a matplotlib ``Figure`` (no pixels) and lists what a reader
would miss:

- every axes (colour bars aside) has x, y (and z) labels that carry a unit in brackets or
  parentheses, e.g. ``"t (s)"``, ``"samples (count)"``;
- axes drawing more than one labelled series, or series in more than one colour, have a legend
  or a colour bar, and no legend entry is blank;
- every shaded band (``fill_between``, ``axvspan``, filled patches) has a legend entry of its
  colour, which says what it is;
- axes of positions (every label in m) use one scale: ``aspect == 1`` in 2-D, a cubic box on
  equal limits in 3-D;
- no such axes is stretched by a helper line: the shown span is at most 1.3 times the span of
  the paths drawn (lines of 10 points or more).

:func:`find_figure_writers` lists the functions of the project that create a ``Figure``, from
their source, so a new figure cannot go unchecked.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import Collection, PolyCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("model", "controllers", "executor", "scenarios")
UNIT = re.compile(r"[\(\[][^\)\]]+[\)\]]")
#: A path axes' shown span may exceed the paths' span by this factor (margins, equal scales).
MAX_STRETCH = 1.3
_PATH_POINTS = 10


def find_figure_writers(root: Path = ROOT) -> list[tuple[str, str]]:
    """``(module, function)`` of every function in :data:`PACKAGES` that calls ``Figure(...)``."""
    writers = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            module = ".".join(path.relative_to(root).with_suffix("").parts)
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and any(
                    isinstance(call, ast.Call) and _names_figure(call.func)
                    for call in ast.walk(node)
                ):
                    writers.append((module.removesuffix(".__init__"), node.name))
    return sorted(set(writers))


def _names_figure(func: ast.expr) -> bool:
    return (isinstance(func, ast.Name) and func.id == "Figure") or (
        isinstance(func, ast.Attribute) and func.attr in ("Figure", "figure", "subplots")
        and isinstance(func.value, ast.Name) and func.value.id in ("plt", "pyplot", "figure"))


def figure_problems(fig: Figure) -> list[str]:
    """What a reader of ``fig`` would miss (empty when nothing): see the module docstring."""
    has_colour_bar = any(_is_colour_bar(ax) for ax in fig.axes)
    problems = []
    for i, ax in enumerate(fig.axes):
        if _is_colour_bar(ax) or not ax.get_visible() or (ax.name != "3d" and not ax.axison):
            continue
        name = f"axes {i} ({ax.get_title() or 'untitled'!r})"
        problems += [f"{name}: {p}" for p in _axes_problems(ax, bool(fig.legends),
                                                            has_colour_bar)]
    return problems


def _axes_problems(ax: Axes, figure_legend: bool, colour_bar: bool) -> list[str]:
    problems = []
    labels = {"x": ax.get_xlabel() or _shared_x_label(ax), "y": ax.get_ylabel()}
    if ax.name == "3d":
        labels["z"] = ax.get_zlabel()
    for axis, label in labels.items():
        if not label.strip():
            problems.append(f"no {axis} label")
        elif not UNIT.search(label):
            problems.append(f"{axis} label {label!r} has no unit in brackets or parentheses")

    series = _series(ax)
    named = [a for a in series if not a.get_label().startswith("_")]
    colours = {_colour(a) for a in series} - {None}
    legend = ax.get_legend()
    if (len(named) > 1 or len(colours) > 1) and legend is None and not (figure_legend
                                                                         or colour_bar):
        problems.append(f"{len(named)} named series in {len(colours)} colours but no legend "
                        "or colour bar")
    if legend is not None:
        blank = [t for t in legend.get_texts() if not t.get_text().strip()]
        if blank:
            problems.append(f"{len(blank)} blank legend entries")
    keyed = set() if legend is None else {_colour(h) for h in legend.legend_handles}
    for band in _bands(ax):
        if _colour(band) not in keyed:
            problems.append(f"a shaded band ({type(band).__name__}) without a legend entry "
                            "of its colour")

    if all("(m)" in label or "[m]" in label for label in labels.values()):
        problems += _path_axes_problems(ax)
    return problems


def _path_axes_problems(ax: Axes) -> list[str]:
    problems = []
    if ax.name == "3d":
        spans = np.array([np.ptp(ax.get_xlim3d()), np.ptp(ax.get_ylim3d()),
                          np.ptp(ax.get_zlim3d())])
        box = np.asarray(ax.get_box_aspect(), dtype=float)
        if not np.allclose(spans / spans.max(), box / box.max(), rtol=0.02):
            problems.append(f"unequal scales: limits span {spans} m on a box {box}")
        shown = spans.max()
    else:
        if ax.get_aspect() != 1.0:
            problems.append(f"unequal scales: aspect {ax.get_aspect()!r}")
        shown = max(np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()))
    paths = [_line_points(line) for line in ax.get_lines()
             if len(np.atleast_1d(line.get_xdata())) >= _PATH_POINTS]
    if paths:
        points = np.concatenate(paths)
        drawn = np.ptp(points, axis=0).max()
        if shown > MAX_STRETCH * drawn:
            problems.append(f"axes stretched: {shown:.3g} m shown for paths spanning "
                            f"{drawn:.3g} m (a helper line?)")
    return problems


def _is_colour_bar(ax: Axes) -> bool:
    # Colour bars made with ``ax=`` carry this label; with ``cax=`` only the back reference.
    return ax.get_label() == "<colorbar>" or getattr(ax, "_colorbar", None) is not None


def _shared_x_label(ax: Axes) -> str:
    """The x label of a panel stacked on a shared time axis, from the panel that shows it."""
    if any(t.get_visible() and t.get_text() for t in ax.get_xticklabels()):
        return ""
    siblings = ax.get_shared_x_axes().get_siblings(ax)
    return next((s.get_xlabel() for s in siblings if s is not ax and s.get_xlabel()), "")


def _series(ax: Axes) -> list:
    lines = [a for a in ax.get_lines() if len(np.atleast_1d(a.get_xdata()))
             or not a.get_label().startswith("_")]
    collections = [c for c in ax.collections if not isinstance(c, PolyCollection)]
    outlines = [p for p in ax.patches if not p.get_fill() and not p.get_label().startswith("_")]
    return lines + collections + outlines


def _bands(ax: Axes) -> list:
    polys = [c for c in ax.collections if isinstance(c, PolyCollection)]
    patches = [p for p in ax.patches if p.get_fill() and p.get_facecolor()[3] > 0]
    return polys + patches


def _colour(artist) -> tuple[float, ...] | None:
    if isinstance(artist, Line2D):
        colour = artist.get_color()
    elif isinstance(artist, Patch):
        colour = artist.get_facecolor()
    elif isinstance(artist, Collection):
        faces = artist.get_facecolor()
        colour = faces[0] if len(faces) else (artist.get_edgecolor()[0]
                                              if len(artist.get_edgecolor()) else None)
    else:
        return None
    return None if colour is None else tuple(np.round(to_rgb(colour), 3))


def _line_points(line: Line2D) -> np.ndarray:
    if hasattr(line, "get_data_3d"):
        return np.column_stack(line.get_data_3d())
    return np.column_stack(line.get_data())
