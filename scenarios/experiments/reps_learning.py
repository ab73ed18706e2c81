"""REPS learning of a new goal (Eq. (23), Fig. 16), with and without writhe modulation.

``python -m scenarios reps --scenario feeding [--updates 10] [--samples 20] [--repetitions 10]
[--execute] [--out DIR]``

The scenario's model is learned without context (as in the paper's experiment); a new goal G is
set (feeding: a plate position drawn from the valid range; context-free scenarios: the mean
trajectory's midpoint moved 3 cm) and every trajectory tau is scored by Eq. (23),
R = -min_t ||y_t - G|| - lambda MSA(tau). The paper's lambda = 1/50 was chosen "so both terms
have similar relevance for the early samples"; MSA's units here are not the paper's, so lambda
is calibrated the same way (mean distance / mean MSA of the initial samples) unless
``--msa-weight`` is given, and reported.

Search distributions, each updated by episodic REPS (:func:`model.reps.reps_update`, KL bound
``--epsilon``) after every batch of ``--samples`` rollouts:

- ``baseline``: a Gaussian over the ProMP weights omega, started at the demos' N(mu, Sigma).
- ``writhe`` / ``writhe-mean`` / ``tempered(beta)``: a Gaussian over [w; omega], started at the
  demos' writhe and weights; samples draw w from its marginal with the covariance scaled by 1,
  0 or beta, then omega ~ p(omega | w) (Eq. (12)). The update refits the joint to the rollouts'
  weights and the writhe *recomputed from their trajectories*, so it keeps describing how the
  motion curls.

The learning curve is the mean reward of each batch (updates 0..n), over repetitions: mean and
two standard deviations, as in Fig. 16. ``--execute`` scores the trajectories the simulated Panda
executed instead of the planned ones (slow: one simulation per rollout).
Outputs: ``reps.json``, ``reps.md``, ``reps_curves.png`` in ``--out``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from tqdm.auto import tqdm

from model import WritheProMP, mean_squared_acceleration
from model.gaussian import Gaussian
from model.reps import reps_update
from model.writhe_joint import WritheJoint
from scenarios.experiments.outputs import markdown_table, write_json
from scenarios.figures.canvas import save_png
from scenarios.pipeline.fit import fit_scenario_model
from scenarios.pipeline.plans import plan_from_samples
from scenarios.tasks.registry import get_scenario

DEFAULT_MODES = ("baseline", "writhe", "writhe-mean", "tempered")
_SCALE = {"writhe": 1.0, "writhe-mean": 0.0}


@dataclass(frozen=True)
class Task:
    """What the learner needs: the fitted model, the goal G (m) and the reward's MSA weight."""

    model: WritheProMP
    goal: np.ndarray
    msa_weight: float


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


