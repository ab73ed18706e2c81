"""The MSA table of Sect. 4, for every sampling mode, planned and executed.

``python -m scenarios msa-table --scenario NAME --samples 1000 [--execute K] [--json]``

For ``--samples`` random situations (a context drawn per sample from the scenario's valid
range; none for context-free scenarios) one trajectory is sampled in every mode: ``baseline``
(omega ~ p(omega|s)), ``writhe`` (w ~ p(w|s), then omega ~ p(omega|w, s)), ``writhe-mean``
(w = mu_{w|s}) and ``tempered`` at a few beta. Same contexts for every mode (common random
numbers). Reported per mode: the planned MSA (mean over time of ||y''||^2, m^2/s^4) mean and std,
and the sample diversity (mean pairwise RMS distance, m) beside it, so a smoothness gain can be
weighed against lost variety. With ``--execute K``, K plans per mode are executed on the
simulated Panda and their executed MSA and tracking error are reported too.

The paper's figures: MSA without writhe 20.22 +- 8.03, with writhe 9.78 +- 3.81 (1000 samples,
ratio 2.07; their units and time scale are unknown, so only the ratio compares). As
docs/design.md, Sampling modes shows, the ``writhe`` mode is the baseline distribution in disguise
(its ratio is 1 up to sampling error); a drop can only come from ``writhe-mean`` or ``tempered``.

Outputs in ``--out`` (default ``runs/msa_table/NAME``): ``msa_table.json``, ``msa_table.md``,
``msa_hist.png``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from executor.settings import ExecutorSettings
from model import WritheProMP, diversity, mean_squared_acceleration
from scenarios.batch.runner import run_batch
from scenarios.errors import ScenarioInputError
from scenarios.experiments.outputs import markdown_table, write_json
from scenarios.figures.canvas import save_png
from scenarios.pipeline.fit import fit_scenario_model
from scenarios.pipeline.plans import plan_from_samples
from scenarios.tasks.registry import get_scenario

PAPER = {"baseline": (20.22, 8.03), "writhe": (9.78, 3.81), "ratio": 20.22 / 9.78}
DEFAULT_BETAS = (0.25, 0.5)
logger = logging.getLogger(__name__)


def mode_list(betas: Sequence[float]) -> list[tuple[str, str, float]]:
    """(label, mode, beta) of every mode the table reports."""
    modes = [("baseline", "baseline", 1.0), ("writhe", "writhe", 1.0),
             ("writhe-mean", "writhe-mean", 0.0)]
    return modes + [(f"tempered({b:g})", "tempered", float(b)) for b in betas]


def sample_contexts(scenario, n: int, rng: np.random.Generator) -> np.ndarray | None:
    """``n`` random valid contexts ``(n, d_s)``, or None for a context-free scenario."""
    if scenario.context_bounds() is None:
        return None
    return np.stack([scenario.sample_context(rng) for _ in range(n)])


def planned_table(model: WritheProMP, contexts: np.ndarray | None, n: int,
                  betas: Sequence[float], seed: int) -> dict[str, dict]:
    """Planned MSA and diversity per mode, every mode on the same contexts.

    Returns ``{label: {"mode", "beta", "msa" (n,), "positions" (n, n_steps, d), "times"}}``.
    """
    out = {}
    for k, (label, mode, beta) in enumerate(mode_list(betas)):
        rng = np.random.default_rng([seed, k])
        res = model.sample(n, contexts, mode=mode, beta=beta, rng=rng)
        out[label] = {"mode": mode, "beta": beta, "times": res.times,
                      "positions": res.positions,
                      "msa": np.asarray(mean_squared_acceleration(res.accelerations))}
    return out


def executed_table(planned: dict[str, dict], k: int, jobs: int, backend: str,
                   settings: ExecutorSettings) -> dict[str, list[dict]]:
    """Execute the first ``k`` plans of every mode; their summaries by mode label."""
    labels = list(planned)
    plans = [plan_from_samples(planned[lab]["times"], _as_3d(planned[lab]["positions"][i]))
             for lab in labels for i in range(k)]
    summaries = run_batch(plans, settings, jobs=jobs, backend=backend, progress=True)
    return {lab: summaries[j * k:(j + 1) * k] for j, lab in enumerate(labels)}


def _as_3d(positions: np.ndarray) -> np.ndarray:
    if positions.shape[-1] == 3:
        return positions
    raise ValueError("the executor needs 3-D TCP positions")


def summarize(planned: dict[str, dict], executed: dict[str, list[dict]] | None) -> list[dict]:
    """One row per mode: planned MSA mean/std, ratio to baseline, diversity, executed figures."""
    base = float(np.mean(planned["baseline"]["msa"]))
    rows = []
    for label, p in planned.items():
        msa = p["msa"]
        row = {"mode": label, "beta": p["beta"], "n": int(msa.size),
               "planned_msa_mean": float(msa.mean()), "planned_msa_std": float(msa.std()),
               "baseline_over_mode": base / float(msa.mean()),
               "diversity_m": float(diversity(p["positions"]))}
        if executed is not None:
            runs = executed[label]
            ok = [s for s in runs if s["status"] == "ok"]
            exe = np.array([s["executed_msa"] for s in ok], dtype=float)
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


def to_markdown(name: str, rows: list[dict], executed: bool) -> str:
    """The table as Markdown, the paper's figures beside it."""
    header = ["mode", "planned MSA (m²/s⁴)", "baseline / mode", "diversity (m)"]
    if executed:
        header += ["executed MSA (m²/s⁴)", "executed / planned", "tracking RMS (mm)",
                   "max time scaling", "ok runs"]
    body = []
    for r in rows:
        line = [r["mode"], f"{r['planned_msa_mean']:.4g} ± {r['planned_msa_std']:.3g}",
                r["baseline_over_mode"], r["diversity_m"]]
        if executed:
            faults = f" ({', '.join(r['faults'])})" if r["faults"] else ""
            line += [f"{r['executed_msa_mean']:.4g} ± {r['executed_msa_std']:.3g}",
                     r["executed_over_planned"], r["tracking_rms_mm_mean"],
                     r["time_scaling_max"], f"{r['executed_ok']}/{r['executed_n']}{faults}"]
        body.append(line)
    paper = (f"Paper (Sect. 4): without writhe {PAPER['baseline'][0]} ± {PAPER['baseline'][1]}, "
             f"with writhe {PAPER['writhe'][0]} ± {PAPER['writhe'][1]} "
             f"(ratio {PAPER['ratio']:.2f}; only the ratio compares).")
    return f"### {name}\n\n{markdown_table(header, body)}\n\n{paper}\n"


