"""Writhe targeting: ask the model for a writhe and measure the writhe of what comes out.

``python -m scenarios targeting --scenario all [--samples 200] [--directions 3]``

This is what only a writhe model can do: a no-writhe ProMP has no handle on how the motion curls
around its segments. For each case (a scenario, or shaking without its context), the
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

With ``calibrate`` (``--calibrate``) both are measured again, on the same contexts and draws,
with calibrated conditioning (:mod:`model.writhe_calibration`): the model is asked for the value
whose conditional mean trajectory has the asked writhe.

Outputs in ``out``: ``targeting.json``, ``targeting.md``, ``targeting.png``
(:mod:`scenarios.experiments.targeting_report`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from model import WritheProMP, diversity, mean_squared_acceleration
from scenarios.errors import ScenarioInputError
from scenarios.experiments.outputs import write_json
from scenarios.experiments.targeting_report import plot_targeting, to_markdown
from scenarios.tasks.registry import get_scenario

__all__ = ["CASES", "DEFAULT_LEVELS", "MIN_R2", "SLOPE_RANGE", "Case", "fit_line",
           "plot_targeting", "targeting", "targeting_case", "targeting_stats", "to_markdown"]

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
    Case("shaking", "shaking", note="its centre as context, the default"),
    Case("shaking-no-context", "shaking", {"centre_as_context": False},
         note="no context: the centre varies by +-2 cm, unexplained; not targetable"),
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
                          rng: np.random.Generator, calibrate: bool = False) -> dict:
    """Achieved offsets, MSA and diversity of conditioned samples (module docstring).

    ``calibrate``: condition on the value whose conditional mean has the asked writhe
    (``sample(..., calibrate=True)``); then also the calibration's residuals (in the
    demonstrations' writhe SDs) and the share of rows that converged.
    """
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
    calibrations = []
    for j in range(n_dir):
        for k, c in enumerate(levels):
            target = mu.copy()
            target[:, j] += c * sd[j]
            res = model.sample(n, contexts, mode="conditioned", writhe=target, rng=rng,
                               calibrate=calibrate)
            if calibrate:
                calibrations.append(res.calibration)
            achieved[j, k] = _offsets(model, res.positions, contexts, mu, j, sd)
            msa[j, k] = np.mean(mean_squared_acceleration(res.accelerations)) / base_msa
            div[j, k] = diversity(res.positions) / base_div
    out = {"achieved": achieved, "msa_over_baseline": msa.mean(axis=0),
           "diversity_over_baseline": div.mean(axis=0), "writhe_sd": sd[:n_dir],
           "baseline_msa": base_msa, "baseline_diversity_m": base_div}
    if calibrate:
        out["calibration"] = _calibration_summary(calibrations)
    return out


def _calibration_summary(calibrations: list) -> dict:
    """Median and 90th percentile of the residuals (demos' writhe SDs), the uncalibrated
    median, the share converged."""
    r = np.concatenate([c.residual for c in calibrations])
    raw = np.concatenate([c.raw_residual for c in calibrations])
    return {"residual_median": float(np.median(r)), "residual_p90": float(np.quantile(r, 0.9)),
            "raw_residual_median": float(np.median(raw)),
            "converged": float(np.mean(np.concatenate([c.converged for c in calibrations]))),
            "tol": calibrations[0].tol}


def perturb_targeting(model: WritheProMP, contexts: np.ndarray | None, m: int,
                      levels: Sequence[float], directions: int, calibrate: bool = False) -> dict:
    """Achieved offsets, MSA and path shift of :meth:`~model.WritheProMP.perturb`
    (``calibrate``: ``perturb(..., calibrate=True)``)."""
    ctx_list = [None] if contexts is None else list(contexts[:m])
    sd = np.sqrt(np.diag(model.writhe_distribution(ctx_list[0]).cov))
    n_dir = min(directions, model.writhe_dim_)
    levels = np.asarray(levels, float)
    achieved = np.empty((n_dir, len(levels), len(ctx_list)))
    msa = np.empty((n_dir, len(levels), len(ctx_list)))
    shift = np.empty((n_dir, len(levels), len(ctx_list)))
    calibrations = []
    for i, s in enumerate(ctx_list):
        mu = model.writhe_distribution(s).mean
        for j in range(n_dir):
            res = model.perturb(j, np.r_[levels * sd[j], 0.0], s, calibrate=calibrate)
            if calibrate:
                calibrations.append(res.calibration)
            w = model.writhe_vectors(res.positions, s)
            achieved[j, :, i] = (w[:-1, j] - mu[j]) / sd[j]
            acc = mean_squared_acceleration(res.accelerations)
            msa[j, :, i] = acc[:-1] / acc[-1]
            d = res.positions[:-1] - res.positions[-1]
            shift[j, :, i] = np.sqrt(np.mean(np.sum(d**2, axis=-1), axis=-1))
    one = np.isclose(np.abs(levels), 1.0)
    out = {"achieved": achieved, "msa_over_unperturbed": msa.mean(axis=(0, 2)),
           "shift_per_sigma_mm": float(1e3 * shift[:, one].mean()) if one.any()
           else float("nan"), "writhe_sd": sd[:n_dir], "n_contexts": len(ctx_list)}
    if calibrate:
        out["calibration"] = _calibration_summary(calibrations)
    return out


def targeting_case(case: Case, samples: int = 200, levels: Sequence[float] = DEFAULT_LEVELS,
                   directions: int = 3, perturb_contexts: int = 20, seed: int = 0,
                   calibrate: bool = False) -> dict:
    """Both targetings of one case, with their statistics (module docstring).

    ``calibrate``: both are measured again with calibrated conditioning (keys
    ``conditioned_calibrated``, ``perturb_calibrated``, ``targetable_calibrated``), on the same
    contexts and draws.
    """
    scenario = get_scenario(case.scenario, **case.settings)
    demos = scenario.demos(None, np.random.default_rng([seed, 0]))
    model = WritheProMP(**scenario.model_defaults, random_state=seed).fit(
        list(demos.positions), demos.contexts, times=list(demos.times))
    rng = np.random.default_rng([seed, 1])
    contexts = None
    if scenario.context_bounds() is not None:
        contexts = np.stack([scenario.sample_context(rng) for _ in range(samples)])
    levels = np.asarray(levels, float)
    out = {"case": case.label, "scenario": case.scenario, "settings": case.settings,
           "note": case.note, "n_demos": demos.n_demos,
           "n_context": 0 if contexts is None else int(contexts.shape[1]),
           "n_segments": int(len(model.segments_)), "writhe_dim": int(model.writhe_dim_),
           "writhe_explained": float(model.writhe_explained_), "levels": levels}
    for suffix, cal in (("", False), ("_calibrated", True))[:1 + bool(calibrate)]:
        cond = conditioned_targeting(model, contexts, samples, levels, directions,
                                     np.random.default_rng([seed, 2]), cal)
        pert = perturb_targeting(model, contexts, perturb_contexts, levels, directions, cal)
        cond["stats"] = targeting_stats(levels, cond["achieved"])
        pert["stats"] = targeting_stats(levels, pert["achieved"])
        out |= {f"targetable{suffix}": targeting_inside_ok(cond["stats"]),
                f"conditioned{suffix}": cond, f"perturb{suffix}": pert}
    return out


def targeting_inside_ok(stats: dict) -> bool:
    """The criterion within the spread: slope in :data:`SLOPE_RANGE`, R^2 >= :data:`MIN_R2`."""
    return bool(SLOPE_RANGE[0] <= stats["slope_inside"] <= SLOPE_RANGE[1]
                and stats["r2_inside"] >= MIN_R2)


def targeting(cases: Sequence[str] = tuple(CASES), samples: int = 200,
              levels: Sequence[float] = DEFAULT_LEVELS, directions: int = 3,
              perturb_contexts: int = 20, seeds: Sequence[int] = (0,),
              out: Path | None = None, calibrate: bool = False, jobs: int = 1) -> dict:
    """Writhe targeting of every case; writes ``out`` if given.

    ``calibrate``: every case is measured raw and with calibrated conditioning
    (:func:`targeting_case`). ``jobs``: cases and seeds measured in that many processes.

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
    if isinstance(jobs, bool) or not isinstance(jobs, int) or (jobs < 1 and jobs != -1):
        raise ScenarioInputError(f"jobs must be an integer >= 1 or -1 (all CPUs), got {jobs!r}")
    jobs = (os.cpu_count() or 1) if jobs == -1 else jobs
    tasks = [(CASES[c], samples, levels, directions, perturb_contexts, sd, calibrate)
             for sd in seeds for c in cases]
    if jobs > 1:  # each case and seed is independent and seeded: same numbers for any jobs
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            done = list(pool.map(targeting_case, *zip(*tasks, strict=True)))
    else:
        done = [targeting_case(*t) for t in tasks]
    runs = {sd: done[i * len(cases):(i + 1) * len(cases)] for i, sd in enumerate(seeds)}
    results = runs[seeds[0]]
    result = {"samples": samples, "directions": directions, "perturb_contexts": perturb_contexts,
              "seed": seeds[0], "seeds": seeds, "levels": levels, "calibrate": bool(calibrate),
              "criterion": {"slope": SLOPE_RANGE, "r2": MIN_R2}, "cases": results,
              "over_seeds": seed_spread(runs)}
    if out is not None:
        write_json(out / "targeting.json", result)
        (out / "targeting.md").write_text(to_markdown(result))
        plot_targeting(results, out / "targeting.png")
    return result


def seed_spread(runs: dict[int, list[dict]]) -> list[dict]:
    """Per case, over the seeds' demo sets: range of the pooled slope and R^2 within +-1 sigma
    (conditioned and perturb, raw and, if measured, calibrated) and their values per seed
    (``slope_per_seed``, ``r2_per_seed``, in the order of ``seeds``), the smallest per-direction
    R^2, the largest bias at 0 and how many were targetable."""
    out = []
    seeds = list(runs)
    for k, case in enumerate(runs[seeds[0]]):
        row = {"case": case["case"], "seeds": seeds}
        keys = ("conditioned", "perturb")
        if "conditioned_calibrated" in case:
            keys += ("conditioned_calibrated", "perturb_calibrated")
        for key in keys:
            st = [runs[sd][k][key]["stats"] for sd in seeds]
            row[key] = {"slope": [min(x["slope_inside"] for x in st),
                                  max(x["slope_inside"] for x in st)],
                        "r2": [min(x["r2_inside"] for x in st), max(x["r2_inside"] for x in st)],
                        "slope_per_seed": [x["slope_inside"] for x in st],
                        "r2_per_seed": [x["r2_inside"] for x in st],
                        "direction_slopes": [min(min(x["direction_slopes"]) for x in st),
                                             max(max(x["direction_slopes"]) for x in st)],
                        "direction_r2_min": min(min(x["direction_r2"]) for x in st),
                        "bias_at_0_max": max(x["bias_at_0"] for x in st)}
        row["targetable"] = sum(runs[sd][k]["targetable"] for sd in seeds)
        if "targetable_calibrated" in case:
            row["targetable_calibrated"] = sum(runs[sd][k]["targetable_calibrated"]
                                               for sd in seeds)
        out.append(row)
    return out
