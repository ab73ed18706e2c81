"""Learn a scenario's model, generate a plan for a context, execute it on the Panda.

``python -m executor run SCENARIO [--context ...] [--mode ...] [--out DIR] [--seed N]`` calls
:func:`run_scenario`. The run folder holds the executor's files (``log.parquet``,
``summary.json``, ``plan.csv``, plots) plus ``scenario.json`` (scenario, context, mode, seed,
model settings), ``model.npz`` (the fitted model, :meth:`model.WritheProMP.save`) and the
model's figures under ``model/``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from executor.loop import ExecutionResult, execute
from executor.plan import Plan
from executor.settings import ExecutorSettings
from model import WritheProMP
from scenarios.errors import ScenarioInputError
from scenarios.figures.model_figures import plot_model
from scenarios.pipeline.fit import fit_scenario_model
from scenarios.pipeline.plans import PLAN_MODES, plan_from_samples
from scenarios.tasks.registry import Scenario, get_scenario


@dataclass(frozen=True)
class ScenarioRun:
    """A learned model, the plan it generated and what the Panda did with it."""

    scenario: Scenario
    model: WritheProMP
    context: np.ndarray | None
    mode: str
    plan: Plan
    result: ExecutionResult


def check_context(scenario: Scenario, context: Sequence[float] | None) -> np.ndarray | None:
    """Validate a user context against the scenario's dimension and bounds."""
    bounds = scenario.context_bounds()
    if context is None:
        return None
    if bounds is None:
        raise ScenarioInputError(f"scenario {scenario.name!r} takes no context")
    ctx = np.asarray(context, dtype=float).reshape(-1)
    low, high = bounds
    if ctx.shape != low.shape or not np.all(np.isfinite(ctx)):
        raise ScenarioInputError(
            f"scenario {scenario.name!r} needs {low.size} finite context values, got {ctx.size}"
        )
    outside = np.flatnonzero((ctx < low) | (ctx > high))
    if outside.size:
        i = int(outside[0])
        raise ScenarioInputError(
            f"context value {i} = {ctx[i]:g} is outside the demonstrated range "
            f"[{low[i]:g}, {high[i]:g}] of scenario {scenario.name!r}"
        )
    return ctx


def run_scenario(
    name: str,
    context: Sequence[float] | None = None,
    mode: str = "writhe-mean",
    out: str | Path | None = None,
    seed: int = 0,
    beta: float = 0.5,
    settings: ExecutorSettings | None = None,
    plots: bool = True,
) -> ScenarioRun:
    """Learn ``name``'s model, sample one plan for ``context``, execute it and write ``out``.

    Parameters
    ----------
    name : str
        A registered scenario (:func:`scenarios.tasks.registry.scenario_names`).
    context : sequence of float, optional
        The situation (e.g. plate and mouth positions, m); None draws a random valid one.
    mode : str
        Sampling mode of :meth:`model.WritheProMP.sample` (``writhe-mean`` by default: the
        smoothest plans, docs/design.md, Sampling modes).
    out : path, optional
        Run folder; None writes nothing.
    seed : int
        Seeds the demonstrations, the model fit, the context draw, the sample and the executor.
    beta : float
        Writhe covariance scale of the ``tempered`` mode.
    settings : ExecutorSettings, optional
        Executor settings; the scenario's scene and ``seed`` are filled in.
    plots : bool
        Write the executor's and the model's PNG figures.
    """
    if mode not in PLAN_MODES:
        raise ScenarioInputError(f"unknown mode {mode!r}; choose one of {PLAN_MODES}")
    scenario = get_scenario(name)
    ctx = check_context(scenario, context)
    rng = np.random.default_rng(seed)
    model, demos = fit_scenario_model(scenario, rng)
    if ctx is None and scenario.context_bounds() is not None:
        ctx = np.asarray(scenario.sample_context(rng), dtype=float)
    samples = model.sample(1, ctx, mode=mode, beta=beta, rng=rng)
    plan = plan_from_samples(samples.times, samples.positions[0])
    scene = tuple(scenario.scene(ctx))
    base = settings or ExecutorSettings()
    settings = ExecutorSettings(**{**base.as_dict(), "scene": scene, "seed": seed,
                                   "plots": plots})
    out_dir = None if out is None else Path(out)
    result = execute(plan, settings, out_dir)
    if out_dir is not None:
        model.save(out_dir / "model.npz")
        meta = {"scenario": name, "context": None if ctx is None else ctx.tolist(),
                "context_names": list(demos.context_names), "mode": mode, "beta": beta,
                "seed": seed, "demos": demos.source, "n_demos": demos.n_demos,
                "model": model.get_params(), "n_segments": int(len(model.segments_))}
        (out_dir / "scenario.json").write_text(json.dumps(meta, indent=2))
        if plots:
            plot_model(model, demos, out_dir / "model", context=ctx, seed=seed)
    return ScenarioRun(scenario, model, ctx, mode, plan, result)
