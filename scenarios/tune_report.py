"""Controller tuning: the study's report, ``pareto.json`` and the Pareto-front plot."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import optuna

from executor.plan import Plan
from scenarios.tune_study import OBJECTIVES, pareto_front, quiet_optuna


def report(study: optuna.Study, out_dir: str | Path, plan: Plan | None = None) -> dict:
    """Write ``pareto.json`` and ``pareto.png`` (optuna's Pareto-front plot) into ``out_dir``.

    Returns
    -------
    dict
        The content of ``pareto.json``: counts, the defaults trial and the front, each entry
        with its objectives, parameters and the settings they give (``settings_from_params``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    states = optuna.trial.TrialState
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == states.COMPLETE]
    front = pareto_front(study)
    front_numbers = {t.number for t in front}
    defaults = next((t for t in trials if t.user_attrs.get("defaults")), None)
    content = {
        "study_name": study.study_name,
        "plan": None if plan is None else plan.source,
        "objectives": list(OBJECTIVES),
        "directions": ["minimize"] * len(OBJECTIVES),
        "n_trials": len(trials),
        "n_complete": len(complete),
        "n_failed": sum(t.state == states.FAIL for t in trials),
        "n_infeasible": sum(any(v > 0 for v in t.constraints.values()) for t in complete),
        "defaults": None if defaults is None else _entry(defaults, front_numbers),
        "pareto_front": [_entry(t, front_numbers) for t in front],
    }
    (out / "pareto.json").write_text(json.dumps(content, indent=2) + "\n")
    _plot(study, defaults, out / "pareto.png")
    return content


def _entry(trial: optuna.trial.FrozenTrial, front_numbers: set[int]) -> dict:
    entry: dict[str, Any] = {"trial": trial.number, "state": trial.state.name,
                             "on_front": trial.number in front_numbers}
    if trial.values is not None:
        entry.update(zip(OBJECTIVES, trial.values, strict=True))
    entry["params"] = dict(trial.params)
    entry["constraints"] = dict(trial.constraints)
    entry["user_attrs"] = dict(trial.user_attrs)
    return entry


def _plot(study: optuna.Study, defaults: optuna.trial.FrozenTrial | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization.matplotlib import plot_pareto_front

    with quiet_optuna():
        if not any(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials):
            fig, ax = plt.subplots()
            ax.set_title("no complete trial")
        else:
            ax = plot_pareto_front(study, target_names=["tracking RMS (mm)",
                                                        "executed MSA (m²/s⁴)"])
            fig = ax.figure
            if defaults is not None and defaults.values is not None:
                ax.scatter(*defaults.values, marker="*", s=180, color="black", zorder=5,
                           label="defaults")
                ax.legend()
            ax.set_xscale("log")
            ax.set_yscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
