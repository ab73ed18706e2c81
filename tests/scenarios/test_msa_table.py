"""The MSA table of Sect. 4, small: every mode, reproducible, the writhe mode as the baseline,
executed plans.
"""

import json

import numpy as np
import pytest

from scenarios.experiments.msa_table import PAPER, mode_list, msa_table
from scenarios.tasks.registry import scenario_names


@pytest.mark.parametrize("name", scenario_names())
def test_msa_table_holds_every_mode(name, tmp_path):
    res = msa_table(name, samples=60, seed=1, betas=(0.5,), out=tmp_path)
    labels = [r["mode"] for r in res["rows"]]
    assert labels == [label for label, _, _ in mode_list((0.5,))]
    saved = json.loads((tmp_path / "msa_table.json").read_text())
    assert [r["mode"] for r in saved["rows"]] == labels
    assert saved["paper"]["ratio"] == pytest.approx(PAPER["ratio"])
    assert (tmp_path / "msa_hist.png").stat().st_size > 0
    assert "baseline" in (tmp_path / "msa_table.md").read_text()
    for row in res["rows"]:
        assert np.isfinite(row["planned_msa_mean"]) and row["planned_msa_mean"] > 0
        assert row["diversity_m"] > 0
    rows = {r["mode"]: r for r in res["rows"]}
    # writhe-mean removes the writhe's spread: never more diverse than the baseline.
    assert rows["writhe-mean"]["diversity_m"] < rows["baseline"]["diversity_m"]


def test_msa_table_is_reproducible():
    a = msa_table("table-touch", samples=40, seed=3, betas=())
    b = msa_table("table-touch", samples=40, seed=3, betas=())
    assert a["rows"] == b["rows"]


def test_writhe_mode_is_the_baseline_in_disguise():
    """docs/design.md, Sampling modes: sampling w then omega gives the law of omega ~ p(omega|s)."""
    res = msa_table("feeding", samples=1500, seed=2, betas=())
    rows = {r["mode"]: r for r in res["rows"]}
    se = rows["baseline"]["planned_msa_std"] / np.sqrt(1500)
    assert abs(rows["writhe"]["planned_msa_mean"] - rows["baseline"]["planned_msa_mean"]) < 6 * se


@pytest.mark.slow
def test_msa_table_executes_plans_of_every_mode():
    res = msa_table("table-touch", samples=20, execute_k=1, seed=0, betas=())
    for row in res["rows"]:
        assert row["executed_n"] == 1 and row["executed_ok"] == 1, row
        assert row["tracking_rms_mm_mean"] < 2.0
        # The arm adds its own acceleration on top of the plan's, never removes most of it.
        assert row["executed_over_planned"] > 0.5