class _Policy:
    """A Gaussian search distribution over omega, or over [w; omega] with a writhe scale."""

    def __init__(self, model: WritheProMP, mode: str, beta: float):
        self.model, self.mode = model, mode
        self.scale = None if mode == "baseline" else _SCALE.get(mode, beta)
        self.n_w = 0 if self.scale is None else model.writhe_.shape[1]
        x = model.promp_.weights_
        if self.scale is not None:
            x = np.hstack([model.writhe_, x])
        self.set(x.mean(axis=0), np.cov(x, rowvar=False, bias=True)
                 + model.cov_regularization * np.eye(x.shape[1]))

    def set(self, mean: np.ndarray, cov: np.ndarray) -> None:
        if self.scale is None:
            self.gaussian = Gaussian(mean, cov, regularization=0.0)
            return
        blocks = {"w": slice(0, self.n_w), "omega": slice(self.n_w, None)}
        self.joint = WritheJoint(Gaussian(mean, cov, blocks, 0.0), np.zeros(self.n_w),
                                 np.ones(self.n_w))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Weights omega, shape (n, n_w)."""
        if self.scale is None:
            return self.gaussian.sample(n, rng)
        p_w = self.joint.writhe_distribution()
        w = p_w.mean + np.sqrt(self.scale) * (p_w.sample(n, rng) - p_w.mean)
        return self.joint.sample_weights_given_writhe(w, None, rng=rng)

    def update(self, omega: np.ndarray, positions: np.ndarray, rewards: np.ndarray,
               epsilon: float) -> None:
        x = omega
        if self.scale is not None:
            x = np.hstack([self.model.writhe_vectors(positions), omega])
        upd = reps_update(x, rewards, epsilon, self.model.cov_regularization)
        self.set(upd.mean, upd.cov)


def learn(task: Task, mode: str, beta: float, updates: int, samples: int, epsilon: float,
          rng: np.random.Generator, executor=None) -> np.ndarray:
    """One REPS run; the mean reward of every batch, shape (updates + 1,)."""
    policy = _Policy(task.model, mode, beta)
    curve = np.empty(updates + 1)
    for u in range(updates + 1):
        omega = policy.sample(samples, rng)
        pos, _, acc = task.model.trajectory(omega)
        if executor is not None:
            pos, acc = executor(task.model.promp_.times_, pos)
        r = rewards_of(task, pos, acc)
        curve[u] = r.mean()
        if u < updates:
            policy.update(omega, pos, r, epsilon)
    return curve


def executed_rollouts(times: np.ndarray, positions: np.ndarray):
    """Execute each planned trajectory; executed TCP positions and accelerations on ``times``.

    The executed tracking phase is mapped back to plan time through the run's time scaling. A
    run stopped by a fault is scored on what it executed: after the stop the TCP holds where it
    came to rest (zero acceleration), so falling short of the goal costs reward.
    """
    from executor.execution import execute
    from executor.settings import ExecutorSettings

    settings = ExecutorSettings(plots=False)
    pos_out, acc_out = np.empty_like(positions), np.zeros_like(positions)
    for i, p in enumerate(positions):
        res = execute(plan_from_samples(times, p), settings)
        log, track = res.log, res.log.phase_mask("track")
        if not track.any():  # never started (first point out of reach): stays at the start
            pos_out[i] = p[0]
            continue
        t = log["t"][track]
        tt = (t - t[0]) / float(res.summary.get("time_scaling") or 1.0)
        for d in range(positions.shape[-1]):
            pos_out[i, :, d] = np.interp(times, tt, log["tcp_pos"][track, d])
            acc_out[i, :, d] = np.interp(times, tt, log["tcp_acc"][track, d], right=0.0)
    return pos_out, acc_out


def reps_experiment(name: str = "feeding", modes: Sequence[str] = DEFAULT_MODES,
                    beta: float = 0.5, updates: int = 10, samples: int = 20,
                    repetitions: int = 10, epsilon: float = 0.5,
                    msa_weight: float | None = None, seed: int = 0, execute: bool = False,
                    out: Path | None = None, progress: bool = True) -> dict:
    """Learning curves of every mode; writes ``out`` if given."""
    scenario = get_scenario(name)
    rng = np.random.default_rng(seed)
    model, _ = fit_scenario_model(scenario, rng, with_context=False)
    goal = default_goal(scenario, model, rng)
    weight = calibrate_msa_weight(model, goal, rng) if msa_weight is None else float(msa_weight)
    task = Task(model, goal, weight)
    curves = {}
    bar = tqdm(total=len(modes) * repetitions, desc="REPS", disable=not progress)
    for k, mode in enumerate(modes):
        runs = []
        for r in range(repetitions):
            run_rng = np.random.default_rng([seed, k, r])
            runs.append(learn(task, mode, beta, updates, samples, epsilon, run_rng,
                              executed_rollouts if execute else None))
            bar.update(1)
        label = f"tempered({beta:g})" if mode == "tempered" else mode
        curves[label] = np.array(runs)
    bar.close()
    rows = [{"mode": lab, "first_mean": float(c[:, 0].mean()), "last_mean": float(c[:, -1].mean()),
             "last_std": float(c[:, -1].std()),
             "improved_in_runs": int(np.sum(c[:, -1] > c[:, 0]))} for lab, c in curves.items()]
    result = {"scenario": name, "goal_m": goal, "msa_weight": weight,
              "msa_weight_calibrated": msa_weight is None, "updates": updates,
              "samples_per_update": samples, "repetitions": repetitions, "epsilon": epsilon,
              "executed": execute, "seed": seed, "rows": rows,
              "curves": {lab: {"mean": c.mean(axis=0), "std": c.std(axis=0)}
                         for lab, c in curves.items()}}
    if out is not None:
        write_json(out / "reps.json", result)
        (out / "reps.md").write_text(to_markdown(result))
        plot_curves(curves, out / "reps_curves.png", f"{name}: REPS on a new goal")
    return result


def to_markdown(result: dict) -> str:
    header = ["mode", "mean reward, first batch", "mean reward, last batch", "improved runs"]
    body = [[r["mode"], r["first_mean"], f"{r['last_mean']:.4g} ± {r['last_std']:.2g}",
             f"{r['improved_in_runs']}/{result['repetitions']}"] for r in result["rows"]]
    return (f"### REPS, {result['scenario']} ({result['updates']} updates x "
            f"{result['samples_per_update']} samples, {result['repetitions']} repetitions, "
            f"{'executed' if result['executed'] else 'planned'})\n\n"
            f"{markdown_table(header, body)}\n\nMSA weight lambda = {result['msa_weight']:.4g}"
            f"{' (calibrated)' if result['msa_weight_calibrated'] else ''}.\n")


def plot_curves(curves: dict[str, np.ndarray], path: Path, title: str) -> Path:
    """Mean reward per update with a band of two standard deviations (Fig. 16).

    ``curves[label]`` is ``(repetitions, updates + 1)``: each repetition's mean reward (m, Eq.
    23) over the samples of each batch.
    """
    fig = Figure(figsize=(7, 4.2))
    ax = fig.add_subplot()
    for label, c in curves.items():
        x = np.arange(c.shape[1])
        m, s = c.mean(axis=0), c.std(axis=0)
        (line,) = ax.plot(x, m, lw=2, ls="--" if label == "baseline" else "-", label=label)
        ax.fill_between(x, m - 2 * s, m + 2 * s, color=line.get_color(), alpha=0.15, lw=0,
                        label=f"{label}: ±2 std over {c.shape[0]} repetitions")
    ax.set(xlabel="policy update (iteration)", ylabel="mean reward (m, Eq. 23)",
           title=f"{title}\nlines: mean over repetitions; bands: ±2 std")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return save_png(fig, path)
