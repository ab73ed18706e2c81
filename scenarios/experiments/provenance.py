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

from executor.disturbance import OBSERVER_TIME_CONSTANT_S
from executor.plant_panda import DELAY_PERIODS, TAU_RATE_MAX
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


def plant_label(s: dict) -> str:
    """The plant of the settings ``s`` (:meth:`ExecutorSettings.as_dict`) and the controller
    that drives it, in words."""
    gains = f"computed torque (kp {s.get('kp'):g}, kd {s.get('kd'):g})"
    if s.get("plant") != "panda":
        return ("plant ideal (PyBullet, example-robot-data panda.urdf: the controller's own "
                f"model) under {gains}")
    extra = []
    if s.get("mismatch"):
        extra.append(f"mismatch {s['mismatch']:g}")
    if s.get("payload_mass_kg"):
        extra.append(f"payload {s['payload_mass_kg']:g} kg"
                     f"{' (known)' if s.get('payload_known') else ''}")
    compensation = f"the disturbance observer (T {1e3 * OBSERVER_TIME_CONSTANT_S:g} ms)"
    if s.get("friction_feedforward"):
        compensation += " and friction feedforward"
    return ("plant panda (PyBullet, identified inertials, Gaz et al. joint friction, "
            f"{DELAY_PERIODS}-period delay, {TAU_RATE_MAX:g} N m/s torque-rate limit"
            + "".join(f", {e}" for e in extra)
            + f") under {gains} with {compensation}")


def execution_label(settings: ExecutorSettings) -> str:
    """One line naming the plant and the executor settings the executed numbers came from."""
    s = settings.as_dict()
    noise = s.get("measurement_noise_std", 0.0)
    scaling = "on" if s.get("time_scaling") else "off"
    return (f"simulated Franka Panda, {plant_label(s)}, {s.get('solver')} differential IK at "
            f"{s.get('rate_hz'):g} Hz, time scaling {scaling}, joint measurement noise "
            f"{noise:g} rad; code {code_version()}")


def execution_provenance(settings: ExecutorSettings) -> dict[str, Any]:
    """``{"label", "code", "settings"}`` for an experiment's JSON."""
    return {"label": execution_label(settings), "code": code_version(),
            "settings": settings.as_dict()}
