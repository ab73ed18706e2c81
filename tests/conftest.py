"""Fixtures shared by the test modules.

``robot``: one Panda model (example-robot-data's URDF through Pinocchio) for the whole session;
loading one costs tens of milliseconds and the tests only read it (kinematics and dynamics
scratch data are overwritten by every call).
"""

from __future__ import annotations

import pytest

from controllers.panda import PandaModel


@pytest.fixture(scope="session")
def robot() -> PandaModel:
    return PandaModel()
