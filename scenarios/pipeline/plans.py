"""Plans from the model's samples: the executor's :class:`~executor.plan.Plan` of one trajectory."""

from __future__ import annotations

import numpy as np

from executor.plan import Plan
from model.writhe_sampling import MODES

#: Sampling modes that draw a plan without a user-given writhe.
PLAN_MODES = tuple(m for m in MODES if m != "conditioned")


def plan_from_samples(times: np.ndarray, positions: np.ndarray) -> Plan:
    """A :class:`~executor.plan.Plan` from one sampled trajectory ``(n_steps, 3)``."""
    return Plan(t=np.asarray(times, float), position=np.asarray(positions, float),
                source="sampled plan")
