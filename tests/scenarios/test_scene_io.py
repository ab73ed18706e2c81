"""Scene boxes from user input, checked before anything runs (scenarios/scene_io.py)."""

import numpy as np
import pytest

from executor.sim import SceneBox
from scenarios.errors import ScenarioInputError
from scenarios.scene_io import scene_boxes
from scenarios.tasks.registry import get_scenario


def test_scene_boxes_accept_scenario_scenes_and_reject_the_rest():
    scene = get_scenario("table-touch").scene()
    boxes = scene_boxes(scene)
    assert all(isinstance(b, SceneBox) for b in boxes) and len(boxes) == len(scene)
    for box, spec in zip(boxes, scene, strict=True):
        np.testing.assert_allclose(box.position, spec["position"])
        np.testing.assert_allclose(box.half_extents, spec["half_extents"])
    assert scene_boxes(boxes) == boxes
    with pytest.raises(ScenarioInputError, match="only boxes"):
        scene_boxes([{**scene[0], "shape": "sphere"}])
    with pytest.raises(ScenarioInputError, match="half_extents"):
        scene_boxes([{"name": "x", "half_extents": (0.1, -0.1, 0.1), "position": (0, 0, 0)}])
    with pytest.raises(ScenarioInputError, match="must be a dict"):
        scene_boxes([(0.1, 0.1, 0.1)])
