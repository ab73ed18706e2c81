"""Figures: the fitted model's figures (:func:`plot_model`) and the canvas they are drawn on.

- :mod:`scenarios.figures.model_figures`: demos, the radius filtration and cuts, the writhe
  segments, writhe perturbations and samples of every mode (``python -m scenarios figures``);
- :mod:`scenarios.figures.canvas`: :func:`save_png`, a figure written from matplotlib's
  object-oriented API on the Agg canvas (no pyplot, no global backend).
"""

from scenarios.figures.canvas import save_png
from scenarios.figures.model_figures import plot_model

__all__ = ["plot_model", "save_png"]
