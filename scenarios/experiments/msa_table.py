"""The MSA table of Sect. 4 for every sampling mode and its no-writhe controls, planned and
executed.

``python -m scenarios msa-table --scenario NAME --samples 1000 [--execute K] [--rest MODE]``

For ``--samples`` random situations (a context drawn per sample from the scenario's valid
range; none for context-free scenarios) one trajectory is sampled in every mode, every mode on
the same contexts (common random numbers):

- no writhe: ``baseline`` (omega ~ p(omega|s)), ``mean`` (omega = E[omega|s]), ``shrunk(beta)``
  (Sigma_{omega|s} scaled by beta), including the equal-variance controls of the writhe modes;
- writhe: ``writhe`` (w ~ p(w|s), then omega ~ p(omega|w, s); the baseline's law),
  ``writhe-mean`` (w = mu_{w|s}) and ``tempered(beta)``.

Reported per mode: the planned MSA (mean over time of ||y''||^2, m^2/s^4), mean and std, the
diversity (mean pairwise RMS distance, m) beside it, and the planned MSA of the same mode with
the rest constraint off over on (the model is fitted twice, ``rest="none"`` and the table's
``rest``). A second table gives the writhe's own effect: each writhe mode against its same-beta
and equal-variance no-writhe controls (:mod:`scenarios.experiments.effects`). With
``--execute K`` the first K plans of every mode run on the simulated Panda through
:func:`scenarios.batch.run_batch` (``jobs``, ``backend``; plan i of mode m gets its own seed, so
the numbers do not depend on the number of jobs), and the executed MSA, tracking error and
faults are reported under a line naming the plant and executor settings
(:mod:`scenarios.experiments.provenance`).

The paper's figures: MSA without writhe 20.22 +- 8.03, with writhe 9.78 +- 3.81 (1000 samples,
ratio 2.07; their units and time scale are unknown, so only the ratio compares).

Outputs in ``out``: ``msa_table.json``, ``msa_table.md``, ``msa_hist.png``.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from executor.settings import ExecutorSettings
from model import WritheProMP, diversity, mean_squared_acceleration
from scenarios.batch.runner import raise_if_interrupted, run_batch
from scenarios.errors import ScenarioInputError
from scenarios.experiments.effects import ModeSpec, effect_rows, mode_specs
from scenarios.experiments.outputs import markdown_table, write_json
from scenarios.experiments.provenance import execution_provenance
from scenarios.experiments.rollouts import label_key
from scenarios.figures.canvas import save_png
from scenarios.pipeline.plans import plan_from_samples
from scenarios.tasks.registry import get_scenario

PAPER = {"baseline": (20.22, 8.03), "writhe": (9.78, 3.81), "ratio": 20.22 / 9.78}
DEFAULT_BETAS = (0.25, 0.5)
REST_CHOICES = ("auto", "none", "both", "start", "end")
logger = logging.getLogger(__name__)


def sample_contexts(scenario, n: int, rng: np.random.Generator) -> np.ndarray | None:
    """``n`` random valid contexts ``(n, d_s)``, or None for a context-free scenario."""
    if scenario.context_bounds() is None:
        return None
    return np.stack([scenario.sample_context(rng) for _ in range(n)])


def planned_table(model: WritheProMP, contexts: np.ndarray | None, n: int,
                  specs: Sequence[ModeSpec], seed: int) -> dict[str, dict]:
    """Planned MSA and positions per row, every row on the same contexts.

    Row ``label`` draws from ``default_rng([seed, label_key(label)])``.

    Returns ``{label: {"mode", "beta", "msa" (n,), "positions" (n, n_steps, d), "times"}}``.
    """
    out = {}
    for spec in specs:
        rng = np.random.default_rng([seed, label_key(spec.label)])
        res = model.sample(n, contexts, mode=spec.mode, beta=spec.beta, rng=rng)
        out[spec.label] = {"mode": spec.mode, "beta": spec.beta, "times": res.times,
                           "positions": res.positions,
                           "msa": np.asarray(mean_squared_acceleration(res.accelerations))}
    return out


def executed_table(planned: dict[str, dict], k: int, seed: int, jobs: int, backend: str,
                   settings: ExecutorSettings, progress: bool = True) -> dict[str, list[dict]]:
    """Execute the first ``k`` plans of every row; their summaries by row label.

    Plan i of row ``label`` runs with the executor seed ``SeedSequence([seed,
    label_key(label)], spawn_key=(i,))``: independent of the batch's order and size.
    """
    labels = list(planned)
    plans, per_plan = [], []
    for lab in labels:
        for i in range(k):
            positions = _as_3d(planned[lab]["positions"][i])
            plans.append(plan_from_samples(planned[lab]["times"], positions))
            child = np.random.SeedSequence([seed, label_key(lab)], spawn_key=(i,))
            per_plan.append(dataclasses.replace(
                settings, seed=int(child.generate_state(1, dtype=np.uint32)[0])))
    summaries = run_batch(plans, per_plan, jobs=jobs, backend=backend, progress=progress,
                          spawn_seeds=False, desc="msa-table")
    raise_if_interrupted(summaries)
    return {lab: summaries[j * k:(j + 1) * k] for j, lab in enumerate(labels)}


def _as_3d(positions: np.ndarray) -> np.ndarray:
    if positions.shape[-1] == 3:
        return positions
    raise ValueError("the executor needs 3-D TCP positions")


def executed_msa(runs: list[dict]) -> np.ndarray:
    """Executed MSA (m^2/s^4) of the runs that reached the end of their plan."""
    return np.array([s["executed_msa"] for s in runs if s["status"] == "ok"], dtype=float)


def summarize(planned: dict[str, dict], executed: dict[str, list[dict]] | None,
              by_rest: dict[str, dict[str, dict]] | None = None) -> list[dict]:
    """One row per mode: planned MSA mean/std, ratio to baseline, diversity, rest ratio,
    executed figures.

    ``by_rest``: the planned rows of the models with ``rest="none"`` and ``rest="auto"``
    (``{"none": planned, "auto": planned}``) for the column rest off / on.
    """
    base = float(np.mean(planned["baseline"]["msa"]))
    rows = []
    for label, p in planned.items():
        msa = p["msa"]
        row = {"mode": label, "beta": p["beta"], "n": int(msa.size),
               "planned_msa_mean": float(msa.mean()),
               "planned_msa_std": _rounding_to_zero(msa.std(), float(msa.mean())),
               "baseline_over_mode": base / float(msa.mean()),
               "diversity_m": _rounding_to_zero(diversity(p["positions"]))}
        if by_rest is not None:
            off, on = (float(np.mean(by_rest[r][label]["msa"])) for r in ("none", "auto"))
            row |= {"planned_msa_mean_rest_none": off, "planned_msa_mean_rest_auto": on,
                    "rest_none_over_auto": off / on}
        if executed is not None:
            runs = executed[label]
            ok = [s for s in runs if s["status"] == "ok"]
            exe = executed_msa(runs)
            pla = np.array([s["planned_msa"] for s in ok], dtype=float)
            row |= {"executed_n": len(runs), "executed_ok": len(ok),
                    "executed_msa_mean": float(exe.mean()) if ok else float("nan"),
                    "executed_msa_std": float(exe.std()) if ok else float("nan"),
                    # Same plans on both sides (the executed ones are the first K samples).
                    "executed_over_planned": float(np.mean(exe / pla)) if ok else float("nan"),
                    "tracking_rms_mm_mean": float(np.mean([s["tracking_rms_mm"] for s in ok]))
                    if ok else float("nan"),
                    "time_scaling_max": float(max(s["time_scaling"] for s in ok))
                    if ok else float("nan"),
                    "faults": sorted({s["status"] for s in runs} - {"ok"})}
        rows.append(row)
    return rows


def _rounding_to_zero(value: float, scale: float = 1.0) -> float:
    """0 for a spread that is only rounding (``mean`` without context draws one trajectory)."""
    return 0.0 if abs(value) <= 1e-12 * max(abs(scale), 1.0) else float(value)


def _ratio(row: dict, key: str) -> str:
    r, se = row.get(key), row.get(f"{key}_se")
    if r is None or not np.isfinite(r):
        return "n/a"
    return f"{r:.3g} ± {se:.2g}" if se is not None and np.isfinite(se) else f"{r:.3g}"


def to_markdown(result: dict) -> str:
    """The scenario's two tables as Markdown: modes, then the writhe's own effect."""
    executed = result["executed_per_mode"] > 0
    rows = result["rows"]
    header = ["mode", "planned MSA (m²/s⁴)", "baseline / mode", "diversity (m)",
              "rest off / on"]
    if executed:
        header += ["executed MSA (m²/s⁴)", "executed / planned", "tracking RMS (mm)",
                   "max time scaling", "ok runs"]
    body = []
    for r in rows:
        line = [r["mode"], f"{r['planned_msa_mean']:.4g} ± {r['planned_msa_std']:.3g}",
                r["baseline_over_mode"], r["diversity_m"], r.get("rest_none_over_auto", "n/a")]
        if executed:
            faults = f" ({', '.join(r['faults'])})" if r["faults"] else ""
            line += [f"{r['executed_msa_mean']:.4g} ± {r['executed_msa_std']:.3g}",
                     r["executed_over_planned"], r["tracking_rms_mm_mean"],
                     r["time_scaling_max"], f"{r['executed_ok']}/{r['executed_n']}{faults}"]
        body.append(line)
    eff_header = ["writhe mode", "same-β control", "MSA control / mode"]
    eff_header += ["executed"] if executed else []
    eff_header += ["diversity control / mode", "equal-variance control", "MSA control / mode"]
    eff_header += ["executed"] if executed else []
    eff_header += ["diversity control / mode"]
    eff_body = []
    for e in result["effects"]:
        line = [e["mode"], e["control"], _ratio(e, "control_msa_ratio")]
        line += [_ratio(e, "control_executed_msa_ratio")] if executed else []
        line += [e["control_diversity_ratio"], e["equal_variance"],
                 _ratio(e, "equal_variance_msa_ratio")]
        line += [_ratio(e, "equal_variance_executed_msa_ratio")] if executed else []
        line += [e["equal_variance_diversity_ratio"]]
        eff_body.append(line)
    ctx = "one random valid context per sample" if result["has_context"] else "no context"
    text = (f"#### {result['scenario']}\n\n"
            f"{result['samples']} samples per mode ({ctx}), seed {result['seed']}; "
            f"{result['n_demos']} demos ({result['demos']}), {result['n_segments']} segment(s), "
            f"writhe dimension {result['writhe_dim']}, writhe explains "
            f"{result['writhe_explained']:.2f} of the position variance given the context "
            f"(in-sample); rest = {result['rest']!r}. \"rest off / on\": planned MSA of the same "
            "mode and samples with the rest constraint off (rest = 'none') over on "
            "(rest = 'auto').\n\n"
            f"{markdown_table(header, body)}\n\n")
    if executed:
        text += (f"Executed: the first {result['executed_per_mode']} plans of every mode on the "
                 f"{result['execution']['label']}.\n\n")
    text += ("The writhe's own effect (control / writhe mode; ± one standard error; "
             "the equal-variance control removes as much positional variance as the writhe mode, "
             "from every direction):\n\n"
             f"{markdown_table(eff_header, eff_body)}\n")
    return text


def plot_histograms(planned: dict[str, dict], path: Path, title: str) -> Path:
    """Histogram of the planned MSA per mode (log-spaced bins), no-writhe modes dashed."""
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    allv = np.concatenate([p["msa"] for p in planned.values()])
    lo, hi = np.percentile(allv, [0.5, 99.5])
    bins = np.geomspace(max(lo, 1e-12), max(hi, lo * 1.01, 1e-11), 40)
    for label, p in planned.items():
        writhe = p["mode"] in ("writhe", "writhe-mean", "tempered")
        ax.hist(p["msa"], bins=bins, histtype="step", lw=1.5, ls="-" if writhe else "--",
                label=label)
    ax.set(xscale="log", xlabel="planned MSA (m²/s⁴), log scale", ylabel="samples (count per bin)",
           title=title)
    ax.legend(fontsize=7, ncol=2, title="mode (dashed: no writhe)", title_fontsize=7)
    fig.tight_layout()
    return save_png(fig, path)


def fit_table_model(scenario, seed: int, rest: str) -> tuple[WritheProMP, object]:
    """The scenario's model with ``rest``, fitted to the demos of ``default_rng([seed, 0])``."""
    demos = scenario.demos(None, np.random.default_rng([seed, 0]))
    params = {**scenario.model_defaults, "rest": rest, "random_state": seed}
    model = WritheProMP(**params).fit(list(demos.positions), demos.contexts,
                                      times=list(demos.times))
    return model, demos


