"""Plans from the model's samples: the executor's :class:`~executor.plan.Plan` of one trajectory."""

from __future__ import annotations

import numpy as np

from executor.plan import Plan
from model import WritheProMP
from model.writhe_sampling import MODES

#: Sampling modes that draw a plan without a user-given writhe.
PLAN_MODES = tuple(m for m in MODES if m != "conditioned")


def plan_from_samples(times: np.ndarray, positions: np.ndarray) -> Plan:
    """A :class:`~executor.plan.Plan` from one sampled trajectory ``(n_steps, 3)``."""
    return Plan(t=np.asarray(times, float), position=np.asarray(positions, float),
                source="sampled plan")


def sample_plan(model: WritheProMP, context: np.ndarray | None, mode: str, beta: float,
                rng: np.random.Generator) -> Plan:
    """One trajectory of ``model`` for ``context`` in ``mode``, as a plan on the demos' grid.

    The one place the pipeline draws from the model (``rng`` is its only source of randomness,
    so a model loaded from its file gives the same plan as the model that was saved).
    """
    samples = model.sample(1, context, mode=mode, beta=beta, rng=rng)
    return plan_from_samples(samples.times, samples.positions[0])
