"""Cost of a calibrated conditioned sample against the plain one (part of writhe_bench.py).

``WritheProMP.sample(1000, mode="conditioned", calibrate=True)`` on the fit benchmark's model
(50 demos x 200 steps, 3-D context), asking +1 SD along the leading writhe direction:

- one shared context and target: one Newton solve (equal rows are solved once);
- one context and target per sample, 1000 distinct contexts drawn from the Gaussian of the
  demos' (1000 solves, the targeting experiment's case);

against the plain conditioned sample of the same rows in the same run. Medians (ms) and ratios.
"""

from __future__ import annotations

import numpy as np

from bench.timing import median_time
from model.writhe_promp import WritheProMP


def bench_calibrated_sample(model: WritheProMP, contexts: np.ndarray, n: int = 1000) -> dict:
    """Median times (ms) of plain and calibrated conditioned samples and their ratios."""
    rng = np.random.default_rng(3)
    # n distinct contexts, from the Gaussian of the demos' (every row its own Newton solve).
    ctx = rng.multivariate_normal(contexts.mean(axis=0), np.cov(contexts.T), size=n)
    sd = np.sqrt(np.diag(model.writhe_distribution(ctx[0]).cov))
    shift = np.r_[sd[0], np.zeros(len(sd) - 1)]
    shared = model.writhe_distribution(ctx[0]).mean + shift
    rows = np.stack([model.writhe_distribution(c).mean for c in ctx]) + shift
    out = {"n": n}
    for label, context, target, repeats in (("shared_context", ctx[0], shared, 7),
                                            ("per_sample_context", ctx, rows, 3)):
        def draw(calibrate: bool, context=context, target=target):
            return model.sample(n, context, mode="conditioned", writhe=target,
                                calibrate=calibrate, rng=np.random.default_rng(4))

        plain = 1e3 * median_time(lambda draw=draw: draw(False), repeats)
        cal_ms = 1e3 * median_time(lambda draw=draw: draw(True), repeats)
        res = draw(True).calibration
        out[label] = {"plain_ms": plain, "calibrated_ms": cal_ms,
                      "calibrated_over_plain": cal_ms / plain,
                      "converged": float(np.mean(res.converged)),
                      "residual_median": float(np.median(res.residual)),
                      "newton_iterations_median": float(np.median(res.iterations))}
    return out
