"""Benchmark of the writhe model; prints ONE JSON object.

1. Partition search (Eqs. (19)-(20)): dynamic programming against the exhaustive power set on
   the same table of part residuals (plane fits with k-means, as in ``find_segments``), for
   M = 8, 12, 16 candidates. Target: identical optimum, DP >= 100x faster at M = 16. The time
   to build the table (shared by both) is reported separately.
2. ``WritheProMP.fit`` on 50 demos x 200 steps x 3 DoF with a 3-D context. Target <= 0.5 s.
   Baseline in the same run: ``ProMP.fit`` on the same demos.
3. ``WritheProMP.sample(1000)`` in every mode. Target <= 50 ms each. Baseline: ``ProMP.sample``.
   The writhe vectors of 1000 sampled trajectories (Algorithm 3, only needed to measure the
   writhe of generated motion) are timed separately.

Times are medians over repeats (s or ms as named).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.timing import median_time  # noqa: E402
from model.curvature import curvature_from_samples  # noqa: E402
from model.partition import part_cost_table, partition_dp, partition_exhaustive  # noqa: E402
from model.promp import ProMP  # noqa: E402
from model.segments import fit_part_plane  # noqa: E402
from model.writhe_promp import WritheProMP  # noqa: E402
from scenarios.tasks.two_curl import two_curl_demos  # noqa: E402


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
            return fit_part_plane(p[a:b], curv.centers[a:b], curv.binormals[a:b], 0).residual

        t0 = time.perf_counter()
        with threadpool_limits(limits=1, user_api="openmp"):  # as find_segments does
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
    t_fit = median_time(lambda: WritheProMP().fit(demos, contexts, rng=np.random.default_rng(0)),
                         5)
    t_promp = median_time(lambda: ProMP().fit(demos), 5)
    model = WritheProMP().fit(demos, contexts, rng=np.random.default_rng(0))
    ctx = contexts[0]
    w0 = model.writhe_distribution(ctx).mean
    sample_ms = {}
    for mode, kw in (("baseline", {}), ("writhe", {}), ("writhe-mean", {}),
                     ("tempered", {"beta": 0.5}), ("conditioned", {"writhe": w0})):
        gen = np.random.default_rng(1)
        sample_ms[mode] = 1e3 * median_time(
            lambda mode=mode, kw=kw, gen=gen: model.sample(1000, ctx, mode=mode, rng=gen, **kw), 7
        )
    promp = ProMP().fit(demos)
    gen = np.random.default_rng(2)
    t_ps = 1e3 * median_time(lambda: promp.sample(1000, gen), 7)
    pos = model.sample(1000, ctx, mode="writhe", rng=gen).positions
    t_wv = 1e3 * median_time(lambda: model.writhe_vectors(pos), 5)
    return {
        "fit_s": t_fit,
        "promp_fit_s": t_promp,
        "fit_over_promp_fit": t_fit / t_promp,
        "n_segments": len(model.segments_),
        "writhe_dim": model.writhe_.shape[1],
        "sample_1000_ms": sample_ms,
        "promp_sample_1000_ms": t_ps,
        "sample_over_promp_sample": {k: v / t_ps for k, v in sample_ms.items()},
        "writhe_vectors_1000_ms": t_wv,
    }


def main() -> dict:
    rng = np.random.default_rng(0)
    part = bench_partition(rng)
    model = bench_model(rng)
    result = {
        "partition": part,
        "model": model,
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