def plot_histograms(planned: dict[str, dict], path: Path, title: str) -> Path:
    """Histogram of the planned MSA per mode (log-spaced bins)."""
    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    allv = np.concatenate([p["msa"] for p in planned.values()])
    lo, hi = np.percentile(allv, [0.5, 99.5])
    bins = np.geomspace(max(lo, 1e-12), max(hi, lo * 1.01, 1e-11), 40)
    for label, p in planned.items():
        ax.hist(p["msa"], bins=bins, histtype="step", lw=1.5, label=label)
    ax.set(xscale="log", xlabel="planned MSA (m²/s⁴), log scale", ylabel="samples (count)",
           title=title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_png(fig, path)


def msa_table(name: str, samples: int = 1000, execute_k: int = 0, seed: int = 0,
              betas: Sequence[float] = DEFAULT_BETAS, out: Path | None = None,
              jobs: int = 1, backend: str = "joblib") -> dict:
    """Build the MSA table of one scenario; write its files if ``out`` is given.

    Raises
    ------
    ScenarioInputError
        If more plans per mode are to be executed than are sampled.
    """
    if execute_k > samples:
        raise ScenarioInputError(f"cannot execute {execute_k} plans per mode out of {samples} "
                                 "samples; give execute_k <= samples")
    scenario = get_scenario(name)
    rng = np.random.default_rng(seed)
    model, demos = fit_scenario_model(scenario, rng)
    contexts = sample_contexts(scenario, samples, rng)
    planned = planned_table(model, contexts, samples, betas, seed)
    executed = None
    if execute_k > 0:
        executed = executed_table(planned, execute_k, jobs, backend,
                                  ExecutorSettings(seed=seed, plots=False))
    rows = summarize(planned, executed)
    result = {"scenario": name, "samples": samples, "executed_per_mode": execute_k,
              "seed": seed, "demos": demos.source, "n_demos": demos.n_demos,
              "n_segments": int(len(model.segments_)), "writhe_dim": int(model.writhe_.shape[1]),
              "paper": PAPER, "rows": rows}
    if out is not None:
        write_json(out / "msa_table.json", result)
        (out / "msa_table.md").write_text(to_markdown(name, rows, execute_k > 0))
        plot_histograms(planned, out / "msa_hist.png", f"{name}: planned MSA per mode")
    return result
