"""The tables and the figure of the writhe targeting (:mod:`scenarios.experiments.targeting`):
conditioned samples, perturb, their cost and, if measured, the calibrated conditioning side by
side with the raw one and the spread over demo sets."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from scenarios.experiments.outputs import markdown_table
from scenarios.figures.canvas import save_png

__all__ = ["plot_targeting", "to_markdown"]


def _levels_text(levels: np.ndarray, values: np.ndarray, which: Sequence[float]) -> str:
    picks = []
    for c in which:
        sel = np.isclose(np.abs(levels), c)
        if sel.any():
            picks.append(f"{np.mean(values[sel]):.3g}")
    return " / ".join(picks)


def _accuracy(st: dict) -> list[str]:
    return [f"{st['slope_inside']:.2f}, {st['r2_inside']:.2f}",
            f"{min(st['direction_slopes']):.2f}–{max(st['direction_slopes']):.2f}; "
            f"{min(st['direction_r2']):.2f}", f"{st['bias_at_0']:.2f}",
            f"{st['slope_all']:.2f}, {st['r2_all']:.2f}", f"{st['realized_at_2']:.2f}"]


def _range(pair: Sequence[float]) -> str:
    return f"{pair[0]:.2f}–{pair[1]:.2f}"


def to_markdown(result: dict) -> str:
    """The conditioned, perturb and cost tables, and the spread over seeds."""
    acc_head = ["slope, R² within ±1σ", "per direction: slopes; min R²", "bias at 0 (σ)",
                "slope, R² to ±2σ", "realized at ±2σ"]
    head = ["case", "d_w", "explained", *acc_head, "one sample: R², scatter (σ)", "targetable"]
    phead = ["case", *acc_head, "R² per context", "path shift per σ (mm)"]
    chead = ["case", "conditioned: MSA at 0 / ±1 / ±2σ (× baseline)",
             "diversity at 0 / ±2σ (× baseline)", "perturb: MSA at ±1 / ±2σ (× unperturbed)"]
    body, pbody, cbody = [], [], []
    for r in result["cases"]:
        lv = np.asarray(r["levels"], float)
        c, p = r["conditioned"], r["perturb"]
        cs, ps = c["stats"], p["stats"]
        body.append([r["case"], r["writhe_dim"], f"{r['writhe_explained']:.2f}", *_accuracy(cs),
                     f"{cs['sample_r2_inside']:.2f}, {cs['sample_scatter_inside']:.2f}",
                     "yes" if r["targetable"] else "no"])
        pbody.append([r["case"], *_accuracy(ps), f"{ps['sample_r2_inside']:.2f}",
                      f"{p['shift_per_sigma_mm']:.3g}"])
        cbody.append([r["case"], _levels_text(lv, np.asarray(c["msa_over_baseline"]), (0, 1, 2)),
                      _levels_text(lv, np.asarray(c["diversity_over_baseline"]), (0, 2)),
                      _levels_text(lv, np.asarray(p["msa_over_unperturbed"]), (1, 2))])
    n_dir, crit = result["directions"], result["criterion"]
    text = (f"Conditioned samples (seed {result['seed']}; {result['samples']} random contexts "
            f"per level, the {n_dir} leading writhe directions; σ: standard deviation of "
            "p(w | s) along a direction; slopes and R² of the level means; bias at 0: how far "
            "asking for E[w | s] lands from it; targetable: slope in "
            f"[{crit['slope'][0]}, {crit['slope'][1]}] and R² ≥ {crit['r2']} within ±1σ):\n\n"
            f"{markdown_table(head, body)}\n\n"
            f"Perturb (E[ω | one writhe direction, s], {result['perturb_contexts']} contexts):"
            f"\n\n{markdown_table(phead, pbody)}\n\n"
            "What targeting costs (MSA and diversity of the trajectories at each asked level, "
            f"against the baseline's on the same contexts):\n\n{markdown_table(chead, cbody)}\n")
    if result.get("calibrate"):
        text += _calibrated_markdown(result)
    if len(result["seeds"]) > 1:
        shead = ["case", "conditioned: slope", "R²", "per-direction slopes",
                 "min per-direction R²", "max bias at 0 (σ)", "perturb: slope", "R²",
                 "targetable"]
        sbody = [[r["case"], _range(r["conditioned"]["slope"]), _range(r["conditioned"]["r2"]),
                  _range(r["conditioned"]["direction_slopes"]),
                  f"{r['conditioned']['direction_r2_min']:.2f}",
                  f"{r['conditioned']['bias_at_0_max']:.2f}", _range(r["perturb"]["slope"]),
                  _range(r["perturb"]["r2"]), f"{r['targetable']}/{len(r['seeds'])}"]
                 + ([_range(r["conditioned_calibrated"]["slope"]),
                     _range(r["conditioned_calibrated"]["r2"]),
                     _range(r["conditioned_calibrated"]["direction_slopes"]),
                     _range(r["perturb_calibrated"]["slope"]),
                     _range(r["perturb_calibrated"]["r2"]),
                     f"{r['targetable_calibrated']}/{len(r['seeds'])}"]
                    if "targetable_calibrated" in r else [])
                 for r in result["over_seeds"]]
        if result.get("calibrate"):
            shead += ["calibrated: slope", "R²", "per-direction slopes", "perturb: slope", "R²",
                      "targetable"]
        seeds = result["seeds"]
        text += (f"\nOver {len(seeds)} demo sets (seeds {seeds[0]}–{seeds[-1]}; within ±1σ, "
                 f"ranges min–max):\n\n{markdown_table(shead, sbody)}\n")
    return text


def _calibrated_markdown(result: dict) -> str:
    head = ["case", "slope, R² within ±1σ: raw → calibrated", "per direction: slopes",
            "bias at 0 (σ)", "realized at ±2σ", "perturb: slope, R²",
            "converged (residual median, 90 %)", "MSA at 0 / ±1 / ±2σ (× baseline)",
            "diversity at 0 / ±2σ (× baseline)", "targetable"]
    body = []
    tol = result["cases"][0]["conditioned_calibrated"]["calibration"].get("tol", 0.01)
    for r in result["cases"]:
        lv = np.asarray(r["levels"], float)
        raw, c = r["conditioned"]["stats"], r["conditioned_calibrated"]
        cs, ps = c["stats"], r["perturb_calibrated"]["stats"]
        cal = c["calibration"]
        body.append([r["case"], f"{raw['slope_inside']:.2f}, {raw['r2_inside']:.2f} → "
                     f"{cs['slope_inside']:.2f}, {cs['r2_inside']:.2f}",
                     f"{min(cs['direction_slopes']):.2f}–{max(cs['direction_slopes']):.2f}",
                     f"{cs['bias_at_0']:.2f}", f"{cs['realized_at_2']:.2f}",
                     f"{ps['slope_inside']:.2f}, {ps['r2_inside']:.2f}",
                     f"{cal['converged']:.2f} ({cal['residual_median']:.3f}, "
                     f"{cal['residual_p90']:.2f})",
                     _levels_text(lv, np.asarray(c["msa_over_baseline"]), (0, 1, 2)),
                     _levels_text(lv, np.asarray(c["diversity_over_baseline"]), (0, 2)),
                     f"{'yes' if r['targetable'] else 'no'} → "
                     f"{'yes' if r['targetable_calibrated'] else 'no'}"])
    return ("\nCalibrated conditioning (`calibrate=True`: condition on the value whose "
            "conditional mean trajectory has the asked writhe, found by Newton steps; the same "
            "contexts and draws; converged: share of the rows asked for whose conditional mean "
            f"reaches the asked writhe within {tol:g} of the demonstrations' writhe SD in "
            "every component; residual: that largest component error, in the same units):\n\n"
            f"{markdown_table(head, body)}\n")


def plot_targeting(results: Sequence[dict], path: Path) -> Path:
    """Achieved against asked writhe offset per case: conditioned (top), perturb (below), and
    both calibrated if measured."""
    n = len(results)
    panels = [("conditioned", "conditioned samples"), ("perturb", "perturb")]
    if "conditioned_calibrated" in results[0]:
        panels += [("conditioned_calibrated", "calibrated samples"),
                   ("perturb_calibrated", "calibrated perturb")]
    fig = Figure(figsize=(3.2 * n, 3.2 * len(panels)))
    axes = fig.subplots(len(panels), n, squeeze=False, sharex=True)
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
    for col, r in enumerate(results):
        lv = np.asarray(r["levels"], float)
        for row, (key, what) in enumerate(panels):
            ax = axes[row, col]
            a = np.asarray(r[key]["achieved"], float)
            ax.axvspan(-1, 1, color="0.92", zorder=0, label="demos' spread (±1σ)")
            ax.plot(lv, lv, color="0.3", ls="--", lw=1, label="achieved = asked")
            for j in range(a.shape[0]):
                m, s = a[j].mean(axis=-1), a[j].std(axis=-1)
                ax.errorbar(lv + 0.06 * (j - 1), m, yerr=s, fmt="o-", ms=3.5, lw=1.2,
                            capsize=2, color=colors[j % len(colors)],
                            label=f"direction {j + 1} (mean ± SD)")
            st = r[key]["stats"]
            ax.set_title(f"{r['case']}: {what}\nslope {st['slope_inside']:.2f}, "
                         f"R² {st['r2_inside']:.2f} within ±1σ", fontsize=8)
            if row == len(panels) - 1:
                ax.set_xlabel("asked writhe offset (σ of p(w | s))", fontsize=8)
            if col == 0:
                ax.set_ylabel("achieved writhe offset (σ of p(w | s))", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, loc="upper left")  # every panel says what its marks are
    fig.suptitle("Writhe targeting: the writhe of the trajectories against the writhe asked "
                 "for", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)
