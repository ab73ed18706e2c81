"""Writing figures without pyplot: a :class:`~matplotlib.figure.Figure` on the Agg canvas.

No global backend is set and no figure registry is kept, so figures can be made in any process
(workers, tests, a session that has a display) and need no closing.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def save_png(fig: Figure, path: str | Path, dpi: float = 110) -> Path:
    """Render ``fig`` on an Agg canvas and write it as PNG to ``path`` (folders created).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=dpi)
    return path
