"""Demonstration sets: the :class:`Demos` container and the files one's own demonstrations live in.

- :mod:`scenarios.demos.container`: :class:`Demos` (validated, read-only) and the small functions
  every task shares (:func:`~scenarios.demos.container.as_generator`,
  :func:`~scenarios.demos.container.check_n_demos`,
  :func:`~scenarios.demos.container.scene_box`);
- :mod:`scenarios.demos.files`: :func:`load_demos` / :func:`save_demos` and the folder layout;
- :mod:`scenarios.demos.readers`: parsing and checking one CSV or NPZ file.
"""

from scenarios.demos.container import Demos
from scenarios.demos.files import load_demos, save_demos

__all__ = ["Demos", "load_demos", "save_demos"]
