"""One REPS table from runs of the same setup with different learners (``reps --merge``).

Every learner of :func:`scenarios.experiments.reps_learning.reps_experiment` draws from its own
random streams (seeded by the seed, its label and its run) and every executed rollout from its
own executor seed, and a learner's rewards are those of its own rollouts: so the learners of
one run are the learners of separate runs of the same setup, number for number (tested). An
executed table too long for one sitting can therefore be run a few learners at a time, and
even at different numbers of repetitions (a learner's run ``r`` does not depend on how many
there are); :func:`merge_results` joins the parts after checking that their setups agree.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from scenarios.errors import ScenarioInputError
from scenarios.experiments.outputs import write_json
from scenarios.experiments.reps_report import plot_curves, summary_rows, to_markdown

#: What the parts must agree on to be one experiment.
SETUP_KEYS = ("scenario", "goal_m", "msa_weight", "msa_weight_calibrated", "updates",
              "samples_per_update", "epsilon", "beta", "mapping", "executed", "seed",
              "writhe_dim")
_PER_LEARNER = ("search_dims", "faulted_rollouts", "kl_max")


def load_results(paths: Sequence[str | Path]) -> list[dict]:
    """The ``reps.json`` of earlier runs.

    Raises
    ------
    ScenarioInputError
        If a file is missing or is not a REPS result.
    """
    results = []
    for path in paths:
        try:
            result = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise ScenarioInputError(f"{path}: cannot read a REPS result ({exc})") from exc
        if not isinstance(result, dict) or "curves" not in result or any(
                k not in result for k in SETUP_KEYS):
            raise ScenarioInputError(f"{path}: not a reps.json (needs curves and "
                                     f"{', '.join(SETUP_KEYS)})")
        results.append(result)
    return results


def merge_results(results: Sequence[dict]) -> dict:
    """The result of one run holding every learner of ``results`` (in their order).

    ``repetitions_per_mode`` gives each learner's number of runs (``repetitions`` their
    largest); an executed merge keeps the settings' one label, with the code of every part.

    Raises
    ------
    ScenarioInputError
        On fewer than two parts, setups that differ (:data:`SETUP_KEYS`, the executor's
        settings), or a learner in two parts.
    """
    if len(results) < 2:
        raise ScenarioInputError("--merge needs at least two reps.json files")
    first = results[0]
    for other in results[1:]:
        for key in SETUP_KEYS:
            if not _same(first[key], other[key]):
                raise ScenarioInputError(f"the runs differ in {key}: {first[key]!r} against "
                                         f"{other[key]!r}; only runs of one setup merge")
        if first["executed"] and (first["execution"]["settings"]
                                  != other["execution"]["settings"]):
            raise ScenarioInputError("the runs were executed with different executor settings")
    merged = {k: first[k] for k in SETUP_KEYS}
    merged.update(curves={}, repetitions_per_mode={}, **{k: {} for k in _PER_LEARNER})
    codes: dict[str, list[str]] = {}
    for result in results:
        for label, curve in result["curves"].items():
            if label in merged["curves"]:
                raise ScenarioInputError(f"learner {label!r} is in two of the runs")
            merged["curves"][label] = curve
            merged["repetitions_per_mode"][label] = len(curve["runs"])
            for key in _PER_LEARNER:
                merged[key][label] = result[key][label]
            if result["executed"]:
                codes.setdefault(result["execution"]["code"], []).append(label)
    merged["repetitions"] = max(merged["repetitions_per_mode"].values())
    merged["rollouts_per_mode"] = merged["repetitions"] * (first["updates"] + 1) * first[
        "samples_per_update"]
    if first["executed"]:
        label = first["execution"]["label"].rsplit("; code ", 1)[0]
        code = "; ".join(f"code {c} ({', '.join(labs)})" for c, labs in codes.items())
        merged["execution"] = {"label": f"{label}; {code}", "code": list(codes),
                               "settings": first["execution"]["settings"]}
    merged["rows"] = summary_rows(merged)
    return merged


def merge_files(paths: Sequence[str | Path], out: Path | None = None) -> dict:
    """:func:`merge_results` of the ``reps.json`` files at ``paths``; written to ``out`` as a
    run's outputs are (``reps.json``, ``reps.md``, ``reps_curves.png``) if given."""
    merged = merge_results(load_results(paths))
    if out is not None:
        write_json(out / "reps.json", merged)
        (out / "reps.md").write_text(to_markdown(merged))
        plot_curves(merged, out / "reps_curves.png")
    return merged


def _same(a, b) -> bool:
    if isinstance(a, list | tuple) or isinstance(b, list | tuple):
        return np.array_equal(np.asarray(a, float), np.asarray(b, float))
    return a == b


__all__ = ["SETUP_KEYS", "load_results", "merge_files", "merge_results"]
