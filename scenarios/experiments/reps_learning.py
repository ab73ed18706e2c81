"""REPS learning of a new goal (Eq. (23), Fig. 16): in weight space, with writhe modulation, and
in writhe space, each beside its no-writhe controls.

``python -m scenarios reps --scenario feeding [--updates 10] [--samples 20] [--repetitions 10]
[--execute --jobs 2 --backend joblib] [--out DIR]``

The demos are those of the scenario; a new goal G is set (feeding: a plate position drawn from
the valid range; table-touch: a touch point; context-free scenarios: the mean trajectory's
midpoint moved 3 cm) and every trajectory tau is scored by Eq. (23),
R = -min_t ||y_t - G|| - lambda MSA(tau). The paper's lambda = 1/50 was chosen "so both terms
have similar relevance for the early samples"; MSA's units here are not the paper's, so lambda
is calibrated the same way (mean distance / mean MSA of the initial samples) unless
``msa_weight`` is given, and reported.

Search distributions (:mod:`scenarios.experiments.search_spaces`), each updated by episodic REPS
(:func:`model.reps.reps_update`, KL bound ``epsilon``) after every batch of ``samples``
rollouts. In weight space, on the model learned without context as in the paper: ``baseline``,
``mean``, ``shrunk(beta)``, ``writhe``, ``writhe-mean``, ``tempered(beta)``. Through the model
learned with context (where the task has one): ``writhe-space`` ([w; s], omega ~ p(omega | w, s)),
its no-writhe controls ``context-space`` ([s] alone) and ``pca-space`` ([v; s], v as many principal
coordinates of the positions as the writhe has dimensions).

The learning curve is the mean reward of each batch (updates 0..n), over repetitions.
``execute`` scores what the simulated Panda executed instead of the plan: every update's rollouts
of every mode and repetition go through the batch runner at once (``jobs``, ``backend``), each
with its own executor seed, so the curves do not depend on the number of jobs.

Outputs: ``reps.json``, ``reps.md``, ``reps_curves.png`` in ``out``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from executor.settings import ExecutorSettings
from model import WritheProMP, mean_squared_acceleration
from scenarios.errors import ScenarioInputError
from scenarios.experiments.effects import equal_variance_beta
from scenarios.experiments.outputs import write_json
from scenarios.experiments.provenance import execution_provenance
from scenarios.experiments.reps_report import plot_curves, summary_rows, to_markdown
from scenarios.experiments.rollouts import execute_trajectories, label_key, rollout_seed
from scenarios.experiments.search_spaces import (
    JointWritheSearch,
    LatentSearch,
    SearchDistribution,
    WeightSearch,
    pca_joint,
)
from scenarios.pipeline.fit import fit_scenario_model
from scenarios.tasks.registry import get_scenario

__all__ = ["DEFAULT_MODES", "REPS_MODES", "Task", "learn", "make_search", "reps_experiment",
           "to_markdown"]

#: Search distributions, in the order tables report them.
REPS_MODES = ("baseline", "mean", "shrunk", "writhe", "writhe-mean", "tempered",
              "writhe-space", "context-space", "pca-space")
DEFAULT_MODES = REPS_MODES
#: Those searched through the model learned with context.
SPACE_MODES = ("writhe-space", "context-space", "pca-space")
_WRITHE_SCALE = {"writhe": 1.0, "writhe-mean": 0.0}


@dataclass(frozen=True)
class Task:
    """What the learners need: the models, the goal G (m) and the reward's MSA weight.

    ``model`` is learned without context (the paper's setup); ``context_model`` with the
    demos' contexts (the same model when the task has none).
    """

    model: WritheProMP
    goal: np.ndarray
    msa_weight: float
    context_model: WritheProMP | None = None

    @property
    def with_context(self) -> WritheProMP:
        return self.model if self.context_model is None else self.context_model


def mode_label(mode: str, beta: float) -> str:
    """Row label: ``shrunk(0.5)``, ``tempered(0.5)`` or the mode's name."""
    return f"{mode}({beta:.3g})" if mode in ("shrunk", "tempered") else mode


def learner_specs(modes: Sequence[str], beta: float, explained: float
                  ) -> list[tuple[str, str, float]]:
    """(label, mode, beta) of every learner, in table order.

    ``writhe-mean`` brings its equal-variance no-writhe control ``shrunk(1 - e)`` along
    (e: the context-free model's ``writhe_explained_``; its first batch has the positional
    variance of writhe-mean's, :func:`scenarios.experiments.effects.equal_variance_beta`).
    """
    specs = []
    for m in modes:
        b = beta if m in ("shrunk", "tempered") else 0.0 if m == "writhe-mean" else 1.0
        specs.append((mode_label(m, b), m, b))
        if m == "writhe-mean":
            b_eq = equal_variance_beta(0.0, explained)
            specs.append((mode_label("shrunk", b_eq), "shrunk", b_eq))
    return list({lab: (lab, m, b) for lab, m, b in specs}.values())


def make_search(task: Task, mode: str, beta: float, mapping: str = "sample"
                ) -> SearchDistribution:
    """The search distribution of ``mode`` (module docstring), at the demos.

    Raises
    ------
    ScenarioInputError
        On an unknown mode, or ``context-space`` for a task without context.
    """
    if mode in ("baseline", "shrunk", "mean"):
        return WeightSearch(task.model, beta if mode == "shrunk" else 1.0, mode != "mean")
    if mode in ("writhe", "writhe-mean", "tempered"):
        return JointWritheSearch(task.model, _WRITHE_SCALE.get(mode, beta))
    m = task.with_context
    if mode == "writhe-space":
        return LatentSearch(m, m.joint_, m.writhe_, m.contexts_, mapping)
    if mode == "context-space":
        if m.contexts_ is None:
            raise ScenarioInputError("context-space needs a task with a context")
        return LatentSearch(m, m.joint_, np.zeros((len(m.contexts_), 0)), m.contexts_, mapping)
    if mode == "pca-space":
        joint, v = pca_joint(m, m.writhe_dim_)
        return LatentSearch(m, joint, v, m.contexts_, mapping)
    raise ScenarioInputError(f"unknown REPS mode {mode!r}; choose from {', '.join(REPS_MODES)}")


def default_goal(scenario, model: WritheProMP, rng: np.random.Generator) -> np.ndarray:
    """A new goal: a random valid plate/touch point, or the mean path's midpoint moved 3 cm."""
    if scenario.context_bounds() is not None:
        return np.asarray(scenario.sample_context(rng), float)[:3]
    pos = model.promp_.mean_trajectory()[0]
    return pos[len(pos) // 2] + np.array([0.0, 0.03, 0.03])[: pos.shape[1]]


def rewards_of(task: Task, positions: np.ndarray, accelerations: np.ndarray) -> np.ndarray:
    """Eq. (23) with MSA weight ``task.msa_weight``; positions/accelerations (n, n_steps, d)."""
    dist = np.linalg.norm(positions - task.goal, axis=-1).min(axis=-1)
    return -dist - task.msa_weight * np.asarray(mean_squared_acceleration(accelerations))


def calibrate_msa_weight(model: WritheProMP, goal: np.ndarray, rng: np.random.Generator,
                         n: int = 200) -> float:
    """Mean distance / mean MSA of initial samples: both terms of Eq. (23) weigh alike."""
    res = model.sample(n, mode="baseline", rng=rng)
    dist = np.linalg.norm(res.positions - goal, axis=-1).min(axis=-1)
    return float(dist.mean() / np.mean(mean_squared_acceleration(res.accelerations)))


@dataclass
class Learner:
    """One REPS run of one mode: its search distribution, random stream and records."""

    label: str
    run: int
    search: SearchDistribution
    rng: np.random.Generator
    curve: list[float] = field(default_factory=list)
    kls: list[float] = field(default_factory=list)
    faults: int = 0


@dataclass(frozen=True)
class Execution:
    """How rollouts are executed: executor settings, seed, jobs, backend."""

    settings: ExecutorSettings
    seed: int
    jobs: int = 1
    backend: str = "joblib"


def run_learners(task: Task, learners: Sequence[Learner], updates: int, samples: int,
                 epsilon: float, execution: Execution | None = None,
                 progress: bool = True) -> None:
    """Advance every learner through ``updates`` REPS updates, in lock step.

    Each batch of every learner is drawn, rolled out (planned, or all of them executed in one
    call of the batch runner) and scored; then every learner updates. Fills each learner's
    ``curve`` (updates + 1 mean rewards), ``kls`` and ``faults``.
    """
    bar = tqdm(total=(updates + 1) * len(learners), desc="REPS", unit="batch",
               disable=not progress or execution is not None)
    for u in range(updates + 1):
        draws = [lr.search.draw(samples, lr.rng) for lr in learners]
        planned = [lr.search.model.trajectory(d.weights) for lr, d in zip(learners, draws,
                                                                          strict=True)]
        pos = [p[0] for p in planned]
        acc = [p[2] for p in planned]
        if execution is not None:
            times = task.model.promp_.times_
            seeds = [rollout_seed(execution.seed, label_key(lr.label), lr.run, u, i)
                     for lr in learners for i in range(samples)]
            done = execute_trajectories(times, np.concatenate(pos), seeds, execution.settings,
                                        execution.jobs, execution.backend, progress,
                                        desc=f"REPS batch {u}/{updates}")
            for k, lr in enumerate(learners):
                sl = slice(k * samples, (k + 1) * samples)
                pos[k], acc[k] = done.positions[sl], done.accelerations[sl]
                lr.faults += sum(s != "ok" for s in done.status[sl])
        for k, (lr, d) in enumerate(zip(learners, draws, strict=True)):
            r = rewards_of(task, pos[k], acc[k])
            lr.curve.append(float(r.mean()))
            if u < updates:
                lr.kls.append(lr.search.update(d, pos[k], r, epsilon))
            bar.update(1)
    bar.close()


def learn(task: Task, mode: str, beta: float, updates: int, samples: int, epsilon: float,
          rng: np.random.Generator, mapping: str = "sample") -> np.ndarray:
    """One planned REPS run; the mean reward of every batch, shape (updates + 1,)."""
    b = beta if mode in ("shrunk", "tempered") else 0.0 if mode == "writhe-mean" else 1.0
    learner = Learner(mode_label(mode, b), 0, make_search(task, mode, b, mapping), rng)
    run_learners(task, [learner], updates, samples, epsilon, progress=False)
    return np.array(learner.curve)


def build_task(name: str, seed: int, msa_weight: float | None = None) -> Task:
    """The scenario's models (without and with context, same demos), goal and lambda."""
    scenario = get_scenario(name)
    model, _ = fit_scenario_model(scenario, np.random.default_rng([seed, 0]),
                                  with_context=False)
    context_model = None
    if scenario.context_bounds() is not None:
        context_model, _ = fit_scenario_model(scenario, np.random.default_rng([seed, 0]))
    goal = default_goal(scenario, model, np.random.default_rng([seed, 1]))
    weight = (calibrate_msa_weight(model, goal, np.random.default_rng([seed, 2]))
              if msa_weight is None else float(msa_weight))
    return Task(model, goal, weight, context_model)


def reps_experiment(name: str = "feeding", modes: Sequence[str] | None = None,
                    beta: float = 0.5, updates: int = 10, samples: int = 20,
                    repetitions: int = 10, epsilon: float = 0.5,
                    msa_weight: float | None = None, seed: int = 0, execute: bool = False,
                    out: Path | None = None, progress: bool = True, jobs: int = 1,
                    backend: str = "joblib", mapping: str = "sample",
                    executor: ExecutorSettings | None = None) -> dict:
    """Learning curves of every mode; writes ``out`` if given.

    ``executor``: the settings executed rollouts run with (plant, mismatch, ...; default
    :class:`~executor.settings.ExecutorSettings`'s), ``seed`` and no plots in place.

    ``modes=None``: every mode of :data:`REPS_MODES` the task supports (``context-space``
    needs a context); ``writhe-mean`` brings its equal-variance control (:func:`learner_specs`).

    Raises
    ------
    ScenarioInputError
        On an unknown mode or mapping, or a mode the task does not support.
    """
    if mapping not in ("sample", "mean"):
        raise ScenarioInputError(f"mapping must be 'sample' or 'mean', got {mapping!r}")
    task = build_task(name, seed, msa_weight)
    if modes is None:
        modes = [m for m in REPS_MODES
                 if m != "context-space" or task.with_context.contexts_ is not None]
    specs = learner_specs(modes, beta, task.model.writhe_explained_)
    learners = [Learner(lab, r, make_search(task, m, b, mapping),
                        np.random.default_rng([seed, label_key(lab), r]))
                for lab, m, b in specs for r in range(repetitions)]
    settings = replace(executor or ExecutorSettings(), seed=seed, plots=False)
    execution = Execution(settings, seed, jobs, backend) if execute else None
    provenance = execution_provenance(settings)  # the code that runs, before it runs
    run_learners(task, learners, updates, samples, epsilon, execution, progress)
    labels = list(dict.fromkeys(lr.label for lr in learners))
    curves = {lab: np.array([lr.curve for lr in learners if lr.label == lab]) for lab in labels}
    kls = {lab: np.array([lr.kls for lr in learners if lr.label == lab]) for lab in labels}
    faults = {lab: sum(lr.faults for lr in learners if lr.label == lab) for lab in labels}
    dims = {lr.label: lr.search.dim for lr in learners if lr.run == 0}
    result = {"scenario": name, "goal_m": task.goal, "msa_weight": task.msa_weight,
              "msa_weight_calibrated": msa_weight is None, "updates": updates,
              "samples_per_update": samples, "repetitions": repetitions, "epsilon": epsilon,
              "beta": beta, "mapping": mapping, "executed": execute, "seed": seed,
              "writhe_dim": {"without_context": int(task.model.writhe_dim_),
                             "with_context": int(task.with_context.writhe_dim_)},
              "search_dims": dims,
              "rollouts_per_mode": repetitions * (updates + 1) * samples,
              "faulted_rollouts": faults,
              "curves": {lab: {"mean": c.mean(axis=0), "std": c.std(axis=0), "runs": c}
                         for lab, c in curves.items()},
              "kl_max": {lab: float(k.max()) if k.size else 0.0 for lab, k in kls.items()}}
    if execute:
        result["execution"] = provenance
    result["rows"] = summary_rows(result)
    if out is not None:
        write_json(out / "reps.json", result)
        (out / "reps.md").write_text(to_markdown(result))
        plot_curves(result, out / "reps_curves.png")
    return result
