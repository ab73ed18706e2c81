"""Benchmark of the model's numerical core against baselines run in the same process.

Prints one JSON object: medians of repeated CPU timings, ours and the baseline alternated, and
their ratios, so the machine's load mostly cancels out. Baselines: ``movement_primitives``
(ProMP fit by its least-squares route, sampling), a per-pair Python loop and ``topoly.gln``
(GLI of two chains). Everything runs on one thread.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, before numpy loads its BLAS

import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import timeit  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from model.promp import ProMP  # noqa: E402
from model.writhe import gli_matrix, segment_gli  # noqa: E402


def median_time(fn, number: int, repeat: int = 7) -> float:
    """Median over ``repeat`` runs of the mean CPU time (s) of ``number`` calls.

    CPU time of this process (not wall time): other jobs sharing the core do not count.
    """
    times = timeit.repeat(fn, number=number, repeat=repeat, timer=time.process_time)
    return statistics.median(t / number for t in times)


def compare(fn_ours, fn_base, number_ours: int, number_base: int, repeat: int = 7):
    """Median CPU times of two functions timed in alternation, so drifts in load hit both."""
    ours, base = [], []
    for _ in range(repeat):
        ours.append(median_time(fn_ours, number_ours, 1))
        base.append(median_time(fn_base, number_base, 1))
    return statistics.median(ours), statistics.median(base)


def demos(n_demos=30, n_steps=100, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n_steps)
    Y = np.stack([
        np.c_[np.sin(np.pi * t * rng.normal(1, 0.1)), rng.normal(1, 0.1) * t**2,
              np.cos(2 * t + rng.normal(0, 0.1))]
        for _ in range(n_demos)
    ])
    return t, Y


def gli_pair_loop(a, b, c, d):
    """The naive route: the closed form of Klenin & Langowski, one pair per Python call."""
    r13, r14, r23, r24, r12, r34 = c - a, d - a, c - b, d - b, b - a, d - c
    n = [np.cross(r13, r14), np.cross(r14, r24), np.cross(r24, r23), np.cross(r23, r13)]
    n = [v / np.linalg.norm(v) for v in n]
    omega = sum(np.arcsin(np.clip(n[i] @ n[(i + 1) % 4], -1, 1)) for i in range(4))
    return omega * np.sign(np.cross(r34, r12) @ r13) / (4 * np.pi)


def bench_promp():
    from movement_primitives.promp import ProMP as MPProMP

    t, Y = demos()
    nb, ridge, reg = 20, 1e-8, 1e-6

    def ours_fit():
        return ProMP(n_basis=nb, ridge=ridge, cov_regularization=reg).fit(Y, t)

    def mp_fit():
        mp = MPProMP(n_dims=3, n_weights_per_dim=nb)
        W = np.array([mp.weights(t.copy(), y, lmbda=ridge) for y in Y])
        return mp.from_weight_distribution(
            W.mean(axis=0), np.cov(W, rowvar=False, bias=True) + reg * np.eye(3 * nb)
        )

    ours, mp = ours_fit(), mp_fit()
    t_ours, t_mp = compare(ours_fit, mp_fit, 20, 2)
    rng = np.random.default_rng(0)
    s_ours, s_mp = compare(
        lambda: ours.sample(1000, rng=rng, times=t),
        lambda: mp.sample_trajectories(t.copy(), 1000, np.random.RandomState(0)),
        5,
        1,
    )
    return {
        "config": {"n_dofs": 3, "n_basis": nb, "n_steps": 100, "n_demos": 30, "n_samples": 1000},
        "fit_s": {"ours": t_ours, "movement_primitives": t_mp},
        "fit_speedup": t_mp / t_ours,
        "sample_s": {"ours": s_ours, "movement_primitives": s_mp},
        "sample_speedup": s_mp / s_ours,
    }


def bench_gli():
    import topoly

    rng = np.random.default_rng(1)
    P = np.cumsum(rng.normal(size=(1001, 3)), axis=0)
    Q = np.cumsum(rng.normal(size=(201, 3)), axis=0)
    S = np.stack([Q[:-1], Q[1:]], axis=1)
    n_pairs = (len(P) - 1) * len(S)
    t_chain, t_topoly = compare(
        lambda: gli_matrix(P, S), lambda: topoly.gln(P.tolist(), Q.tolist()), 5, 3
    )
    total = float(gli_matrix(P, S).sum())
    ref_topoly = topoly.gln(P.tolist(), Q.tolist(), precision_output=10)

    idx = [(i, j) for i in range(0, 1000, 25) for j in range(0, 200, 4)]  # 2000 pairs
    t_loop = median_time(lambda: [gli_pair_loop(P[i], P[i + 1], *S[j]) for i, j in idx], 1, 3)
    loop_vals = np.array([gli_pair_loop(P[i], P[i + 1], *S[j]) for i, j in idx])
    chain_vals = gli_matrix(P, S)[tuple(np.array(idx).T)]

    A, B, C, D = rng.normal(size=(4, 200_000, 3))
    t_generic = median_time(lambda: segment_gli(A, B, C, D), 3)
    return {
        "chains": {"n_edges": len(P) - 1, "n_segments": len(S), "n_pairs": n_pairs},
        "pairs_per_s": {
            "ours_chain": n_pairs / t_chain,
            "ours_independent_pairs": len(A) / t_generic,
            "topoly_gln": n_pairs / t_topoly,
            "python_pair_loop": len(idx) / t_loop,
        },
        "speedup_vs_topoly": t_topoly / t_chain,
        "speedup_vs_pair_loop": (t_loop / len(idx)) / (t_chain / n_pairs),
        "agreement": {
            "abs_diff_total_vs_topoly": abs(total - ref_topoly),
            "max_abs_diff_vs_pair_loop": float(np.abs(loop_vals - chain_vals).max()),
        },
    }


def main():
    promp, gli = bench_promp(), bench_gli()
    result = {
        "timer": "process CPU time, one thread, medians of alternated repeats",
        "promp": promp,
        "gli": gli,
        "targets_met": {
            "promp_fit_10x_faster": promp["fit_speedup"] >= 10,
            "promp_sample_4x_faster": promp["sample_speedup"] >= 4,
            "gli_20M_pairs_per_s": gli["pairs_per_s"]["ours_chain"] >= 20e6,
        },
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
