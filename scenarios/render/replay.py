"""A run folder read for a replay: the logged ticks, the planned path, the scene, the status.

:func:`load_replay` reads what :func:`executor.execution.execute` wrote; :func:`frame_ticks` picks
the ticks an animation at a given frame rate shows.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from executor.plan import load_plan
from executor.sim import SceneBox
from scenarios.errors import ScenarioInputError
from scenarios.scene_io import scene_boxes


@dataclass(frozen=True)
class RunReplay:
    """What a run folder holds for a replay.

    Attributes
    ----------
    t : numpy.ndarray, shape (n_ticks,)
        Tick times (s; negative while settling).
    phase : numpy.ndarray of str, shape (n_ticks,)
        "settle", "track", "finish" or "stop".
    q : numpy.ndarray, shape (n_ticks, 7)
        Measured joint positions (rad).
    tcp : numpy.ndarray, shape (n_ticks, 3)
        Executed TCP positions (m).
    plan : numpy.ndarray, shape (n_points, 3)
        Planned TCP positions (m).
    scene : tuple of SceneBox
        Static boxes of the run.
    status : str
        The run's status from ``summary.json`` ("ok", a fault, or "unknown").
    """

    t: np.ndarray
    phase: np.ndarray
    q: np.ndarray
    tcp: np.ndarray
    plan: np.ndarray
    scene: tuple[SceneBox, ...]
    status: str


def load_replay(run_dir: str | Path, scene: Sequence[Mapping | SceneBox] | None = None
                ) -> RunReplay:
    """Read a run folder written by :func:`executor.execution.execute`.

    Parameters
    ----------
    run_dir : path-like
        Folder with ``log.parquet`` (and ``plan.csv``, ``summary.json`` if present).
    scene : sequence of dict or SceneBox, optional
        Boxes to show (see :func:`scenarios.scene_io.scene_boxes`: a scenario's ``scene()`` boxes
        work); default those recorded in ``summary.json``'s settings, if any.

    Returns
    -------
    RunReplay

    Raises
    ------
    ScenarioInputError
        If the folder or its log is missing, unreadable or empty.
    """
    run = Path(run_dir)
    log_path = run / "log.parquet"
    if not log_path.is_file():
        raise ScenarioInputError(f"{run}: no log.parquet; pass a run folder written by "
                                 "execute(..., out_dir=...) or python -m executor track")
    columns = ["t", "phase", *(f"q_{j}" for j in range(1, 8)),
               *(f"tcp_pos_{a}" for a in "xyz"), *(f"ref_pos_{a}" for a in "xyz")]
    try:
        frame = pd.read_parquet(log_path, columns=columns)
    except Exception as exc:  # pyarrow's errors for a truncated file or missing columns
        raise ScenarioInputError(f"{log_path}: not a readable run log ({exc})") from exc
    if len(frame) == 0:
        raise ScenarioInputError(f"{log_path}: the run has no ticks to replay")
    summary = _read_json(run / "summary.json")
    if scene is None:
        scene = summary.get("settings", {}).get("scene", [])
    try:
        boxes = scene_boxes(scene)
    except ScenarioInputError as exc:
        raise ScenarioInputError(f"{run}: bad scene: {exc}") from exc
    plan_path = run / "plan.csv"
    if plan_path.is_file():
        plan = load_plan(plan_path).position
    else:
        plan = frame[[f"ref_pos_{a}" for a in "xyz"]].to_numpy(float)
    return RunReplay(
        t=frame["t"].to_numpy(float),
        phase=frame["phase"].astype(str).to_numpy(),
        q=frame[[f"q_{j}" for j in range(1, 8)]].to_numpy(float),
        tcp=frame[[f"tcp_pos_{a}" for a in "xyz"]].to_numpy(float),
        plan=plan,
        scene=boxes,
        status=str(summary.get("status", "unknown")),
    )


def frame_ticks(t: np.ndarray, fps: float, speed: float = 1.0) -> np.ndarray:
    """Tick indices shown at ``fps`` frames per second, playing ``speed`` x real time.

    Frame ``k`` shows the last tick at or before ``t[0] + k speed / fps``; the last tick is
    always shown.

    Returns
    -------
    numpy.ndarray of int, shape (n_frames,)
    """
    step = speed / fps
    times = t[0] + step * np.arange(int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
    ticks = np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)
    if ticks[-1] != len(t) - 1:
        ticks = np.append(ticks, len(t) - 1)
    return ticks


def _read_json(path: Path) -> dict:
    if not path.is_file():
        return {}
    try:
        content = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return content if isinstance(content, dict) else {}
