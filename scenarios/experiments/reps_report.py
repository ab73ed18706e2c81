"""The REPS experiment's table and learning-curve figure (Fig. 16), from its result dict."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from scenarios.experiments.outputs import markdown_table
from scenarios.figures.canvas import save_png

#: Search spaces drawn in the right panel (the rest are weight-space learners).
_SPACES = ("writhe-space", "context-space", "pca-space")


def summary_rows(result: dict) -> list[dict]:
    """One row per mode: first and last batch's mean reward over runs, the last against the
    baseline's, improved runs, the largest KL of an update, faulted rollouts."""
    curves = {lab: np.asarray(c["runs"], float) for lab, c in result["curves"].items()}
    base = curves.get("baseline")
    rows = []
    for lab, c in curves.items():
        last = c[:, -1]
        row = {"mode": lab, "search_dim": result["search_dims"][lab], "runs": len(c),
               "first_mean": float(c[:, 0].mean()), "last_mean": float(last.mean()),
               "last_std": float(last.std()),
               "improved_in_runs": int(np.sum(c[:, -1] > c[:, 0])),
               "kl_max": result["kl_max"][lab],
               "faulted_rollouts": int(result["faulted_rollouts"][lab])}
        if base is not None and len(last) > 1 and len(base) > 1:
            # Welch: independent runs (each mode draws from its own streams).
            row["last_minus_baseline"] = float(last.mean() - base[:, -1].mean())
            row["last_minus_baseline_se"] = float(np.sqrt(
                np.var(last, ddof=1) / len(last) + np.var(base[:, -1], ddof=1) / len(base)))
        rows.append(row)
    return rows


def to_markdown(result: dict) -> str:
    """The table of :func:`summary_rows` with what was run."""
    executed = result["executed"]
    header = ["mode", "searched dims", "mean reward, first batch",
              "mean reward, last batch (± SD over runs)", "last − baseline's last (± SE)",
              "improved runs", "largest KL (nats)"]
    header += ["faulted rollouts"] if executed else []
    body = []
    for r in result["rows"]:
        diff = (f"{r['last_minus_baseline']:+.4f} ± {r['last_minus_baseline_se']:.4f}"
                if "last_minus_baseline" in r and r["mode"] != "baseline" else "")
        line = [r["mode"], r["search_dim"], f"{r['first_mean']:.4f}",
                f"{r['last_mean']:.4f} ± {r['last_std']:.4f}", diff,
                f"{r['improved_in_runs']}/{r['runs']}", f"{r['kl_max']:.3g}"]
        rollouts = r["runs"] * (result["updates"] + 1) * result["samples_per_update"]
        line += [f"{r['faulted_rollouts']}/{rollouts}"] if executed else []
        body.append(line)
    what = "executed" if executed else "planned"
    runs = sorted({r["runs"] for r in result["rows"]})
    # Merged runs (reps --merge) may hold learners of different numbers of repetitions.
    repetitions = f"{runs[0]}" if len(runs) == 1 else f"{runs[0]}–{runs[-1]}"
    text = (f"#### REPS, {result['scenario']} ({result['updates']} updates × "
            f"{result['samples_per_update']} samples, {repetitions} repetitions, "
            f"{what}; ε = {result['epsilon']:g}, β = {result['beta']:g}, writhe-space "
            f"mapping: {result['mapping']})\n\n{markdown_table(header, body)}\n\n"
            f"Goal G = {np.round(np.asarray(result['goal_m'], float), 3).tolist()} m; MSA "
            f"weight λ = {result['msa_weight']:.4g}"
            f"{' (calibrated)' if result['msa_weight_calibrated'] else ''}.\n")
    if executed:
        text += f"\nExecuted on the {result['execution']['label']}.\n"
    return text


#: One colour per learner in every figure, whichever learners a run has (the default run's order).
_COLOURS = {"baseline": "C0", "mean": "C1", "writhe": "C3", "writhe-mean": "C4",
            "writhe-space": "C7", "context-space": "C8", "pca-space": "C9"}
_FREE_COLOURS = ("C2", "C5", "C6", "tab:olive", "tab:brown", "k")


def learner_colours(labels: list[str]) -> dict[str, str]:
    """A colour per learner label: fixed for the named learners, so the same learner looks the
    same in the sample- and mean-mapping figures; the β-labelled ones (``shrunk(0.5)``,
    ``tempered(0.5)``) take the free colours in order of appearance."""
    free = iter(_FREE_COLOURS * (1 + len(labels) // len(_FREE_COLOURS)))
    return {lab: _COLOURS[lab] if lab in _COLOURS else next(free) for lab in labels}


def plot_curves(result: dict, path: Path) -> Path:
    """Mean reward per update over runs, with a band of two standard deviations (Fig. 16).

    Left: the weight-space learners (the paper's setup); right: the search spaces, with the
    baseline repeated for reference.
    """
    curves = {lab: np.asarray(c["runs"], float) for lab, c in result["curves"].items()}
    left = [lab for lab in curves if lab not in _SPACES]
    right = (["baseline"] if "baseline" in curves else []) + [lab for lab in curves
                                                              if lab in _SPACES]
    has_spaces = any(lab in _SPACES for lab in curves)
    panels = []
    if not has_spaces or set(left) - {"baseline"}:
        panels.append((left, "weight space (model without context)"))
    if has_spaces:
        # Two lines: one panel alone is too narrow for the title on one.
        panels.append((right, "writhe space and its no-writhe controls\n"
                              f"(weights: {result['mapping']} of p(ω | z, s))"))
    fig = Figure(figsize=(6.2 * len(panels), 4.4))
    axes = fig.subplots(1, len(panels), squeeze=False, sharey=True)[0]
    cmap = learner_colours(list(curves))
    counts = sorted({len(c) for c in curves.values()})
    n_runs = f"{counts[0]}–{counts[-1]}" if len(counts) > 1 else f"{counts[0]}"
    for ax, (labels, title) in zip(axes, panels, strict=True):
        for lab in labels:
            c = curves[lab]
            x = np.arange(c.shape[1])
            m, s = c.mean(axis=0), c.std(axis=0)
            ax.plot(x, m, lw=2, color=cmap[lab], ls="--" if lab == "baseline" else "-",
                    label=lab)
            ax.fill_between(x, m - 2 * s, m + 2 * s, color=cmap[lab], alpha=0.12, lw=0)
        handles, names = ax.get_legend_handles_labels()
        handles.append(Patch(color="0.6", alpha=0.3))
        names.append(f"band: mean ± 2 SD over {n_runs} runs")
        ax.legend(handles, names, fontsize=7, loc="lower right")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(f"policy update ({result['samples_per_update']} rollouts each)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean reward of a batch, Eq. (23) (m)")
    what = "executed on the simulated Panda" if result["executed"] else "planned"
    fig.suptitle(f"{result['scenario']}: REPS on a new goal ({what})", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)
