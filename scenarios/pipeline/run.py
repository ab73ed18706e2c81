"""Learn a task's model, generate a plan for a context, execute it on the Panda.

``python -m executor run SCENARIO|DIR [--context ...] [--mode ...] [--model FILE] [--out DIR]``
calls :func:`run_scenario`. The task is a registered scenario or a folder of one's own
demonstrations (:func:`scenarios.tasks.folder.demo_folder`). The run folder holds the
executor's files (``log.parquet``, ``summary.json``, ``plan.csv``, plots) plus
``scenario.json`` (task, context, mode, seed, model settings), ``model.npz`` (the fitted or
reused model, :meth:`model.WritheProMP.save`) and the model's figures under ``model/``.

Seeds: ``seed`` is split into independent streams for the demonstrations, the fit, the context
draw and the sample, so reusing a saved model (``model=``) leaves the context and the plan
exactly as they were when the model was learned with the same seed.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from executor.execution import ExecutionResult, execute
from executor.plan import Plan
from executor.runfolder import open_run_folder
from executor.settings import ExecutorSettings
from model import WritheProMP
from scenarios.demos.container import Demos
from scenarios.errors import ScenarioInputError
from scenarios.figures.model_figures import plot_model
from scenarios.pipeline.fit import fit_demos, model_params
from scenarios.pipeline.plans import PLAN_MODES, sample_plan
from scenarios.tasks.folder import DemoFolder
from scenarios.tasks.registry import Scenario, get_scenario

MODEL_FILE = "model.npz"


@dataclass(frozen=True)
class ScenarioRun:
    """A learned model, the plan it generated and what the Panda did with it."""

    scenario: Scenario
    model: WritheProMP
    context: np.ndarray | None
    mode: str
    plan: Plan
    result: ExecutionResult


def task_label(scenario: Scenario) -> str:
    """How messages name a task: ``scenario 'feeding'`` or the demonstrations' folder."""
    if isinstance(scenario, DemoFolder):
        return f"the demonstrations in {scenario.path}"
    return f"scenario {scenario.name!r}"


def check_context(scenario: Scenario, context: Sequence[float] | None) -> np.ndarray | None:
    """A user's context checked against the task's components (count, finite, ranges).

    Raises
    ------
    ScenarioInputError
        Naming every offending value with its range, or the expected count and components.
    """
    if context is None:
        return None
    spec = scenario.context_spec()
    if spec is None:
        n = np.size(context)
        raise ScenarioInputError(f"{task_label(scenario)} takes no context, got {n} value(s)")
    return spec.check(context, task_label(scenario))


def check_basis(demos: Demos, n_basis: int, label: str) -> None:
    """Refuse more basis functions than the shortest demonstration has samples."""
    shortest = min(len(t) for t in demos.times)
    if n_basis > shortest:
        raise ScenarioInputError(
            f"{label}: the shortest demonstration has {shortest} samples, fewer than the "
            f"ProMP's {n_basis} basis functions; learn with fewer (--n-basis N, N <= "
            f"{shortest}) or record more samples"
        )


