"""Controller tuning: the search space's mapping, the told objectives and the Pareto front.

The study runs a few trials on a plan of 0.7 s; its front is checked against a brute-force
non-dominated filter and the told objectives against a direct execution of the same settings.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pytest
from PIL import Image

from controllers.panda import PandaModel
from controllers.settings import IKSettings
from executor.execution import execute
from executor.plan import circle_plan, load_plan
from executor.settings import ExecutorSettings
from scenarios.cli.app import main as scenarios_main
from scenarios.errors import ScenarioInputError
from scenarios.experiments.tuning.report import report
from scenarios.experiments.tuning.space import (
    SEARCH_SPACE,
    default_params,
    settings_from_params,
    tuning_settings,
)
from scenarios.experiments.tuning.study import (
    MAX_TRACKING_RMS_MM,
    OBJECTIVES,
    make_sampler,
    open_study,
    redacted,
    tell_summary,
    tune,
)

ROOT = Path(__file__).resolve().parents[2]
BASE = tuning_settings(seed=0, settle_s=0.1)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plan") / "short.csv"
    circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2).to_csv(path)
    return path


@pytest.fixture(scope="module")
def cli_run(plan_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    code = scenarios_main(["tune", "--trials", "4", "--plan", str(plan_file), "--out", str(out),
                           "--seed", "0", "--no-progress"])
    return code, out


def _params(**values):
    params = {k.name: k.low for k in SEARCH_SPACE}
    params.update(values)
    return params


def test_params_map_onto_executor_and_ik_settings():
    params = _params(**{"ik.position_gain": 50.0, "ik.posture_weight": 0.01, "kp": 400.0,
                        "damping_ratio": 0.7, "cartesian_a_max": 2.0})
    s = settings_from_params(params, BASE)
    expected = ExecutorSettings(
        seed=0, plant="panda", settle_s=0.1, time_scaling=False, plots=False, kp=400.0,
        kd=2 * 0.7 * 20.0,
        cartesian_v_max=0.15, cartesian_a_max=2.0, cartesian_j_max=5.0,
        ik={"position_gain": 50.0, "orientation_gain": 5.0, "damping": 1e-8,
            "posture_weight": 0.01})
    assert s.kd == pytest.approx(28.0)
    assert dataclasses.replace(s, kd=expected.kd) == expected


def test_default_params_are_the_executor_defaults():
    params = default_params(ExecutorSettings())
    s = settings_from_params(params, ExecutorSettings())
    defaults, ik = ExecutorSettings(), IKSettings()
    assert s.kp == defaults.kp and s.kd == pytest.approx(defaults.kd)
    for name, value in s.ik.items():
        assert value == getattr(ik, name), name
    lim = PandaModel().limits
    assert (s.cartesian_v_max, s.cartesian_a_max, s.cartesian_j_max) == (
        lim.cartesian_v_max, lim.cartesian_a_max, lim.cartesian_j_max)
    for knob in SEARCH_SPACE:
        assert knob.low <= params[knob.name] <= knob.high, knob.name


@pytest.mark.parametrize("corner", ["low", "high"])
def test_every_corner_of_the_search_space_is_valid(corner):
    s = settings_from_params({k.name: getattr(k, corner) for k in SEARCH_SPACE}, BASE)
    IKSettings(dt=1.0 / s.rate_hz, **s.ik)  # raises on an invalid combination


def test_incomplete_or_unknown_params_are_rejected():
    params = _params()
    del params["kp"]
    with pytest.raises(ScenarioInputError, match=r"missing \['kp'\]"):
        settings_from_params(params, BASE)
    with pytest.raises(ScenarioInputError, match=r"unknown \['gain'\]"):
        settings_from_params(_params(gain=1.0), BASE)


def test_summaries_are_told_with_constraints():
    study = optuna.create_study(directions=["minimize"] * 2)
    cases = [
        ({"status": "ok", "tracking_rms_mm": 1.0, "executed_msa": 2.0,
          "n_limit_violations": 0}, "COMPLETE", {"fault": 0.0, "limit_violations": 0.0}),
        ({"status": "ok", "tracking_rms_mm": 0.5, "executed_msa": 1.0,
          "n_limit_violations": 3}, "COMPLETE", {"fault": 0.0, "limit_violations": 3.0}),
        ({"status": "shaping_error", "message": "ruckig", "tracking_rms_mm": 0.1,
          "executed_msa": 0.1, "n_limit_violations": 0}, "COMPLETE",
         {"fault": 1.0, "limit_violations": 0.0}),
        ({"status": "unreachable", "message": "far", "tracking_rms_mm": None,
          "executed_msa": None}, "FAIL", {}),
        # An arm that skipped the motion: smooth, but off the plan. Pruned.
        ({"status": "deviated", "message": "shaping limited", "tracking_rms_mm": 60.0,
          "executed_msa": 1e-7, "n_limit_violations": 0}, "FAIL", {}),
        ({"status": "ok", "tracking_rms_mm": MAX_TRACKING_RMS_MM * 1.01, "executed_msa": 1e-7,
          "n_limit_violations": 0}, "FAIL", {}),
        ({"status": "interrupted", "message": "SIGINT", "tracking_rms_mm": 0.1,
          "executed_msa": 0.1, "n_limit_violations": 0}, "FAIL", {}),
    ]
    for summary, state, constraints in cases:
        trial = study.ask()
        trial.suggest_float("x", 0, 1)
        tell_summary(study, trial, summary)
        frozen = study.trials[-1]
        assert frozen.state.name == state
        assert frozen.constraints == constraints
        assert frozen.user_attrs["status"] == summary["status"]
    assert [("pruned" in t.user_attrs) for t in study.trials[-3:]] == [True, True, False]
    assert study.user_attrs["interrupted_trials"] == [study.trials[-1].number]
    # Only the first trial is feasible, so it alone is the front although others dominate it.
    assert [t.number for t in study.best_trials] == [0]


def _brute_force_front(trials):
    feasible = [t for t in trials if t.state.name == "COMPLETE"
                and all(v <= 0 for v in t.constraints.values())]
    front = []
    for t in feasible:
        v = np.array(t.values)
        dominated = any(np.all(np.array(u.values) <= v) and np.any(np.array(u.values) < v)
                        for u in feasible)
        if not dominated:
            front.append(t.number)
    return sorted(front)


def test_cli_writes_the_pareto_front(cli_run):
    code, out = cli_run
    assert code == 0
    content = json.loads((out / "pareto.json").read_text())
    study = optuna.load_study(study_name="controller", storage=f"sqlite:///{out / 'study.db'}")
    assert content["n_trials"] == len(study.trials) == 4
    assert content["objectives"] == list(OBJECTIVES)
    front = content["pareto_front"]
    assert front and sorted(e["trial"] for e in front) == _brute_force_front(study.trials)
    by_number = {t.number: t for t in study.trials}
    for entry in front:
        trial = by_number[entry["trial"]]
        assert [entry[k] for k in OBJECTIVES] == trial.values
        assert entry["params"] == trial.params
    assert [e["tracking_rms_mm"] for e in front] == sorted(e["tracking_rms_mm"] for e in front)
    # Every trial of the front followed the plan: tracking RMS against the plan within bound.
    assert all(e["tracking_rms_mm"] <= content["max_tracking_rms_mm"] == MAX_TRACKING_RMS_MM
               for e in front)
    with Image.open(out / "pareto.png") as png:
        assert png.format == "PNG" and min(png.size) > 100


def test_defaults_are_the_first_trial_and_their_objectives_are_the_executors(cli_run, plan_file):
    _, out = cli_run
    content = json.loads((out / "pareto.json").read_text())
    defaults = content["defaults"]
    assert defaults["trial"] == 0 and defaults["params"] == default_params(tuning_settings(0))
    # The told objectives are what the executor measures for those settings, run directly.
    settings = settings_from_params(defaults["params"], tuning_settings(0))
    summary = execute(load_plan(plan_file), settings).summary
    assert summary["status"] == defaults["user_attrs"]["status"] == "ok"
    assert [summary[k] for k in OBJECTIVES] == [defaults[k] for k in OBJECTIVES]


@pytest.mark.slow
def test_a_shared_storage_resumes_the_study(cli_run, plan_file):
    _, out = cli_run
    assert scenarios_main(["tune", "--trials", "1", "--plan", str(plan_file), "--out", str(out),
                           "--seed", "5", "--no-progress"]) == 0
    study = optuna.load_study(study_name="controller", storage=f"sqlite:///{out / 'study.db'}")
    assert len(study.trials) == 5
    assert sum(bool(t.user_attrs.get("defaults")) for t in study.trials) == 1


@pytest.mark.slow
def test_the_seed_fixes_the_proposals(plan_file, tmp_path):
    plan = load_plan(plan_file)
    storage = f"sqlite:///{tmp_path / 'seeded.db'}"
    studies = [tune(plan, 3, storage, name, seed=11, base=BASE, backend="serial",
                    progress=False) for name in ("first", "second")]
    params = [[t.params for t in s.trials] for s in studies]
    assert params[0] == params[1]
    assert params[0][1] != params[0][2]  # the sampler's own proposals, not the defaults twice
    other = tune(plan, 2, storage, "third", seed=12, base=BASE, backend="serial",
                 progress=False)
    assert other.trials[1].params != params[0][1]
    for t in studies[0].trials:
        assert t.values is None or all(math.isfinite(v) for v in t.values)


def test_a_resumed_study_proposes_no_parameters_twice(plan_file, tmp_path):
    plan = load_plan(plan_file)
    storage = f"sqlite:///{tmp_path / 'resumed.db'}"
    for _ in range(3):  # three sessions with the same seed: defaults, then 1 + 1 + 1 proposals
        study = tune(plan, 2 if _ == 0 else 1, storage, "resumed", seed=3, base=BASE,
                     backend="serial", progress=False)
    proposals = [tuple(sorted(t.params.items())) for t in study.trials]
    assert len(proposals) == 4 and len(set(proposals)) == 4


def test_trials_a_killed_process_left_running_are_failed_on_resume(plan_file, tmp_path):
    storage = f"sqlite:///{tmp_path / 'killed.db'}"
    open_study(storage, "killed", make_sampler("tpe", 0))
    # A process asks for a trial as tune() does, then dies by SIGKILL mid-trial.
    code = (
        "import os, signal, socket, optuna\n"
        f"study = optuna.load_study(study_name='killed', storage={storage!r})\n"
        "trial = study.ask()\n"
        "trial.set_user_attr('host', socket.gethostname())\n"
        "trial.set_user_attr('pid', os.getpid())\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n")
    died = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert died.returncode == -signal.SIGKILL
    left = optuna.load_study(study_name="killed", storage=storage).trials
    assert [t.state.name for t in left] == ["RUNNING"]
    study = tune(load_plan(plan_file), 1, storage, "killed", seed=0, base=BASE,
                 backend="serial", progress=False)
    assert study.trials[0].state.name == "FAIL"
    assert study.user_attrs["interrupted_trials"] == [0]
    content = report(study, tmp_path / "report")
    assert content["interrupted_trials"] == [0]
    assert json.loads((tmp_path / "report" / "pareto.json").read_text())[
        "interrupted_trials"] == [0]


def test_bad_tuning_input(plan_file, tmp_path):
    plan = load_plan(plan_file)
    storage = f"sqlite:///{tmp_path / 'bad.db'}"
    with pytest.raises(ScenarioInputError, match="n_trials"):
        tune(plan, 0, storage)
    with pytest.raises(ScenarioInputError, match="Plan"):
        tune(str(plan_file), 1, storage)
    with pytest.raises(ScenarioInputError, match="sampler"):
        make_sampler("random", 0)
    with pytest.raises(ScenarioInputError, match="storage|study"):
        open_study("nosuchdb://nowhere", "x", make_sampler("tpe", 0))
    assert scenarios_main(["tune", "--trials", "0", "--plan", str(plan_file),
                           "--out", str(tmp_path)]) == 2
    assert scenarios_main(["tune", "--plan", str(tmp_path / "none.csv"),
                           "--out", str(tmp_path)]) == 2


def test_nsga2_sampler_runs_a_study(plan_file, tmp_path):
    study = tune(load_plan(plan_file), 2, f"sqlite:///{tmp_path / 'nsga.db'}", seed=0,
                 sampler="nsga2", base=dataclasses.replace(BASE, seed=1), backend="serial",
                 progress=False)
    assert len(study.trials) == 2
    assert isinstance(study.sampler, optuna.samplers.NSGAIISampler)


def test_storage_passwords_are_masked_in_messages():
    assert redacted("postgresql://tuner:s3cret@db.example/optuna") == (
        "postgresql://tuner:***@db.example/optuna")
    assert redacted("sqlite:///runs/tune/study.db") == "sqlite:///runs/tune/study.db"


@pytest.mark.xdist_group("processes")  # see tests/conftest.py
def test_sigint_fails_the_running_trial_writes_the_report_and_exits_1(tmp_path):
    # A plan long enough (20 s, seconds of computing) that the first trial is still running
    # a second after the study was created.
    plan = tmp_path / "long.csv"
    circle_plan(frequency_hz=0.25, turns=5.0, ease_s=0.5).to_csv(plan)
    out = tmp_path / "tune"
    proc = subprocess.Popen([sys.executable, "-m", "scenarios", "tune", "--trials", "3",
                             "--plan", str(plan), "--out", str(out), "--no-progress"],
                            cwd=ROOT, env={**os.environ, "MPLBACKEND": "Agg"},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not _running_trials(out / "study.db"):  # the first trial is asked for and executing
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "Traceback" not in err, err
    assert "interrupted" in err
    content = json.loads((out / "pareto.json").read_text())
    assert content["interrupted_trials"] == [0] and content["n_trials"] == 1


def _running_trials(db: Path) -> list[int]:
    """The running trials' numbers, read from the study's database opened read-only: loading
    the study would write to it (optuna stamps its schema version), which raced with the
    process creating it (a unique-constraint error, seen in a full-suite run)."""
    if not db.exists():
        return []
    try:
        with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True,
                                                timeout=1.0)) as con:
            rows = con.execute("SELECT number FROM trials WHERE state = 'RUNNING'").fetchall()
    except sqlite3.Error:  # not created yet, or its tables being created
        return []
    return [number for (number,) in rows]


def test_sigint_between_ask_and_execution_still_fails_the_trial_and_keeps_the_study(
        plan_file, tmp_path, monkeypatch):
    """A SIGINT that lands before the trial's execution (asking the sampler, preparing the
    batch) is not left to the command line's catch-all: the trial is failed as interrupted,
    the study says it was interrupted, and the caller writes the report."""
    import scenarios.experiments.tuning.study as study_module

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(study_module, "run_batch", interrupted)
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    study = tune(load_plan(plan_file), 3, storage, "controller", seed=0, base=BASE,
                 progress=False)
    assert study.user_attrs[study_module.LAST_SESSION_INTERRUPTED] is True
    assert study.user_attrs["interrupted_trials"] == [0]
    assert [t.state for t in study.trials] == [optuna.trial.TrialState.FAIL]
    content = report(study, tmp_path / "report")
    assert content["interrupted_trials"] == [0] and content["n_failed"] == 1
