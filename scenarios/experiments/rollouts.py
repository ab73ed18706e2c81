"""Planned trajectories executed on the simulated Panda, returned as executed trajectories.

:func:`execute_trajectories` sends every trajectory through the one batch runner
(:func:`scenarios.batch.run_batch`, any number of jobs, joblib or Ray) and returns what the arm
did on the plans' own time grid (:func:`scenarios.batch.worker.executed_on_plan_times`), so an
experiment scores executed motion exactly as it scores planned motion. Each rollout runs with
the executor seed its caller gives it, so the results do not depend on how the batch is split.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Sequence

import numpy as np

from executor.settings import ExecutorSettings
from scenarios.batch.runner import raise_if_interrupted, run_batch
from scenarios.pipeline.plans import plan_from_samples


@dataclasses.dataclass(frozen=True)
class ExecutedBatch:
    """Executed trajectories of one batch, aligned with the planned ones.

    Attributes
    ----------
    positions, accelerations : ndarray, shape (n, n_steps, 3)
        Executed TCP position (m) and acceleration (m/s^2) at the plans' times.
    status : list of str
        ``"ok"`` or the fault (or ``"crashed"``) of each rollout.
    summaries : list of dict
        The executor's summaries (without their tracks).
    """

    positions: np.ndarray
    accelerations: np.ndarray
    status: list[str]
    summaries: list[dict]


def label_key(label: str) -> int:
    """A stable integer of a row label: its random draws do not move when rows are added."""
    return zlib.crc32(label.encode())


def rollout_seed(*key: int) -> int:
    """An executor seed from integers (e.g. seed, mode, run, update, rollout): stable, 32 bits."""
    return int(np.random.SeedSequence([int(k) for k in key]).generate_state(1, np.uint32)[0])


def execute_trajectories(times: np.ndarray, positions: np.ndarray, seeds: Sequence[int],
                         settings: ExecutorSettings, jobs: int = 1, backend: str = "joblib",
                         progress: bool = True, desc: str = "rollouts") -> ExecutedBatch:
    """Execute planned trajectories ``(n, n_steps, 3)`` on ``times`` (s), one seed each.

    Returns
    -------
    ExecutedBatch
        A run that faulted holds where the arm came to rest; one that crashed (the execution
        raised) or never started stays at its plan's first point, with zero acceleration.
    """
    positions = np.asarray(positions, float)
    plans = [plan_from_samples(times, p) for p in positions]
    per_plan = [dataclasses.replace(settings, seed=int(s)) for s in seeds]
    summaries = run_batch(plans, per_plan, jobs=jobs, backend=backend, progress=progress,
                          spawn_seeds=False, keep_track=True, desc=desc)
    raise_if_interrupted(summaries)
    pos = np.repeat(positions[:, :1], positions.shape[1], axis=1)
    acc = np.zeros_like(positions)
    for i, s in enumerate(summaries):
        track = s.pop("track", None)
        if track is not None:
            pos[i], acc[i] = track["position"], track["acceleration"]
    return ExecutedBatch(pos, acc, [s["status"] for s in summaries], summaries)
