"""Where executed numbers came from: the plant, the executor's settings and the code version.

Executed columns are only as good as the simulated arm and the executor that produced them, and
both change (safety rework, a more realistic plant). Every experiment that executes plans stores
:func:`execution_provenance` in its JSON and prints :func:`execution_label` above its executed
columns, so a table is never read against a plant it did not come from.
"""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path
from typing import Any

from executor.settings import ExecutorSettings

_ROOT = Path(__file__).resolve().parents[2]


@functools.cache
def code_version() -> str:
    """The git commit of the code (``+dirty`` with local changes), or ``"unknown"``.

    Taken once per process, at the first call (before anything runs): the code a long run
    imported, whatever is edited while it runs.
    """
    try:
        commit = subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], cwd=_ROOT,
                                capture_output=True, text=True, timeout=10, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=_ROOT, capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def execution_label(settings: ExecutorSettings) -> str:
    """One line naming the plant and the executor settings the executed numbers came from."""
    s = settings.as_dict()
    noise = s.get("measurement_noise_std", 0.0)
    scaling = "on" if s.get("time_scaling") else "off"
    return (f"simulated Franka Panda (PyBullet, example-robot-data panda.urdf) under computed "
            f"torque (kp {s.get('kp'):g}, kd {s.get('kd'):g}), {s.get('solver')} differential "
            f"IK at {s.get('rate_hz'):g} Hz, time scaling {scaling}, joint measurement noise "
            f"{noise:g} rad; code {code_version()}")


def execution_provenance(settings: ExecutorSettings) -> dict[str, Any]:
    """``{"label", "code", "settings"}`` for an experiment's JSON."""
    return {"label": execution_label(settings), "code": code_version(),
            "settings": settings.as_dict()}
