"""What the writhe adds beyond plain variance reduction: each writhe mode against its controls.

A writhe mode lowers MSA by removing variance of the weights: ``writhe-mean`` keeps
Sigma_{omega|w,s} of Sigma_{omega|s}, ``tempered(beta)`` adds back beta of what the writhe
explains (docs/design.md, "Sampling modes"). Two no-writhe models remove variance too:

- the *same-beta control*, which shrinks the whole covariance by the writhe mode's beta:
  ``baseline`` for ``writhe`` (beta = 1), ``mean`` for ``writhe-mean`` (beta = 0),
  ``shrunk(beta)`` for ``tempered(beta)``;
- the *equal-variance control* ``shrunk(beta_eq)``, which removes exactly as much positional
  variance as the writhe mode (:func:`equal_variance_beta`) but along every direction of
  Sigma_{omega|s}, not along those the writhe explains.

The ratios control / mode of MSA and of diversity say what is left: an MSA ratio of the
equal-variance control above 1 means the writhe removes rougher variance than an isotropic
shrink of the same size; near 1, it removes variance and nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ModeSpec:
    """One row of a table: a sampling mode with its covariance scale, and its controls.

    Attributes
    ----------
    label : str
        Row name, e.g. ``"tempered(0.5)"``.
    mode : str
        A mode of :data:`model.writhe_promp.MODES`.
    beta : float
        Covariance scale of ``shrunk`` / ``tempered`` (1 for ``baseline``/``writhe``, 0 for
        ``mean``/``writhe-mean``).
    control : str or None
        Label of the same-beta no-writhe control (writhe modes only).
    equal_variance : str or None
        Label of the equal-variance no-writhe control (writhe modes only).
    """

    label: str
    mode: str
    beta: float
    control: str | None = None
    equal_variance: str | None = None


def equal_variance_beta(beta: float, explained: float) -> float:
    """beta_eq = 1 - (1 - beta) e: the shrink of Sigma_{omega|s} with tempered(beta)'s variance.

    With e = ``writhe_explained_`` = 1 - tr Sigma_{y|w,s} / tr Sigma_{y|s}, the positions of
    ``tempered(beta)`` have covariance Sigma_{y|w,s} + beta (Sigma_{y|s} - Sigma_{y|w,s}),
    whose trace is (1 - (1 - beta) e) tr Sigma_{y|s}: that of ``shrunk(beta_eq)``.
    ``writhe-mean`` is beta = 0, ``writhe`` beta = 1 (beta_eq = 1, the baseline).
    """
    e = float(np.clip(explained, 0.0, 1.0))
    return 1.0 - (1.0 - float(beta)) * e


def mode_specs(betas: Sequence[float], explained: float) -> list[ModeSpec]:
    """Every row of the MSA table: the no-writhe modes first, then the writhe modes.

    ``baseline``, ``mean``, ``shrunk(beta)`` for each beta, ``shrunk(beta_eq)`` for each writhe
    mode, then ``writhe``, ``writhe-mean`` and ``tempered(beta)``, each writhe mode naming
    its same-beta and equal-variance controls (module docstring).
    """
    betas = [float(b) for b in betas]
    shrunk = {f"shrunk({b:g})": b for b in betas}
    writhe = [ModeSpec("writhe", "writhe", 1.0, "baseline", "baseline")]
    for label, mode, beta, control in ([("writhe-mean", "writhe-mean", 0.0, "mean")]
                                       + [(f"tempered({b:g})", "tempered", b, f"shrunk({b:g})")
                                          for b in betas]):
        b_eq = equal_variance_beta(beta, explained)
        eq_label = f"shrunk({b_eq:.3g})"
        shrunk.setdefault(eq_label, b_eq)
        writhe.append(ModeSpec(label, mode, beta, control, eq_label))
    base = [ModeSpec("baseline", "baseline", 1.0), ModeSpec("mean", "mean", 0.0)]
    base += [ModeSpec(lab, "shrunk", b) for lab, b in shrunk.items()]
    return base + writhe


def ratio_of_means(num: np.ndarray, den: np.ndarray) -> tuple[float, float]:
    """mean(num) / mean(den) and its standard error (delta method, independent samples).

    se(r) / r = sqrt(se_num^2 / mean_num^2 + se_den^2 / mean_den^2), with se = std(ddof=1) /
    sqrt(n). Both arrays empty or one of size < 2: (nan, nan) or an SE of nan.
    """
    num, den = np.asarray(num, float), np.asarray(den, float)
    if num.size == 0 or den.size == 0 or den.mean() == 0:
        return float("nan"), float("nan")
    r = float(num.mean() / den.mean())
    if num.size < 2 or den.size < 2:
        return r, float("nan")
    rel = (np.var(num, ddof=1) / num.size / num.mean() ** 2
           + np.var(den, ddof=1) / den.size / den.mean() ** 2)
    return r, float(abs(r) * np.sqrt(rel))


def effect_rows(specs: Sequence[ModeSpec], planned_msa: dict[str, np.ndarray],
                diversity: dict[str, float],
                executed_msa: dict[str, np.ndarray] | None = None) -> list[dict]:
    """One row per writhe mode: MSA and diversity of each control over the mode's.

    Parameters
    ----------
    specs : sequence of ModeSpec
        The table's rows; those with a ``control`` are the writhe modes.
    planned_msa : dict of label to ndarray (n,)
        Planned MSA of every sample of every row (m^2/s^4).
    diversity : dict of label to float
        Diversity of every row (m).
    executed_msa : dict of label to ndarray (k,), optional
        Executed MSA of the plans that ran to the end.

    Returns
    -------
    list of dict
        ``mode``, ``control``, ``equal_variance``; for each control ``c`` in (``control``,
        ``equal_variance``): ``{c}_msa_ratio`` and ``{c}_msa_ratio_se`` (planned),
        ``{c}_diversity_ratio``, and with ``executed_msa`` ``{c}_executed_msa_ratio`` and its
        ``_se``.
    """
    rows = []
    for spec in specs:
        if spec.control is None:
            continue
        row = {"mode": spec.label, "control": spec.control,
               "equal_variance": spec.equal_variance}
        for key in ("control", "equal_variance"):
            ctrl = getattr(spec, key)
            r, se = ratio_of_means(planned_msa[ctrl], planned_msa[spec.label])
            row |= {f"{key}_msa_ratio": r, f"{key}_msa_ratio_se": se,
                    f"{key}_diversity_ratio": diversity[ctrl] / diversity[spec.label]
                    if diversity[spec.label] > 0 else float("nan")}
            if executed_msa is not None:
                r, se = ratio_of_means(executed_msa[ctrl], executed_msa[spec.label])
                row |= {f"{key}_executed_msa_ratio": r, f"{key}_executed_msa_ratio_se": se}
        rows.append(row)
    return rows
