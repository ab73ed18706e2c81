"""Learn a scenario's model, generate a plan for a context, execute it on the Panda.

``python -m executor run SCENARIO [--context ...] [--mode ...] [--out DIR] [--seed N]`` calls
:func:`run_scenario`. The run folder holds the executor's files (``log.parquet``,
``summary.json``, ``plan.csv``, plots) plus ``scenario.json`` (scenario, context, mode, seed,
model settings), ``model.npz`` (the fitted model, :meth:`model.WritheProMP.save`) and the
model's figures under ``model/``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from executor.execution import ExecutionResult, execute
from executor.plan import Plan
from executor.runfolder import open_run_folder
from executor.settings import ExecutorSettings
from model import ModelError, WritheProMP
from model.writhe_sampling import MODES
from scenarios.errors import ScenarioError, ScenarioInputError
from scenarios.registry import Scenario, get_scenario, scenario_names

#: Sampling modes that draw a plan without a user-given writhe.
PLAN_MODES = tuple(m for m in MODES if m != "conditioned")

#: Scenario model defaults -> WritheProMP parameters.
_MODEL_KEYS = {"n_basis": "n_basis", "n_sub": "n_chunks"}


@dataclass(frozen=True)
class ScenarioRun:
    """A learned model, the plan it generated and what the Panda did with it."""

    scenario: Scenario
    model: WritheProMP
    context: np.ndarray | None
    mode: str
    plan: Plan
    result: ExecutionResult


def fit_scenario_model(
    scenario: Scenario, rng: np.random.Generator, n_demos: int | None = None,
    with_context: bool = True,
) -> tuple[WritheProMP, object]:
    """Fit a :class:`~model.WritheProMP` with the scenario's defaults to its demonstrations.

    ``with_context=False`` ignores the demos' contexts (a context-free model, as in the
    paper's REPS experiment). Returns the fitted model and the
    :class:`~scenarios.demos.Demos` it was fitted to.
    """
    demos = scenario.demos(n_demos, rng)
    params = {_MODEL_KEYS[k]: v for k, v in scenario.model_defaults.items() if k in _MODEL_KEYS}
    model = WritheProMP(**params).fit(
        list(demos.positions), demos.contexts if with_context else None,
        times=list(demos.times), rng=rng,
    )
    return model, demos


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


def plan_from_samples(times: np.ndarray, positions: np.ndarray) -> Plan:
    """A :class:`~executor.plan.Plan` from one sampled trajectory ``(n_steps, 3)``."""
    return Plan(t=np.asarray(times, float), position=np.asarray(positions, float),
                source="sampled plan")


def run_scenario(
    name: str,
    context: Sequence[float] | None = None,
    mode: str = "writhe-mean",
    out: str | Path | None = None,
    seed: int = 0,
    beta: float = 0.5,
    settings: ExecutorSettings | None = None,
    plots: bool = True,
    overwrite: bool = False,
) -> ScenarioRun:
    """Learn ``name``'s model, sample one plan for ``context``, execute it and write ``out``.

    Parameters
    ----------
    name : str
        A registered scenario (:func:`scenarios.registry.scenario_names`).
    context : sequence of float, optional
        The situation (e.g. plate and mouth positions, m); None draws a random valid one.
    mode : str
        Sampling mode of :meth:`model.WritheProMP.sample` (``writhe-mean`` by default: the
        smoothest plans, DESIGN.md).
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
    overwrite : bool
        Replace ``out`` wholesale even if it holds files no run wrote.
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
    if out is None:
        return ScenarioRun(scenario, model, ctx, mode, plan, execute(plan, settings))
    # The executor's run folder protocol: everything is written into the staged folder, which
    # replaces `out` only once complete (executor.runfolder).
    with open_run_folder(out, overwrite=overwrite) as folder:
        result = execute(plan, settings, folder)
        out_dir = folder.path
        model.save(out_dir / "model.npz")
        meta = {"scenario": name, "context": None if ctx is None else ctx.tolist(),
                "context_names": list(demos.context_names), "mode": mode, "beta": beta,
                "seed": seed, "demos": demos.source, "n_demos": demos.n_demos,
                "model": model.get_params(), "n_segments": int(len(model.segments_))}
        (out_dir / "scenario.json").write_text(json.dumps(meta, indent=2))
        if plots:
            from scenarios.plot_model import plot_model

            plot_model(model, demos, out_dir / "model", context=ctx, seed=seed)
    return ScenarioRun(scenario, model, ctx, mode, plan, result)


def add_run_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``python -m executor run``."""
    p = subparsers.add_parser(
        "run", help="learn a scenario, generate a plan for a context, execute it",
        description="Learn the scenario's writhe ProMP from its demonstrations, sample a plan "
                    "for the context (a random valid one by default), execute it on the "
                    "simulated Panda and write the run folder.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("scenario", choices=scenario_names(), metavar="SCENARIO",
                   help=f"one of {', '.join(scenario_names())}")
    p.add_argument("--context", type=float, nargs="+", default=None, metavar="X",
                   help="context values (m), e.g. plate x y z then mouth x y z for feeding")
    p.add_argument("--mode", choices=PLAN_MODES, default="writhe-mean",
                   help="sampling mode of the plan")
    p.add_argument("--beta", type=float, default=0.5, help="writhe scale of the tempered mode")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run folder (default runs/SCENARIO)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of every random draw")
    p.add_argument("--solver", default="daqp", choices=("daqp", "osqp", "proxqp"),
                   help="QP solver of the differential IK")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run folder even if it holds files no run wrote")
    p.set_defaults(func=_cli)
    return p


def _cli(args: argparse.Namespace) -> ExecutionResult | int:
    out = args.out or Path("runs") / args.scenario
    try:
        run = run_scenario(args.scenario, args.context, args.mode, out, args.seed, args.beta,
                           ExecutorSettings(solver=args.solver), plots=not args.no_plots,
                           overwrite=args.overwrite)
    except (ScenarioError, ModelError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    s = run.result.summary
    print(f"{args.scenario}: status {s['status']}" + (f" ({s['message']})" if s.get("message")
                                                       else ""))
    for key in ("tracking_rms_mm", "tracking_max_mm", "planned_msa", "executed_msa",
                "time_scaling", "n_limit_violations"):
        value = s.get(key)
        print(f"  {key}: {value:.4g}" if isinstance(value, float) else f"  {key}: {value}")
    print(f"outputs in {out}/")
    return run.result
