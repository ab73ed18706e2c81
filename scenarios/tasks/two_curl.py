"""A synthetic demonstration set with two curling axes, to try segment discovery and the figures on.

Not a registered scenario (no robot task behind it): the default data set of
``python -m scenarios figures`` and of the writhe benchmark.
"""

from __future__ import annotations

import numpy as np


def two_curl_demos(
    n_demos: int = 40,
    n_steps: int = 200,
    rng: np.random.Generator | None = None,
    noise: float = 5e-4,
    variation: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Demos that curl about z, run straight, then curl about a horizontal axis.

    Each demo: an arc of radius r_a (m) through angle theta_a about the z-axis (with a small
    pitch), a straight stretch of length L, then an arc of radius r_b through theta_b in the
    vertical plane of the stretch. r_a, r_b ~ 0.15 exp(variation N), theta ~ pi (1.4 +
    variation N), L ~ 0.08 exp(2 variation N); samples uniform in arc length, plus white
    noise of ``noise`` m.

    Returns
    -------
    demos : ndarray, shape (n_demos, n_steps, 3)
        Positions (m), one per demo, time uniform over [0, 1] s.
    contexts : ndarray, shape (n_demos, 3)
        End point of each demo (m), a natural context (where the motion must arrive).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    z = np.array([0.0, 0.0, 1.0])
    out = np.empty((n_demos, n_steps, 3))
    for k in range(n_demos):
        ra, rb = 0.15 * np.exp(variation * rng.standard_normal(2))
        ta, tb = np.pi * (1.4 + variation * rng.standard_normal(2))
        length = 0.08 * np.exp(2 * variation * rng.standard_normal())
        pitch = 0.004 * rng.standard_normal()
        s = np.linspace(0.0, ra * ta + length + rb * tb, n_steps)
        a, b = s <= ra * ta, s > ra * ta + length
        ph = s[a] / ra
        p = np.empty((n_steps, 3))
        p[a] = np.c_[ra * np.sin(ph), ra * (1 - np.cos(ph)), pitch * ph]
        end_a = np.array([ra * np.sin(ta), ra * (1 - np.cos(ta)), pitch * ta])
        tangent = np.array([np.cos(ta), np.sin(ta), 0.0])
        mid = ~a & ~b
        p[mid] = end_a + np.outer(s[mid] - ra * ta, tangent)
        ph = (s[b] - ra * ta - length) / rb
        start_b = end_a + length * tangent
        p[b] = start_b + np.outer(rb * np.sin(ph), tangent) + np.outer(rb * (1 - np.cos(ph)), z)
        out[k] = p + noise * rng.standard_normal(p.shape)
    return out, out[:, -1].copy()
