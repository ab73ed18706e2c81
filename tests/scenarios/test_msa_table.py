"""The MSA table of Sect. 4, small: every mode and its no-writhe controls, reproducible, the
writhe mode as the baseline, the effect columns and the rest column as the rows say, executed
plans independent of the number of jobs.
"""

import json

import numpy as np
import pytest

from executor.settings import ExecutorSettings
from scenarios.batch.tables import without_timing
from scenarios.errors import ScenarioInputError
from scenarios.experiments.effects import mode_specs
from scenarios.experiments.msa_table import (
    PAPER,
    executed_table,
    fit_table_model,
    msa_table,
    planned_table,
    to_markdown,
)
from scenarios.tasks.registry import get_scenario, scenario_names


@pytest.mark.parametrize("name", scenario_names())
def test_msa_table_holds_every_mode_and_control(name, tmp_path):
    res = msa_table(name, samples=60, seed=1, betas=(0.5,), out=tmp_path, progress=False)
    labels = [r["mode"] for r in res["rows"]]
    assert labels == [s.label for s in mode_specs((0.5,), res["writhe_explained"])]
    assert {"baseline", "mean", "shrunk(0.5)", "writhe", "writhe-mean",
            "tempered(0.5)"} <= set(labels)
    saved = json.loads((tmp_path / "msa_table.json").read_text())
    assert [r["mode"] for r in saved["rows"]] == labels
    assert saved["paper"]["ratio"] == pytest.approx(PAPER["ratio"])
    assert (tmp_path / "msa_hist.png").stat().st_size > 0
    text = (tmp_path / "msa_table.md").read_text()
    assert "equal-variance control" in text and "rest off / on" in text
    for row in res["rows"]:
        assert np.isfinite(row["planned_msa_mean"]) and row["planned_msa_mean"] > 0
        assert row["rest_none_over_auto"] > 0
        # Without a context, mean draws one trajectory: no spread at all, not rounding noise.
        no_spread = row["mode"] == "mean" and not res["has_context"]
        assert (row["diversity_m"] == 0.0) if no_spread else (row["diversity_m"] > 0)
    rows = {r["mode"]: r for r in res["rows"]}
    # writhe-mean removes the writhe's spread: never more diverse than the baseline; mean
    # removes all of it.
    assert rows["writhe-mean"]["diversity_m"] < rows["baseline"]["diversity_m"]
    assert rows["mean"]["planned_msa_mean"] < rows["baseline"]["planned_msa_mean"]


def test_effect_and_rest_columns_are_the_ratios_of_the_rows():
    res = msa_table("table-touch", samples=80, seed=2, betas=(0.25,), progress=False)
    rows = {r["mode"]: r for r in res["rows"]}
    assert [e["mode"] for e in res["effects"]] == ["writhe", "writhe-mean", "tempered(0.25)"]
    for e in res["effects"]:
        mode = rows[e["mode"]]
        for key in ("control", "equal_variance"):
            ctrl = rows[e[key]]
            assert e[f"{key}_msa_ratio"] == pytest.approx(
                ctrl["planned_msa_mean"] / mode["planned_msa_mean"])
            assert e[f"{key}_diversity_ratio"] == pytest.approx(
                ctrl["diversity_m"] / mode["diversity_m"])
            assert e[f"{key}_msa_ratio_se"] > 0
    for r in rows.values():
        assert r["rest_none_over_auto"] == pytest.approx(
            r["planned_msa_mean_rest_none"] / r["planned_msa_mean_rest_auto"])
        assert r["planned_msa_mean_rest_auto"] == pytest.approx(r["planned_msa_mean"])
    # The same table with rest off: its rows are the other side of the column.
    off = msa_table("table-touch", samples=80, seed=2, betas=(0.25,), rest="none",
                    progress=False)
    for r in off["rows"]:
        if r["mode"] in rows:
            assert r["planned_msa_mean"] == pytest.approx(
                rows[r["mode"]]["planned_msa_mean_rest_none"])