def load_model(path: str | Path) -> WritheProMP:
    """A model written by :meth:`model.WritheProMP.save` (``model.npz`` of a run folder)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioInputError(f"{path}: no such model file (a run folder's {MODEL_FILE})")
    # Whatever is wrong with the file, the model's loader says so (InvalidInputError).
    return WritheProMP.load(path)


def check_model(model: WritheProMP, scenario: Scenario, source: str) -> None:
    """Refuse a reused model that cannot serve ``scenario`` (context size, 3-D positions)."""
    spec = scenario.context_spec()
    want = 0 if spec is None else spec.size
    has = 0 if model.contexts_ is None else model.contexts_.shape[1]
    if has != want:
        raise ScenarioInputError(
            f"{source}: the model takes {has} context values but {task_label(scenario)} "
            f"takes {want}; reuse a model learned on the same task"
        )
    if model.promp_.n_dofs_ != 3:
        raise ScenarioInputError(
            f"{source}: the model is {model.promp_.n_dofs_}-D; plans need 3-D positions"
        )


def run_scenario(
    name: str | Scenario,
    context: Sequence[float] | None = None,
    mode: str = "writhe-mean",
    out: str | Path | None = None,
    seed: int = 0,
    beta: float = 0.5,
    settings: ExecutorSettings | None = None,
    plots: bool = True,
    *,
    model: WritheProMP | str | Path | None = None,
    model_settings: Mapping[str, object] | None = None,
    overwrite: bool = False,
) -> ScenarioRun:
    """Learn the task's model, sample one plan for ``context``, execute it and write ``out``.

    Parameters
    ----------
    name : str or Scenario
        A registered scenario (:func:`scenarios.tasks.registry.scenario_names`) or a task
        object, e.g. :func:`scenarios.tasks.folder.demo_folder` of one's own demonstrations.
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
    model : WritheProMP or path, optional
        A fitted model (or its file) to reuse instead of learning one.
    model_settings : mapping, optional
        ``{"n_basis": ..., "n_chunks": ...}`` over the task's model defaults (not with
        ``model``).
    overwrite : bool
        Replace ``out`` wholesale even if it holds files no run wrote.
    """
    if mode not in PLAN_MODES:
        raise ScenarioInputError(f"unknown mode {mode!r}; choose one of {PLAN_MODES}")
    scenario = get_scenario(name) if isinstance(name, str) else name
    if model is not None and model_settings and any(v is not None
                                                    for v in model_settings.values()):
        raise ScenarioInputError("a reused model has its settings; give model settings only "
                                 "when learning one")
    ctx = check_context(scenario, context)
    demos_rng, fit_rng, context_rng, sample_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    demos = scenario.demos(None, demos_rng)
    model_file = None
    if model is None:
        params = model_params(scenario, model_settings)
        check_basis(demos, params.get("n_basis", WritheProMP().get_params()["n_basis"]),
                    task_label(scenario))
        model = fit_demos(demos, params, fit_rng)
    else:
        if not isinstance(model, WritheProMP):
            model_file = Path(model)
            model = load_model(model_file)
        check_model(model, scenario, str(model_file or "model"))
    if ctx is None and scenario.context_spec() is not None:
        ctx = np.asarray(scenario.sample_context(context_rng), dtype=float)
    plan = sample_plan(model, ctx, mode, beta, sample_rng)
    base = settings or ExecutorSettings()
    settings = ExecutorSettings(**{**base.as_dict(), "scene": tuple(scenario.scene(ctx)),
                                   "seed": seed, "plots": plots})
    if out is None:
        return ScenarioRun(scenario, model, ctx, mode, plan, execute(plan, settings))
    # The executor's run-folder protocol: everything is written into the staged folder, which
    # replaces `out` only once complete (executor.runfolder).
    with open_run_folder(out, overwrite=overwrite) as folder:
        result = execute(plan, settings, folder)
        out_dir = folder.path
        model.save(out_dir / MODEL_FILE)
        meta = {"scenario": None if isinstance(scenario, DemoFolder) else scenario.name,
                "demos_folder": str(scenario.path) if isinstance(scenario, DemoFolder) else None,
                "model_file": None if model_file is None else str(model_file),
                "context": None if ctx is None else ctx.tolist(),
                "context_names": list(demos.context_names), "mode": mode, "beta": beta,
                "seed": seed, "demos": demos.source, "n_demos": demos.n_demos,
                "model": model.get_params(), "n_segments": int(len(model.segments_))}
        (out_dir / "scenario.json").write_text(json.dumps(meta, indent=2))
        if plots:
            plot_model(model, demos, out_dir / "model", context=ctx, seed=seed)
    return ScenarioRun(scenario, model, ctx, mode, plan, result)
