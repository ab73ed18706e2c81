"""Benchmark of the writhe model; prints ONE JSON object.

``python bench/writhe_bench.py`` (the benchmark):

1. Partition search (Eqs. (19)-(20)): dynamic programming against the exhaustive power set on
   the same table of part residuals (plane fits with k-means, as in ``find_segments``), for
   M = 8, 12, 16 candidates. Target: identical optimum, DP >= 100x faster at M = 16.
2. ``WritheProMP.fit`` on 50 demos x 200 steps x 3 DoF with a 3-D context. Target <= 0.5 s.
   Baseline in the same run: ``ProMP.fit`` on the same demos.
3. ``WritheProMP.sample(1000)`` in every mode (``MODES``). Target <= 50 ms each. Baseline:
   ``ProMP.sample``. The writhe of 1000 sampled trajectories is timed separately.
4. Segment discovery per fit, against the previous implementation (the frozen copy in
   ``bench/legacy_segments``) on the same mean trajectories: feeding, table-touch and shaking
   (20 demos, seeds 0-4) and the fit benchmark's demos. Median time per discovery and ratio.
5. The segment-count table: segments found on feeding and table-touch for N in {10, 20, 30, 60}
   demos x seeds 0-4, by the previous pipeline (its ProMP, 95th-percentile clip, k-means seeded by
   the scenario's generator) and by ``WritheProMP.fit``.
6. A calibrated conditioned sample (1000) against the plain one (``bench/calibration_timing.py``).

``--measure width|rest|targeting`` prints the measurements docs/design.md quotes instead:

- ``width``: the writhe rules compared (PCA of the chunk writhe given the context, per-segment
  totals, fewer chunks, all chunks): writhe dimension, in-sample and cross-validated share of the
  position variance given the context that the writhe explains, targeting slope and R^2;
- ``rest``: planned MSA per mode with and without the rest constraint, and the speed at the ends;
- ``targeting``: slope and R^2 of achieved against asked writhe per scenario and N, for the
  conditional mean and for conditioned samples.

Times are medians over repeats (s or ms as named).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import legacy_segments  # noqa: E402
from bench.calibration_timing import bench_calibrated_sample  # noqa: E402
from bench.timing import median_time  # noqa: E402
from model.curvature import curvature_from_samples  # noqa: E402
from model.gaussian import decontextualize  # noqa: E402
from model.metrics import mean_squared_acceleration  # noqa: E402
from model.part_planes import fit_part_plane  # noqa: E402
from model.partition import part_cost_table, partition_dp, partition_exhaustive  # noqa: E402
from model.promp import ProMP  # noqa: E402
from model.segments import find_segments  # noqa: E402
from model.writhe_promp import MODES, WritheProMP  # noqa: E402
from scenarios import get_scenario  # noqa: E402
from scenarios.tasks.two_curl import two_curl_demos  # noqa: E402

SCENARIOS = ("feeding", "table-touch", "shaking", "handwriting")
#: What ``--measure`` reports: every scenario, and shaking also without its context (its centre).
MEASURED = (*((n, n, {}) for n in SCENARIOS[:3]),
            ("shaking (no context)", "shaking", {"centre_as_context": False}),
            (SCENARIOS[3], SCENARIOS[3], {}))


def _wavy_curve(n: int = 400):
    t = np.linspace(0.0, 1.0, n)
    p = np.c_[np.sin(9 * t) + 0.3 * np.sin(23 * t), np.cos(7 * t), 0.5 * np.sin(13 * t + 1)]
    return t, p


def bench_partition(rng: np.random.Generator) -> dict:
    t, p = _wavy_curve()
    curv = curvature_from_samples(t, p)
    out = {}
    for m in (8, 12, 16):
        cuts = np.sort(rng.choice(np.arange(10, len(p) - 10), size=m, replace=False))
        bounds = np.r_[0, cuts, len(p) - 1]

        def cost(i, j, bounds=bounds):
            a, b = bounds[i], bounds[j] + 1
            return fit_part_plane(p[a:b], curv.centers[a:b], curv.binormals[a:b],
                                  seed=0).residual

        t0 = time.perf_counter()
        with threadpool_limits(limits=1):  # as find_segments does
            table = part_cost_table(m, cost)
        build = time.perf_counter() - t0
        dp, ex = partition_dp(table), partition_exhaustive(table)
        t_dp = median_time(lambda table=table: partition_dp(table), 21)
        t_ex = median_time(lambda table=table: partition_exhaustive(table), 3 if m == 16 else 5)
        out[f"M={m}"] = {
            "dp_s": t_dp,
            "exhaustive_s": t_ex,
            "speedup": t_ex / t_dp,
            "identical_optimum": dp.cuts == ex.cuts and bool(np.isclose(dp.cost, ex.cost)),
            "n_cuts": len(dp.cuts),
            "table_build_s": build,
        }
    return out


def bench_model(rng: np.random.Generator) -> dict:
    demos, contexts = two_curl_demos(50, 200, rng=rng)
    t_fit = median_time(lambda: WritheProMP(random_state=0).fit(demos, contexts), 5)
    t_promp = median_time(lambda: ProMP().fit(demos), 5)
    model = WritheProMP(random_state=0).fit(demos, contexts)
    ctx = contexts[0]
    w0 = model.writhe_distribution(ctx).mean
    sample_ms = {}
    for mode in MODES:
        kw = {"writhe": w0} if mode == "conditioned" else {}
        gen = np.random.default_rng(1)
        sample_ms[mode] = 1e3 * median_time(
            lambda mode=mode, kw=kw, gen=gen: model.sample(1000, ctx, mode=mode, beta=0.5,
                                                           rng=gen, **kw), 7
        )
    promp = ProMP().fit(demos)
    gen = np.random.default_rng(2)
    t_ps = 1e3 * median_time(lambda: promp.sample(1000, rng=gen), 7)
    pos = model.sample(1000, ctx, mode="writhe", rng=gen).positions
    t_wv = 1e3 * median_time(lambda: model.writhe_vectors(pos, ctx), 5)
    return {
        "fit_s": t_fit,
        "promp_fit_s": t_promp,
        "fit_over_promp_fit": t_fit / t_promp,
        "n_segments": len(model.segments_),
        "writhe_dim": model.writhe_dim_,
        "writhe_explained": model.writhe_explained_,
        "sample_1000_ms": sample_ms,
        "promp_sample_1000_ms": t_ps,
        "sample_over_promp_sample": {k: v / t_ps for k, v in sample_ms.items()},
        "writhe_vectors_1000_ms": t_wv,
        "calibrated_sample": bench_calibrated_sample(model, contexts),
    }


# ------------------------------------------------------------ segment discovery
def _scenario_demos(name: str, n: int | None, seed: int, **settings):
    scenario = get_scenario(name, **settings)
    rng = np.random.default_rng(seed)
    return scenario, scenario.demos(n, rng), rng


def _legacy_inputs(scenario, demos):
    """Y* and its derivatives as the previous fit computed them (no rest constraint)."""
    promp = ProMP(scenario.model_defaults["n_basis"], rest="none").fit(
        list(demos.positions), list(demos.times))
    nu = promp.weights_ if demos.contexts is None else decontextualize(promp.weights_,
                                                                       demos.contexts)
    return promp.trajectory(nu.mean(axis=0))


def _legacy_count(scenario, demos, rng) -> int:
    pos, vel, acc = _legacy_inputs(scenario, demos)
    curv = legacy_segments.curvature_from_derivatives(pos, vel, acc, clip_percentile=95.0)
    return len(legacy_segments.find_segments(pos, curv, rng=rng).segments)


def bench_discovery() -> dict:
    """Time per discovery, previous against current, on the same kind of mean trajectories."""
    cases = []
    for name in ("feeding", "table-touch", "shaking"):
        for seed in range(5):
            scenario, demos, _ = _scenario_demos(name, 20, seed)
            model = WritheProMP(**scenario.model_defaults, random_state=seed).fit(
                list(demos.positions), demos.contexts, times=list(demos.times))
            cases.append((name, scenario, demos, model))
    demos, contexts = two_curl_demos(50, 200, rng=np.random.default_rng(0))
    bench_fit = WritheProMP(random_state=0).fit(demos, contexts)
    out = {}
    legacy_t, new_t = [], []
    for name, scenario, demos_set, model in cases:
        pos, vel, acc = _legacy_inputs(scenario, demos_set)
        curv = legacy_segments.curvature_from_derivatives(pos, vel, acc)
        legacy_t.append(median_time(lambda pos=pos, curv=curv: legacy_segments.find_segments(
            pos, curv, rng=np.random.default_rng(0)), 3))
        new_t.append(_time_current(model))
        out.setdefault(name, {"previous_ms": [], "current_ms": []})
        out[name]["previous_ms"].append(1e3 * legacy_t[-1])
        out[name]["current_ms"].append(1e3 * new_t[-1])
    summary = {name: {"previous_ms": float(np.median(v["previous_ms"])),
                      "current_ms": float(np.median(v["current_ms"]))} for name, v in out.items()}
    pos, vel, acc = bench_fit.promp_.trajectory(bench_fit.mean_weights_)
    curv = legacy_segments.curvature_from_derivatives(pos, vel, acc)
    summary["fit_bench_demos"] = {
        "previous_ms": 1e3 * median_time(lambda: legacy_segments.find_segments(
            pos, curv, rng=np.random.default_rng(0)), 5),
        "current_ms": 1e3 * _time_current(bench_fit),
    }
    summary["median_current_over_previous"] = float(np.median(np.array(new_t)
                                                              / np.array(legacy_t)))
    return summary


def _time_current(model: WritheProMP) -> float:
    p = model.promp_
    pos = p.trajectory(model.mean_weights_)[0]
    curv = p.curvature(weights=model.mean_weights_)
    if model.context_gain_ is None:
        nu = p.weights_
    else:
        nu = p.weights_ - (model.contexts_ - model.context_mean_) @ model.context_gain_.T
    paths = p.trajectory(nu)[0]
    return median_time(lambda: find_segments(pos, curv, random_state=0, demos=paths), 3)


def segment_count_table() -> dict:
    """Segments per fit on feeding and table-touch, previous pipeline against current."""
    table = {}
    for name in ("feeding", "table-touch"):
        rows = {"previous": {}, "current": {}}
        for n in (10, 20, 30, 60):
            prev, cur = [], []
            for seed in range(5):
                scenario, demos, rng = _scenario_demos(name, n, seed)
                prev.append(_legacy_count(scenario, demos, rng))
                model = WritheProMP(**scenario.model_defaults, random_state=seed).fit(
                    list(demos.positions), demos.contexts, times=list(demos.times))
                cur.append(len(model.segments_))
            rows["previous"][f"N={n}"], rows["current"][f"N={n}"] = prev, cur
        for which in ("previous", "current"):
            counts = np.concatenate(list(rows[which].values()))
            values, freq = np.unique(counts, return_counts=True)
            rows[which + "_agreement"] = float(freq.max() / len(counts))
        table[name] = rows
    return table


# ------------------------------------------------------------------ measurements
def _resampled(model: WritheProMP, times, positions) -> np.ndarray:
    phase = model.promp_.times_ / model.promp_.times_[-1]
    return np.stack([np.column_stack([np.interp(phase, t / t[-1], y[:, d])
                                      for d in range(y.shape[1])])
                     for t, y in zip(times, positions, strict=True)])


def _targeting(model: WritheProMP, context, samples: bool = False) -> tuple[float, float]:
    p_w = model.writhe_distribution(context)
    sd = np.sqrt(np.diag(p_w.cov))
    asked, got = [], []
    for j in range(min(3, model.writhe_dim_)):
        for c in (-1.0, -0.5, 0.0, 0.5, 1.0):
            target = p_w.mean.copy()
            target[j] += c * sd[j]
            if samples:
                res = model.sample(20, context, mode="conditioned", writhe=target,
                                   rng=np.random.default_rng(j))
                w = model.writhe_vectors(res.positions, context)[:, j].mean()
            else:
                omega = model.conditional(context, target).mean
                w = model.writhe_vectors(model.trajectory(omega)[0], context)[j]
            asked.append(c)
            got.append((w - p_w.mean[j]) / sd[j])
    slope, icpt = np.polyfit(asked, got, 1)
    resid = np.asarray(got) - slope * np.asarray(asked) - icpt
    return float(slope), float(1 - resid @ resid / np.sum((np.asarray(got) - np.mean(got)) ** 2))


def _cv_explained(scenario, demos, params: dict, seed: int) -> float:
    """Held-out share of the position variance given the context that the writhe explains."""
    n = demos.n_demos
    folds = np.array_split(np.random.default_rng(seed).permutation(n), min(5, n))
    err_s = err_ws = 0.0
    times, positions = list(demos.times), list(demos.positions)
    for test in folds:
        train = np.setdiff1d(np.arange(n), test)
        ctx = None if demos.contexts is None else demos.contexts[train]
        model = WritheProMP(**params, random_state=seed).fit(
            [positions[i] for i in train], ctx, times=[times[i] for i in train])
        psi = model.promp_.design(None)
        for i in test:
            s = None if demos.contexts is None else demos.contexts[i]
            omega = model.promp_.weights([positions[i]], [times[i]])[0]
            w = model.writhe_vectors(_resampled(model, [times[i]], [positions[i]])[0], s)
            err_s += float(np.sum((psi @ (omega - model.conditional(s).mean)) ** 2))
            err_ws += float(np.sum((psi @ (omega - model.conditional(s, w).mean)) ** 2))
    return 1.0 - err_ws / err_s


def measure_width() -> dict:
    out = {}
    for label, name, settings in MEASURED:
        rows = {}
        for seed in range(3):
            scenario, demos, _ = _scenario_demos(name, None, seed, **settings)
            base = dict(scenario.model_defaults)
            n_seg = len(WritheProMP(**base, random_state=seed).fit(
                list(demos.positions), demos.contexts, times=list(demos.times)).segments_)
            d_s = 0 if demos.contexts is None else demos.contexts.shape[1]
            budget = max(1, demos.n_demos // 2 - d_s)
            few = max(1, budget // n_seg)
            options = {
                "pca_given_context (default)": base,
                "segment_totals": {**base, "n_chunks": 1},
                "fewer_chunks": {**base, "n_chunks": few, "writhe_dim": few * n_seg},
                "all_chunks": {**base, "writhe_dim": base["n_chunks"] * n_seg},
            }
            for rule, params in options.items():
                logging.disable(logging.WARNING)
                model = WritheProMP(**params, random_state=seed).fit(
                    list(demos.positions), demos.contexts, times=list(demos.times))
                logging.disable(logging.NOTSET)
                ctx = None if demos.contexts is None else demos.contexts.mean(axis=0)
                slope, r2 = _targeting(model, ctx)
                row = rows.setdefault(rule, {k: [] for k in (
                    "writhe_dim", "explained", "cv_explained", "target_slope", "target_r2")})
                row["writhe_dim"].append(model.writhe_dim_)
                row["explained"].append(model.writhe_explained_)
                logging.disable(logging.WARNING)
                row["cv_explained"].append(_cv_explained(scenario, demos, params, seed))
                logging.disable(logging.NOTSET)
                row["target_slope"].append(slope)
                row["target_r2"].append(r2)
        out[label] = {"n_demos": demos.n_demos, "n_context": 0 if demos.contexts is None
                      else int(demos.contexts.shape[1]),
                      **{rule: {k: [round(float(x), 3) for x in v] for k, v in row.items()}
                         for rule, row in rows.items()}}
    return out


def measure_rest() -> dict:
    out = {}
    for label, name, settings in MEASURED:
        scenario, demos, _ = _scenario_demos(name, None, 0, **settings)
        contexts = None
        if scenario.context_bounds() is not None:
            contexts = np.stack([scenario.sample_context(np.random.default_rng([7, i]))
                                 for i in range(1000)])
        res = {}
        for rest in ("auto", "none"):
            model = WritheProMP(**scenario.model_defaults, rest=rest, random_state=0).fit(
                list(demos.positions), demos.contexts, times=list(demos.times))
            row = {"rest_ends": list(model.promp_.rest_ends_)}
            for mode in ("baseline", "mean", "shrunk", "writhe-mean", "tempered"):
                s = model.sample(1000, contexts, mode=mode, beta=0.5,
                                 rng=np.random.default_rng(1))
                speed = np.linalg.norm(s.velocities[:, [0, -1]], axis=-1)
                row[mode] = {"msa": float(np.mean(mean_squared_acceleration(s.accelerations))),
                             "max_end_speed_m_s": float(speed.max())}
            res[rest] = row
        res["msa_none_over_auto"] = {m: res["none"][m]["msa"] / res["auto"][m]["msa"]
                                     for m in ("baseline", "mean", "shrunk", "writhe-mean",
                                               "tempered")}
        out[label] = res
    return out


def measure_targeting() -> dict:
    out = {}
    for label, name, settings in MEASURED:
        rows = {}
        for n in ((None,) if name == "handwriting" else (10, 20, 60)):
            scenario, demos, _ = _scenario_demos(name, n, 0, **settings)
            model = WritheProMP(**scenario.model_defaults, random_state=0).fit(
                list(demos.positions), demos.contexts, times=list(demos.times))
            ctx = None if demos.contexts is None else demos.contexts.mean(axis=0)
            mean_fit, sample_fit = _targeting(model, ctx), _targeting(model, ctx, True)
            rows[f"N={demos.n_demos}"] = {
                "writhe_dim": model.writhe_dim_, "explained": model.writhe_explained_,
                "mean_slope": mean_fit[0], "mean_r2": mean_fit[1],
                "samples_slope": sample_fit[0], "samples_r2": sample_fit[1]}
        out[label] = rows
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--measure", choices=("width", "rest", "targeting"))
    args = parser.parse_args(argv)
    if args.measure:
        result = {"width": measure_width, "rest": measure_rest,
                  "targeting": measure_targeting}[args.measure]()
        print(json.dumps(result, indent=2))
        return result
    rng = np.random.default_rng(0)
    part = bench_partition(rng)
    model = bench_model(rng)
    discovery = bench_discovery()
    counts = segment_count_table()
    result = {
        "partition": part,
        "model": model,
        "segment_discovery": discovery,
        "segment_counts": counts,
        "targets_met": {
            "dp_identical_optimum": all(v["identical_optimum"] for v in part.values()),
            "dp_100x_at_M16": part["M=16"]["speedup"] >= 100.0,
            "fit_le_0.5s": model["fit_s"] <= 0.5,
            "sample_1000_le_50ms_every_mode": max(model["sample_1000_ms"].values()) <= 50.0,
        },
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
