"""One's own demonstrations as a task: a folder in the layout of :mod:`scenarios.demos.files`.

:func:`demo_folder` reads and checks the folder once and returns a :class:`DemoFolder`, which
offers the :class:`~scenarios.tasks.registry.Scenario` interface, so the learn -> sample ->
execute pipeline (``python -m executor run DIR``) treats it like a registered task:

- its context components are the columns of ``contexts.csv`` (or the NPZ files' ``context``),
  valid over the range the demonstrations cover (units those of the files);
- ``sample_context`` draws uniformly in that range; the scene is empty;
- its model defaults are :class:`~model.WritheProMP`'s own (``--n-basis``, ``--n-chunks``
  override them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenarios.demos.container import Demos
from scenarios.demos.files import load_demos
from scenarios.errors import DemoFileError
from scenarios.tasks.contexts import ContextSpec

#: Fewest demonstrations a writhe ProMP is learned from (with ``d_s`` context values: d_s + 2).
MIN_DEMOS = 3


@dataclass(frozen=True, eq=False)
class DemoFolder:
    """A checked folder of demonstrations, with the :class:`Scenario` interface.

    Made by :func:`demo_folder`; ``path`` is the folder, ``loaded`` its demonstrations.
    """

    path: Path
    loaded: Demos = field(repr=False)
    name: str = ""
    description: str = ""
    duration: float = 0.0
    model_defaults: dict = field(default_factory=dict, hash=False, compare=False)

    def demos(self, n_demos: int | None = None, rng: np.random.Generator | None = None) -> Demos:
        """The folder's demonstrations (all of them: ``n_demos`` must be None or their number)."""
        if n_demos not in (None, self.loaded.n_demos):
            raise DemoFileError(
                f"{self.path}: holds {self.loaded.n_demos} demonstrations, not {n_demos}"
            )
        return self.loaded

    def context_spec(self) -> ContextSpec | None:
        """The context columns with their demonstrated ranges, or None without contexts."""
        if self.loaded.contexts is None:
            return None
        return ContextSpec.from_demonstrations(self.loaded.context_names, self.loaded.contexts)

    def context_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(low, high)`` of the demonstrated contexts, or None."""
        spec = self.context_spec()
        return None if spec is None else spec.bounds()

    def sample_context(self, rng: np.random.Generator) -> np.ndarray | None:
        """A context drawn uniformly in the demonstrated ranges, or None."""
        spec = self.context_spec()
        return None if spec is None else spec.sample(rng)

    def scene(self, context: np.ndarray | None = None) -> list[dict]:
        """No scene objects: the folder says nothing about the robot's surroundings."""
        return []


def demo_folder(path: str | Path) -> DemoFolder:
    """Read the demonstrations in ``path`` and check that a model can be learned from them.

    Raises
    ------
    DemoFileError
        Naming the folder or file: not a folder, no demonstrations, a malformed file (see
        :func:`scenarios.load_demos`), positions that are not 3-D, too few demonstrations for
        the model, or a context column that is the same in every demonstration.
    """
    path = Path(path)
    if path.is_file():
        raise DemoFileError(
            f"{path}: is a file; give the folder that holds the demonstrations (one CSV or NPZ "
            "file per demonstration)"
        )
    if not path.is_dir():
        raise DemoFileError(f"{path}: no such folder of demonstrations")
    demos = load_demos(path)
    if demos.dim != 3:
        raise DemoFileError(
            f"{path}: the demonstrations are {demos.dim}-D; executing them needs 3-D TCP "
            "positions x, y, z (m) in the robot base frame"
        )
    need = max(MIN_DEMOS, demos.n_context + 2)
    if demos.n_demos < need:
        why = f" ({demos.n_context} context values need d_s + 2)" if need > MIN_DEMOS else ""
        raise DemoFileError(
            f"{path}: {demos.n_demos} demonstration(s); learning a model needs at least "
            f"{need}{why}"
        )
    if demos.contexts is not None:
        constant = [n for n, spread in zip(demos.context_names, np.ptp(demos.contexts, axis=0),
                                           strict=True) if spread == 0]
        if constant:
            raise DemoFileError(
                f"{path}: context {', '.join(constant)} is the same in every demonstration, so "
                "it explains nothing; remove the column or vary it"
            )
    return DemoFolder(
        path=path, loaded=demos, name=path.resolve().name,
        description=f"{demos.n_demos} demonstrations from {path}",
        duration=float(np.mean(demos.durations)),
    )
