"""Scene boxes from user input: a scenario's ``scene()`` dicts or a JSON file of them.

The boxes are checked here, before anything runs, and given as :class:`executor.sim.SceneBox`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from executor.errors import ExecutorError
from executor.sim import SceneBox
from scenarios.errors import ScenarioInputError


def scene_boxes(scene: Sequence[Mapping | SceneBox]) -> tuple[SceneBox, ...]:
    """Scene objects as the executor's boxes, checked now rather than inside a run.

    Accepts :class:`~executor.sim.SceneBox` instances and dicts as
    :meth:`~executor.sim.SceneBox.from_dict` reads them (a scenario's :meth:`Scenario.scene`).

    Raises
    ------
    ScenarioInputError
        On an object that is not a box or a malformed one.
    """
    boxes = []
    for spec in scene:
        if isinstance(spec, SceneBox):
            boxes.append(spec)
            continue
        try:
            boxes.append(SceneBox.from_dict(spec))
        except ExecutorError as exc:
            name = spec.get("name", "") if isinstance(spec, Mapping) else ""
            raise ScenarioInputError(f"bad scene object {name!r}: {exc}") from exc
    return tuple(boxes)


def read_scene(path: Path) -> tuple[SceneBox, ...]:
    try:
        scene = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ScenarioInputError(f"{path}: not a readable JSON list of boxes ({exc})") from exc
    if not isinstance(scene, list):
        raise ScenarioInputError(f"{path}: expected a JSON list of boxes, got "
                                 f"{type(scene).__name__}")
    return scene_boxes(scene)