def test_msa_table_is_reproducible():
    a = msa_table("table-touch", samples=40, seed=3, betas=(), progress=False)
    b = msa_table("table-touch", samples=40, seed=3, betas=(), progress=False)
    assert a["rows"] == b["rows"] and a["effects"] == b["effects"]


def test_bad_settings_are_refused():
    with pytest.raises(ScenarioInputError, match="execute_k"):
        msa_table("feeding", samples=5, execute_k=6)
    with pytest.raises(ScenarioInputError, match="rest"):
        msa_table("feeding", samples=5, rest="sometimes")


def test_writhe_mode_is_the_baseline_in_disguise():
    """docs/design.md, Sampling modes: sampling w then omega gives the law of omega ~ p(omega|s)."""
    res = msa_table("feeding", samples=1500, seed=2, betas=(), progress=False)
    rows = {r["mode"]: r for r in res["rows"]}
    se = rows["baseline"]["planned_msa_std"] / np.sqrt(1500)
    assert abs(rows["writhe"]["planned_msa_mean"] - rows["baseline"]["planned_msa_mean"]) < 6 * se


@pytest.mark.slow
def test_msa_table_executes_plans_of_every_mode():
    res = msa_table("table-touch", samples=20, execute_k=1, seed=0, betas=(), progress=False)
    for row in res["rows"]:
        assert row["executed_n"] == 1 and row["executed_ok"] == 1, row
        assert row["tracking_rms_mm_mean"] < 2.0
        # The arm adds its own acceleration on top of the plan's, never removes most of it.
        assert row["executed_over_planned"] > 0.5
    assert "simulated Franka Panda" in res["execution"]["label"]
    assert "executed" in to_markdown(res).lower()


@pytest.mark.slow
def test_executed_rows_do_not_depend_on_the_number_of_jobs():
    model, _ = fit_table_model(get_scenario("handwriting"), 0, "auto")
    specs = mode_specs((), model.writhe_explained_)[:2]  # baseline and mean
    planned = planned_table(model, None, 2, specs, 0)
    settings = ExecutorSettings(plots=False, measurement_noise_std=1e-6)
    one, two = (executed_table(planned, 2, 0, jobs, "joblib", settings, progress=False)
                for jobs in (1, 2))
    # Which chain shaper -> QP ran (``reference``) depends on the process (one job runs in this
    # one, beside the progress bar's thread), not the results, which are the same bit for bit.
    def results(summaries):
        return [{k: v for k, v in without_timing(s).items() if k != "reference"}
                for s in summaries]

    for lab in planned:
        assert results(one[lab]) == results(two[lab])
        assert {s["reference"]["kind"] for s in one[lab] + two[lab]} <= {"batched", "pipelined"}
    # Each plan has its own seed: the noise differs between rollouts.
    seeds = [s["seed"] for runs in one.values() for s in runs]
    assert len(set(seeds)) == len(seeds)


def test_an_interrupted_execution_ends_the_command_as_interrupted(tmp_path, monkeypatch,
                                                                   capsys):
    """run_batch after SIGINT: the braked runs say ``interrupted``; the table is not written
    with them as results, and the command exits 1 (scenarios.cli.contract)."""
    import importlib

    from scenarios.batch.runner import BatchInterrupted, run_batch
    from scenarios.cli.app import main

    def interrupted_batch(plans, settings, **kwargs):
        # The first plan executed; SIGINT braked the second, and the rest never started.
        first = run_batch(plans[:1], settings[:1], **kwargs)
        return first + [{**first[0], "status": "interrupted"}] * (len(plans) - 1)

    module = importlib.import_module("scenarios.experiments.msa_table")  # not the function
    monkeypatch.setattr(module, "run_batch", interrupted_batch)
    with pytest.raises(BatchInterrupted, match="interrupted"):
        msa_table("table-touch", samples=20, execute_k=1, seed=0, betas=(), progress=False)
    out = tmp_path / "msa"
    code = main(["msa-table", "--scenario", "table-touch", "--samples", "20", "--execute", "1",
                 "--betas", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "interrupted" in err and "Traceback" not in err
    assert not (out / "table-touch" / "msa_table.json").exists()
