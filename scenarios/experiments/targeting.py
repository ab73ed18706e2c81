"""Writhe targeting: ask the model for a writhe and measure the writhe of what comes out.

``python -m scenarios targeting --scenario all [--samples 200] [--directions 3]``

This is what only a writhe model can do: a no-writhe ProMP has no handle on how the motion curls
around its segments. For each case (a scenario, or shaking with its centre as context), the
model is fitted to its demonstrations; for ``samples`` random valid contexts s_i (none for a
context-free task) and each of the ``directions`` leading writhe directions j, the writhe is set
to w = E[w | s_i] + c sigma_j e_j for the levels c of ``levels`` (sigma_j: the standard deviation
of p(w | s) along j; |c| <= 1 is inside the demonstrations' spread, |c| = 2 beyond it), and

- ``conditioned``: one trajectory per context is drawn from p(omega | w, s_i)
  (:meth:`model.WritheProMP.sample`, mode ``conditioned``);
- ``perturb``: the trajectory E[omega | e_j . w = E[w_j | s_i] + c sigma_j, s_i]
  (:meth:`model.WritheProMP.perturb`, the rest of the writhe following its correlation) for the
  first ``perturb_contexts`` contexts.

The writhe of each trajectory is recomputed from its positions (decontextualized with its own
context, :meth:`model.WritheProMP.writhe_vectors`), and the achieved offset
(w_j - E[w_j | s_i]) / sigma_j is regressed on the asked one. Reported (:func:`fit_line`):
slope and R^2 of the level means within +-1 sigma and over all levels, the fraction of the
asked offset realized at +-2 sigma, the R^2 and scatter of single samples, the MSA and diversity
at each level against the baseline's on the same contexts, and for ``perturb`` the RMS shift of
the path per sigma.

Outputs in ``out``: ``targeting.json``, ``targeting.md``, ``targeting.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from model import WritheProMP, diversity, mean_squared_acceleration
from scenarios.errors import ScenarioInputError
from scenarios.experiments.outputs import markdown_table, write_json
from scenarios.figures.canvas import save_png
from scenarios.tasks.registry import get_scenario

DEFAULT_LEVELS = (-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0)
#: The criterion the tests hold targetable cases to, within the demonstrations' spread.
SLOPE_RANGE, MIN_R2 = (0.7, 1.3), 0.8


@dataclass(frozen=True)
class Case:
    """A scenario with settings: ``get_scenario(scenario, **settings)``."""

    label: str
    scenario: str
    settings: dict = field(default_factory=dict)
    note: str = ""


CASES = {c.label: c for c in (
    Case("feeding", "feeding"),
    Case("table-touch", "table-touch"),
    Case("shaking", "shaking", note="the centre of the shaking varies by +-2 cm, unexplained"),
    Case("shaking-centre", "shaking", {"centre_as_context": True},
         note="shaking with its centre as the context"),
    Case("handwriting", "handwriting"),
)}


def fit_line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of y on x (with intercept) and its R^2 (1 - SS_res / SS_tot)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    slope, icpt = np.polyfit(x, y, 1)
    resid = y - slope * x - icpt
    tot = float(np.sum((y - y.mean()) ** 2))
    return float(slope), (1.0 - float(resid @ resid) / tot) if tot > 0 else float("nan")


def targeting_stats(levels: np.ndarray, achieved: np.ndarray) -> dict:
    """Statistics of achieved against asked offsets (sigma units).

    Parameters
    ----------
    levels : ndarray, shape (n_levels,)
        Asked offsets c.
    achieved : ndarray, shape (n_directions, n_levels, n)
        Achieved offsets of n trajectories per direction and level.

    Returns
    -------
    dict
        ``slope_inside``, ``r2_inside`` (level means, |c| <= 1), ``slope_all``, ``r2_all``
        (every level), ``realized_at_2`` (mean of achieved / c over |c| = 2, nan without such
        levels), ``sample_r2_inside`` and ``sample_scatter_inside`` (single trajectories,
        |c| <= 1: R^2 and the SD of achieved minus its level mean), per direction within
        +-1 sigma ``direction_slopes`` and ``direction_r2`` (lists), and ``bias_at_0``: the
        mean over directions of |mean achieved| at c = 0 (what asking for E[w | s] misses,
        nan without that level).
    """
    levels = np.asarray(levels, float)
    a = np.asarray(achieved, float)
    means = a.mean(axis=-1)  # (n_dir, n_levels)
    inside = np.abs(levels) <= 1.0 + 1e-9
    x_mean = np.broadcast_to(levels, means.shape)
    out = {}
    for key, sel in (("inside", inside), ("all", np.ones_like(inside))):
        out[f"slope_{key}"], out[f"r2_{key}"] = fit_line(x_mean[:, sel].ravel(),
                                                         means[:, sel].ravel())
    far = np.isclose(np.abs(levels), 2.0)
    out["realized_at_2"] = (float(np.mean(means[:, far] / levels[far])) if far.any()
                            else float("nan"))
    x_all = np.broadcast_to(levels[None, :, None], a.shape)
    _, out["sample_r2_inside"] = fit_line(x_all[:, inside].ravel(), a[:, inside].ravel())
    out["sample_scatter_inside"] = float(np.std(a[:, inside] - means[:, inside, None]))
    per = [fit_line(levels[inside], m[inside]) for m in means]
    out["direction_slopes"] = [p[0] for p in per]
    out["direction_r2"] = [p[1] for p in per]
    zero = np.isclose(levels, 0.0)
    out["bias_at_0"] = float(np.mean(np.abs(means[:, zero]))) if zero.any() else float("nan")
    return out


def _offsets(model: WritheProMP, positions, contexts, mu: np.ndarray, j: int,
             sd: np.ndarray) -> np.ndarray:
    return (model.writhe_vectors(positions, contexts)[..., j] - mu[..., j]) / sd[j]


def conditioned_targeting(model: WritheProMP, contexts: np.ndarray | None, n: int,
                          levels: Sequence[float], directions: int,
                          rng: np.random.Generator) -> dict:
    """Achieved offsets, MSA and diversity of conditioned samples (module docstring)."""
    base = model.sample(n, contexts, mode="baseline", rng=rng)
    mu = model.sample(n, contexts, mode="writhe-mean", rng=rng).writhe  # E[w | s_i] per row
    sd = np.sqrt(np.diag(model.writhe_distribution(None if contexts is None
                                                   else contexts[0]).cov))
    base_msa = float(np.mean(mean_squared_acceleration(base.accelerations)))
    base_div = diversity(base.positions)
    n_dir = min(directions, model.writhe_dim_)
    achieved = np.empty((n_dir, len(levels), n))
    msa = np.empty((n_dir, len(levels)))
    div = np.empty((n_dir, len(levels)))
    for j in range(n_dir):
        for k, c in enumerate(levels):
            target = mu.copy()
            target[:, j] += c * sd[j]
            res = model.sample(n, contexts, mode="conditioned", writhe=target, rng=rng)
            achieved[j, k] = _offsets(model, res.positions, contexts, mu, j, sd)
            msa[j, k] = np.mean(mean_squared_acceleration(res.accelerations)) / base_msa
            div[j, k] = diversity(res.positions) / base_div
    return {"achieved": achieved, "msa_over_baseline": msa.mean(axis=0),
            "diversity_over_baseline": div.mean(axis=0), "writhe_sd": sd[:n_dir],
            "baseline_msa": base_msa, "baseline_diversity_m": base_div}


def perturb_targeting(model: WritheProMP, contexts: np.ndarray | None, m: int,
                      levels: Sequence[float], directions: int) -> dict:
    """Achieved offsets, MSA and path shift of :meth:`~model.WritheProMP.perturb`."""
    ctx_list = [None] if contexts is None else list(contexts[:m])
    sd = np.sqrt(np.diag(model.writhe_distribution(ctx_list[0]).cov))
    n_dir = min(directions, model.writhe_dim_)
    levels = np.asarray(levels, float)
    achieved = np.empty((n_dir, len(levels), len(ctx_list)))
    msa = np.empty((n_dir, len(levels), len(ctx_list)))
    shift = np.empty((n_dir, len(levels), len(ctx_list)))
    for i, s in enumerate(ctx_list):
        mu = model.writhe_distribution(s).mean
        for j in range(n_dir):
            res = model.perturb(j, np.r_[levels * sd[j], 0.0], s)
            w = model.writhe_vectors(res.positions, s)
            achieved[j, :, i] = (w[:-1, j] - mu[j]) / sd[j]
            acc = mean_squared_acceleration(res.accelerations)
            msa[j, :, i] = acc[:-1] / acc[-1]
            d = res.positions[:-1] - res.positions[-1]
            shift[j, :, i] = np.sqrt(np.mean(np.sum(d**2, axis=-1), axis=-1))
    one = np.isclose(np.abs(levels), 1.0)
    return {"achieved": achieved, "msa_over_unperturbed": msa.mean(axis=(0, 2)),
            "shift_per_sigma_mm": float(1e3 * shift[:, one].mean()) if one.any()
            else float("nan"), "writhe_sd": sd[:n_dir], "n_contexts": len(ctx_list)}


def targeting_case(case: Case, samples: int = 200, levels: Sequence[float] = DEFAULT_LEVELS,
                   directions: int = 3, perturb_contexts: int = 20, seed: int = 0) -> dict:
    """Both targetings of one case, with their statistics (module docstring)."""
    scenario = get_scenario(case.scenario, **case.settings)
    demos = scenario.demos(None, np.random.default_rng([seed, 0]))
    model = WritheProMP(**scenario.model_defaults, random_state=seed).fit(
        list(demos.positions), demos.contexts, times=list(demos.times))
    rng = np.random.default_rng([seed, 1])
    contexts = None
    if scenario.context_bounds() is not None:
        contexts = np.stack([scenario.sample_context(rng) for _ in range(samples)])
    levels = np.asarray(levels, float)
    cond = conditioned_targeting(model, contexts, samples, levels, directions,
                                 np.random.default_rng([seed, 2]))
    pert = perturb_targeting(model, contexts, perturb_contexts, levels, directions)
    cond["stats"] = targeting_stats(levels, cond["achieved"])
    pert["stats"] = targeting_stats(levels, pert["achieved"])
    return {"case": case.label, "scenario": case.scenario, "settings": case.settings,
            "note": case.note, "n_demos": demos.n_demos,
            "n_context": 0 if contexts is None else int(contexts.shape[1]),
            "n_segments": int(len(model.segments_)), "writhe_dim": int(model.writhe_dim_),
            "writhe_explained": float(model.writhe_explained_), "levels": levels,
            "targetable": targeting_inside_ok(cond["stats"]),
            "conditioned": cond, "perturb": pert}


def targeting_inside_ok(stats: dict) -> bool:
    """The criterion within the spread: slope in :data:`SLOPE_RANGE`, R^2 >= :data:`MIN_R2`."""
    return bool(SLOPE_RANGE[0] <= stats["slope_inside"] <= SLOPE_RANGE[1]
                and stats["r2_inside"] >= MIN_R2)


def targeting(cases: Sequence[str] = tuple(CASES), samples: int = 200,
              levels: Sequence[float] = DEFAULT_LEVELS, directions: int = 3,
              perturb_contexts: int = 20, seeds: Sequence[int] = (0,),
              out: Path | None = None) -> dict:
    """Writhe targeting of every case; writes ``out`` if given.

    The tables and figure are those of ``seeds[0]`` (its demo set, fit and draws); further seeds
    (other demo sets) go into the spread over seeds (:func:`seed_spread`).

    Raises
    ------
    ScenarioInputError
        On an unknown case or levels that do not span an interval around 0.
    """
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        raise ScenarioInputError(f"unknown targeting case(s) {unknown}; choose from "
                                 f"{', '.join(CASES)}")
    levels = np.asarray(levels, float)
    if np.sum(np.abs(levels) <= 1.0) < 2 or len(np.unique(levels)) != len(levels):
        raise ScenarioInputError("levels need at least two distinct values within +-1 sigma")
    seeds = [int(x) for x in seeds]
    if not seeds:
        raise ScenarioInputError("give at least one seed")
    runs = {sd: [targeting_case(CASES[c], samples, levels, directions, perturb_contexts, sd)
                 for c in cases] for sd in seeds}
    results = runs[seeds[0]]
    result = {"samples": samples, "directions": directions, "perturb_contexts": perturb_contexts,
              "seed": seeds[0], "seeds": seeds, "levels": levels,
              "criterion": {"slope": SLOPE_RANGE, "r2": MIN_R2}, "cases": results,
              "over_seeds": seed_spread(runs)}
    if out is not None:
        write_json(out / "targeting.json", result)
        (out / "targeting.md").write_text(to_markdown(result))
        plot_targeting(results, out / "targeting.png")
    return result


def seed_spread(runs: dict[int, list[dict]]) -> list[dict]:
    """Per case, over the seeds' demo sets: range of the pooled slope and R^2 within +-1 sigma
    (conditioned and perturb), the smallest per-direction R^2, the largest bias at 0 and how
    many were targetable."""
    out = []
    seeds = list(runs)
    for k, case in enumerate(runs[seeds[0]]):
        row = {"case": case["case"], "seeds": seeds}
        for key in ("conditioned", "perturb"):
            st = [runs[sd][k][key]["stats"] for sd in seeds]
            row[key] = {"slope": [min(x["slope_inside"] for x in st),
                                  max(x["slope_inside"] for x in st)],
                        "r2": [min(x["r2_inside"] for x in st), max(x["r2_inside"] for x in st)],
                        "direction_slopes": [min(min(x["direction_slopes"]) for x in st),
                                             max(max(x["direction_slopes"]) for x in st)],
                        "direction_r2_min": min(min(x["direction_r2"]) for x in st),
                        "bias_at_0_max": max(x["bias_at_0"] for x in st)}
        row["targetable"] = sum(runs[sd][k]["targetable"] for sd in seeds)
        out.append(row)
    return out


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
    n_dir = result["directions"]
    text = (f"Conditioned samples (seed {result['seed']}; {result['samples']} random contexts "
            f"per level, the {n_dir} leading writhe directions; σ: standard deviation of "
            "p(w | s) along a direction; slopes and R² of the level means; bias at 0: how far "
            "asking for E[w | s] lands from it; targetable: slope in "
            f"[{SLOPE_RANGE[0]}, {SLOPE_RANGE[1]}] and R² ≥ {MIN_R2} within ±1σ):\n\n"
            f"{markdown_table(head, body)}\n\n"
            f"Perturb (E[ω | one writhe direction, s], {result['perturb_contexts']} contexts):"
            f"\n\n{markdown_table(phead, pbody)}\n\n"
            "What targeting costs (MSA and diversity of the trajectories at each asked level, "
            f"against the baseline's on the same contexts):\n\n{markdown_table(chead, cbody)}\n")
    if len(result["seeds"]) > 1:
        shead = ["case", "conditioned: slope", "R²", "per-direction slopes",
                 "min per-direction R²", "max bias at 0 (σ)", "perturb: slope", "R²",
                 "targetable"]
        sbody = [[r["case"], _range(r["conditioned"]["slope"]), _range(r["conditioned"]["r2"]),
                  _range(r["conditioned"]["direction_slopes"]),
                  f"{r['conditioned']['direction_r2_min']:.2f}",
                  f"{r['conditioned']['bias_at_0_max']:.2f}", _range(r["perturb"]["slope"]),
                  _range(r["perturb"]["r2"]), f"{r['targetable']}/{len(r['seeds'])}"]
                 for r in result["over_seeds"]]
        seeds = result["seeds"]
        text += (f"\nOver {len(seeds)} demo sets (seeds {seeds[0]}–{seeds[-1]}; within ±1σ, "
                 f"ranges min–max):\n\n{markdown_table(shead, sbody)}\n")
    return text


def plot_targeting(results: Sequence[dict], path: Path) -> Path:
    """Achieved against asked writhe offset per case: conditioned (top), perturb (bottom)."""
    n = len(results)
    fig = Figure(figsize=(3.2 * n, 6.4))
    axes = fig.subplots(2, n, squeeze=False, sharex=True)
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
    for col, r in enumerate(results):
        lv = np.asarray(r["levels"], float)
        for row, (key, what) in enumerate((("conditioned", "conditioned samples"),
                                           ("perturb", "perturb"))):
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
            if row == 1:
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
