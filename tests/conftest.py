"""Fixtures and settings shared by the test modules.

``robot``: one Panda model (example-robot-data's URDF through Pinocchio) for the whole session;
loading one costs tens of milliseconds and the tests only read it (kinematics and dynamics
scratch data are overwritten by every call).

``make test`` runs the suite in worker processes (pytest-xdist, ``--dist loadgroup``; see
docs/design.md, "The test suite's run time"). Tests that must not run beside each other carry
``@pytest.mark.xdist_group(name)`` and then run one after the other in one worker:
``"processes"`` for the tests that start Ray or signal a child process and wait for what it
does next, and each chain of README examples (tests/test_readme.py) shares one working copy.
Each worker keeps its own Hypothesis example database, so two workers never write one
directory, and runs BLAS and OpenMP on one thread: one worker per core already fills the cores,
and threads of two workers spinning on one core made the k-means comparison of
tests/test_segments.py take minutes.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings
from hypothesis.database import DirectoryBasedExampleDatabase
from threadpoolctl import threadpool_limits

from controllers.panda import PandaModel

_WORKER = os.environ.get("PYTEST_XDIST_WORKER")
if _WORKER and settings.default.database is not None:
    _DATABASE = Path(__file__).resolve().parents[1] / ".hypothesis" / f"examples-{_WORKER}"
    settings.register_profile("xdist-worker",
                              database=DirectoryBasedExampleDatabase(str(_DATABASE)))
    settings.load_profile("xdist-worker")
if _WORKER:
    _ONE_THREAD = threadpool_limits(limits=1)  # for the worker's life


@pytest.fixture(scope="session")
def robot() -> PandaModel:
    return PandaModel()
