"""Controller tuning: the study's report, ``pareto.json`` and the Pareto-front figure."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import optuna
from matplotlib.figure import Figure

from executor.plan import Plan
from scenarios.experiments.tuning.study import MAX_TRACKING_RMS_MM, OBJECTIVES, pareto_front
from scenarios.figures.canvas import save_png


def report(study: optuna.Study, out_dir: str | Path, plan: Plan | None = None) -> dict:
    """Write ``pareto.json`` and ``pareto.png`` (the trials and their Pareto front) to ``out_dir``.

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
        # Failed for not following the plan (status deviated or tracking RMS over the bound).
        "n_pruned": sum("pruned" in t.user_attrs for t in trials),
        "max_tracking_rms_mm": MAX_TRACKING_RMS_MM,
        # Left RUNNING by a killed process (failed on resume) or cut short by SIGINT.
        "interrupted_trials": list(study.user_attrs.get("interrupted_trials", [])),
        "defaults": None if defaults is None else _entry(defaults, front_numbers),
        "pareto_front": [_entry(t, front_numbers) for t in front],
    }
    (out / "pareto.json").write_text(json.dumps(content, indent=2) + "\n")
    _plot(trials, front, defaults, out / "pareto.png")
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


def _plot(trials: list[optuna.trial.FrozenTrial], front: list[optuna.trial.FrozenTrial],
          defaults: optuna.trial.FrozenTrial | None, path: Path) -> None:
    """Every complete trial's objectives, the Pareto front and the defaults, on log axes."""
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.add_subplot()
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        ax.set_title("no complete trial")
    else:
        front_numbers = {t.number for t in front}
        infeasible = [t for t in complete if any(v > 0 for v in t.constraints.values())]
        shown = front_numbers | {t.number for t in infeasible}
        dominated = [t for t in complete if t.number not in shown]
        for group, style in ((dominated, {"color": "tab:blue", "label": "dominated trials"}),
                             (infeasible, {"color": "0.6", "marker": "x",
                                           "label": "infeasible (fault or limit)"})):
            if group:
                ax.scatter(*zip(*(t.values for t in group), strict=True), s=20, **style)
        if front:
            ax.plot(*zip(*(t.values for t in front), strict=True), "o-", color="tab:red",
                    ms=5, label="Pareto front")
        if defaults is not None and defaults.values is not None:
            ax.scatter(*defaults.values, marker="*", s=180, color="black", zorder=5,
                       label="defaults")
        ax.set(xscale="log", yscale="log", xlabel="tracking RMS (mm)",
               ylabel="executed MSA (m²/s⁴)", title=f"Pareto front of {len(complete)} trials")
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path, dpi=120)