def msa_table(name: str, samples: int = 1000, execute_k: int = 0, seed: int = 0,
              betas: Sequence[float] = DEFAULT_BETAS, out: Path | None = None,
              jobs: int = 1, backend: str = "joblib", rest: str = "auto",
              progress: bool = True, executor: ExecutorSettings | None = None) -> dict:
    """Build the MSA tables of one scenario; write its files if ``out`` is given.

    ``executor``: the settings the executed plans run with (plant, mismatch, ...; default
    :class:`~executor.settings.ExecutorSettings`'s), ``seed`` and no plots in place.

    Raises
    ------
    ScenarioInputError
        If more plans per mode are to be executed than are sampled, or on an unknown ``rest``.
    """
    if execute_k > samples:
        raise ScenarioInputError(f"cannot execute {execute_k} plans per mode out of {samples} "
                                 "samples; give execute_k <= samples")
    if rest not in REST_CHOICES:
        raise ScenarioInputError(f"unknown rest {rest!r}; choose one of {', '.join(REST_CHOICES)}")
    scenario = get_scenario(name)
    model, demos = fit_table_model(scenario, seed, rest)
    contexts = sample_contexts(scenario, samples, np.random.default_rng([seed, 1]))
    specs = mode_specs(betas, model.writhe_explained_)
    planned = planned_table(model, contexts, samples, specs, seed)
    by_rest = {rest: planned}
    for other in ("none", "auto"):
        if other not in by_rest:
            by_rest[other] = planned_table(fit_table_model(scenario, seed, other)[0], contexts,
                                           samples, specs, seed)
    settings = dataclasses.replace(executor or ExecutorSettings(), seed=seed, plots=False)
    provenance = execution_provenance(settings)  # the code that runs, before it runs
    executed = None
    if execute_k > 0:
        executed = executed_table(planned, execute_k, seed, jobs, backend, settings, progress)
    rows = summarize(planned, executed, by_rest)
    by_label = {r["mode"]: r for r in rows}
    effects = effect_rows(
        specs, {lab: p["msa"] for lab, p in planned.items()},
        {lab: by_label[lab]["diversity_m"] for lab in planned},
        None if executed is None else {lab: executed_msa(runs) for lab, runs in executed.items()})
    result = {"scenario": name, "samples": samples, "executed_per_mode": execute_k,
              "seed": seed, "rest": rest, "demos": demos.source, "n_demos": demos.n_demos,
              "has_context": contexts is not None,
              "n_segments": int(len(model.segments_)), "writhe_dim": int(model.writhe_dim_),
              "writhe_explained": float(model.writhe_explained_),
              "modes": [dataclasses.asdict(s) for s in specs],
              "paper": PAPER, "rows": rows, "effects": effects}
    if executed is not None:
        result["execution"] = provenance
    if out is not None:
        write_json(out / "msa_table.json", result)
        (out / "msa_table.md").write_text(to_markdown(result))
        plot_histograms(planned, out / "msa_hist.png", f"{name}: planned MSA per mode")
    return result


__all__ = ["DEFAULT_BETAS", "PAPER", "REST_CHOICES", "msa_table", "to_markdown"]
