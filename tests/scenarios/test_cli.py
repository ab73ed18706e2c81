"""The command lines: ``python -m scenarios COMMAND`` and ``python -m executor run SCENARIO``.

Every command keeps one contract (scenarios/cli/contract.py): ``--help`` states the exit
statuses; a bad option value or input the library refuses is one line on stderr with exit
status 2, never a traceback; a batch in which an arm stopped on a fault exits 1. Each command
also runs once on a small input.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from executor import cli as executor_cli
from executor.execution import execute
from executor.plan import Plan, circle_plan
from executor.settings import ExecutorSettings
from scenarios.batch.runner import spawned_seed
from scenarios.cli.app import COMMANDS, build_parser, main
from scenarios.cli.executor_run import add_run_parser
from scenarios.demos.files import load_demos
from scenarios.tasks.registry import get_scenario

ROOT = Path(__file__).resolve().parents[2]
COMMAND_NAMES = ("msa-table", "reps", "targeting", "quickstart", "tune", "batch", "render",
                 "figures", "demos")


@pytest.fixture(scope="module")
def plan_files(tmp_path_factory) -> list[str]:
    """A quarter circle the arm tracks, and a plan whose first point is out of reach."""
    folder = tmp_path_factory.mktemp("plans")
    ok = circle_plan(center=(0.45, 0.0, 0.45), frequency_hz=1.0, turns=0.25, ease_s=0.1)
    far = Plan(np.array([0.0, 0.2]), np.array([[2.0, 0.0, 0.5], [2.0, 0.1, 0.5]]),
               source="unreachable plan")
    files = []
    for name, plan in (("ok.csv", ok), ("far.csv", far)):
        plan.to_csv(folder / name)
        files.append(str(folder / name))
    return files


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    plan = circle_plan(center=(0.45, 0.0, 0.45), radius=0.1, frequency_hz=1.0, turns=0.25,
                       ease_s=0.1)
    assert execute(plan, ExecutorSettings(settle_s=0.05, plots=False), out).ok
    return out


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines()
             if line.strip() and not line.startswith("pybullet build time")]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "error:" in lines[0]
    return lines[0]


# -- the contract, on every command -------------------------------------------------------------


def test_every_command_is_registered_once_and_states_the_exit_statuses(capsys):
    names = build_parser()._subparsers._group_actions[0].choices
    assert tuple(names) == COMMAND_NAMES and len(COMMANDS) == len(COMMAND_NAMES)
    for name in COMMAND_NAMES:
        assert main([name, "--help"]) == 0
        help_text = " ".join(capsys.readouterr().out.split())
        assert "Exit status: 0 ok; 1 an arm stopped on a fault" in help_text, name
        assert "2 bad input" in help_text, name


@pytest.mark.parametrize(("argv", "names"), [
    (["msa-table", "--samples", "1"], "--samples"),
    (["msa-table", "--betas", "1.5"], "--betas"),
    (["msa-table", "--seed", "-1"], "--seed"),
    (["reps", "--epsilon", "0"], "--epsilon"),
    (["reps", "--samples", "many"], "--samples"),
    (["reps", "--modes", "writhe-sideways"], "--modes"),
    (["msa-table", "--rest", "sometimes"], "--rest"),
    (["targeting", "--scenario", "cooking"], "--scenario"),
    (["targeting", "--levels", "nan"], "--levels"),
    (["quickstart", "--seed", "1.5"], "--seed"),
    (["tune", "--trials", "0"], "--trials"),
    (["tune", "--noise", "nan"], "--noise"),
    (["batch", "PLAN", "--out", "OUT", "--jobs", "0"], "--jobs"),
    (["render", "RUN", "--fps", "-5"], "--fps"),
    (["figures", "--n-demos", "0"], "--n-demos"),
    (["figures", "--scenario", "cooking"], "--scenario"),
    (["cooking"], "COMMAND"),
    ([], "COMMAND"),
])
def test_a_bad_option_value_is_one_line_and_exit_status_2(argv, names, capsys, tmp_path):
    argv = [str(tmp_path) if a in ("PLAN", "OUT", "RUN") else a for a in argv]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert names in _one_error_line(captured.err)


def test_input_the_library_refuses_is_one_line_and_exit_status_2(tmp_path, capsys):
    for argv in (["render", str(tmp_path / "missing")],
                 ["render", str(tmp_path), "--fps", "500"],
                 ["batch", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "out")],
                 ["msa-table", "--samples", "5", "--execute", "6", "--out", str(tmp_path)],
                 ["targeting", "--levels", "1", "2", "--out", str(tmp_path)],
                 ["reps", "--scenario", "handwriting", "--modes", "context-space", "--out",
                  str(tmp_path)],
                 ["tune", "--plan", str(tmp_path / "none.csv"), "--out", str(tmp_path)]):
        assert main(argv) == 2, argv
        _one_error_line(capsys.readouterr().err)


def test_the_module_entry_point_keeps_the_contract():
    """The real process: exit status 2 and one line, no traceback, for a bad value."""
    proc = subprocess.run([sys.executable, "-m", "scenarios", "quickstart", "--seed", "-3"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert "a seed is an integer >= 0" in _one_error_line(proc.stderr)


# -- each command once ----------------------------------------------------------------------


def test_msa_table_command_prints_the_table_as_json(tmp_path, capsys):
    assert main(["msa-table", "--scenario", "shaking", "--samples", "20", "--betas",
                 "--out", str(tmp_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    labels = [r["mode"] for r in result["rows"]]
    assert labels[:2] == ["baseline", "mean"] and labels[-2:] == ["writhe", "writhe-mean"]
    assert labels[2].startswith("shrunk(")  # writhe-mean's equal-variance control
    assert [e["mode"] for e in result["effects"]] == ["writhe", "writhe-mean"]
    assert (tmp_path / "shaking" / "msa_table.md").is_file()


def test_targeting_command_writes_its_outputs(tmp_path, capsys):
    assert main(["targeting", "--scenario", "handwriting", "--samples", "8", "--levels", "-1",
                 "0", "1", "--perturb-contexts", "2", "--out", str(tmp_path)]) == 0
    assert "Perturb" in capsys.readouterr().out
    for name in ("targeting.json", "targeting.md", "targeting.png"):
        assert (tmp_path / name).is_file(), name


def test_reps_command_writes_its_outputs(tmp_path, capsys):
    assert main(["reps", "--modes", "baseline", "--updates", "1", "--samples", "4",
                 "--repetitions", "1", "--out", str(tmp_path)]) == 0
    assert "REPS, feeding" in capsys.readouterr().out
    for name in ("reps.json", "reps.md", "reps_curves.png"):
        assert (tmp_path / name).is_file(), name


def test_quickstart_command_prints_the_report(tmp_path, capsys):
    assert main(["quickstart", "--out", str(tmp_path), "--seed", "0"]) == 0
    out = capsys.readouterr().out
    assert "mean_trajectory_writhe_vs_axis" in out and str(tmp_path) in out
    assert json.loads((tmp_path / "report.json").read_text())["n_demos"] == 20


def test_figures_command_writes_the_model_figures(tmp_path, capsys):
    assert main(["figures", "--out", str(tmp_path), "--n-demos", "12"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["figures"]) == {"demos", "radius_filtration", "segments",
                                      "perturbations", "samples"}
    for path in result["figures"].values():
        with Image.open(path) as im:
            assert im.size[0] > 300 and im.size[1] > 200


def test_demos_command_writes_a_folder_load_demos_reads(tmp_path, capsys):
    out = tmp_path / "demos"
    assert main(["demos", "--scenario", "table-touch", "--n-demos", "5", "--seed", "2",
                 "--out", str(out)]) == 0
    assert "python -m executor run" in capsys.readouterr().out
    demos = load_demos(out)
    expected = get_scenario("table-touch").demos(5, np.random.default_rng(2))
    assert demos.context_names == expected.context_names
    np.testing.assert_array_equal(demos.contexts, expected.contexts)
    np.testing.assert_array_equal(demos.positions[3], expected.positions[3])
    assert main(["demos", "--scenario", "shaking", "--out", str(out)]) == 2
    assert "already holds demonstration files" in _one_error_line(capsys.readouterr().err)


def test_render_command_writes_a_gif(run_dir, tmp_path, capsys):
    out = tmp_path / "cli.gif"
    assert main(["render", str(run_dir), "--out", str(out), "--fps", "5", "--width", "64",
                 "--height", "48"]) == 0
    with Image.open(out) as im:
        assert im.size == (64, 48) and im.n_frames > 1
    assert "frames" in capsys.readouterr().out


def test_batch_command_writes_the_summary_table_and_exits_1_on_a_fault(tmp_path, plan_files,
                                                                        capsys):
    out = tmp_path / "out"
    code = main(["batch", *plan_files, "--jobs", "1", "--backend", "serial", "--out", str(out),
                 "--no-progress", "--seed", "3"])
    assert code == 1  # one plan stopped on a fault
    table = pd.read_parquet(out / "batch.parquet")
    assert list(table["status"]) == ["ok", "unreachable"]
    assert list(table["plan.source"]) == plan_files
    assert list(table["seed"]) == [spawned_seed(3, 0), spawned_seed(3, 1)]
    csv = pd.read_csv(out / "batch.csv")
    assert list(csv.columns) == list(table.columns)
    np.testing.assert_allclose(csv["executed_msa"], table["executed_msa"])
    assert (out / "run_0000" / "log.parquet").is_file()
    assert "unreachable" in capsys.readouterr().out
    assert main(["batch", plan_files[0], "--backend", "serial", "--out", str(out),
                 "--no-progress"]) == 0


@pytest.mark.slow
def test_batch_command_in_its_own_process_runs_in_worker_processes(tmp_path, plan_files):
    """``python -m scenarios batch`` in a process of its own: its workers find the function they
    execute (the plans fault at once: only the machinery is timed)."""
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "scenarios", "batch", plan_files[1],
                           plan_files[1], "--jobs", "2", "--backend", "joblib", "--out",
                           str(out), "--no-progress"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    table = pd.read_csv(out / "batch.csv")
    assert list(table["status"]) == ["unreachable", "unreachable"], table["message"].tolist()


# -- python -m executor run -----------------------------------------------------------------


@pytest.mark.slow
def test_executor_run_writes_the_folder_and_model_figures(tmp_path, capsys):
    code = executor_cli.main(["run", "table-touch", "--out", str(tmp_path), "--seed", "1",
                              "--plant", "ideal"],
                             extra_commands=[add_run_parser])
    assert code == 0
    assert "status ok" in capsys.readouterr().out
    for name in ("summary.json", "log.parquet", "plan.csv", "scenario.json", "model.npz",
                 "model/segments.png", "model/samples.png", "path3d.png"):
        assert (tmp_path / name).exists(), name


def test_executor_run_refuses_a_bad_context_in_one_line(capsys):
    code = executor_cli.main(["run", "feeding", "--context", "1", "2"],
                             extra_commands=[add_run_parser])
    assert code == 2
    assert "takes 6 context values" in _one_error_line(capsys.readouterr().err)


def test_a_plan_at_the_acceleration_budget_tracks_on_the_panda_plant(tmp_path, capsys):
    """The sampled table-touch plan of seed 3 is time-scaled to 0.8 of the joint acceleration
    limits; the unmodelled friction asks for more than the other 20 %. With the compensation
    outside the clip (docs/design.md, "Executor: gains for the realistic plant") it tracks
    within the plausible band with no limit violation; the controller without it ended
    `unreachable` with 16 acceleration violations."""
    code = executor_cli.main(["run", "table-touch", "--mode", "writhe-mean", "--seed", "3",
                              "--out", str(tmp_path), "--no-plots"],
                             extra_commands=[add_run_parser])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert code == 0 and summary["status"] == "ok", summary.get("message")
    assert summary["plant"]["name"] == "panda" and not summary["settings"]["friction_feedforward"]
    assert summary["n_limit_violations"] == 0, summary["limit_violations"]
    assert 0.02 <= summary["tracking_rms_mm"] <= 2.0
    assert summary["orientation_max_deg"] < 5.0


# -- the plant of the commands that execute plans ---------------------------------------------


@pytest.fixture
def executed_plants(monkeypatch):
    """The plant of every run the batch runner executes (the plant's own description, from the
    run's summary), whichever experiment calls it."""
    # By module: the package exports functions of the same names.
    msa_module = importlib.import_module("scenarios.experiments.msa_table")
    rollouts_module = importlib.import_module("scenarios.experiments.rollouts")
    seen: list[str] = []

    def spying(real):
        def run_batch(*args, **kwargs):
            summaries = real(*args, **kwargs)
            seen.extend(s["plant"]["name"] for s in summaries)
            return summaries
        return run_batch

    monkeypatch.setattr(msa_module, "run_batch", spying(msa_module.run_batch))
    monkeypatch.setattr(rollouts_module, "run_batch", spying(rollouts_module.run_batch))
    return seen


@pytest.mark.parametrize("plant", ["panda", "ideal"])
def test_reps_and_msa_table_execute_on_the_plant_asked_for(plant, executed_plants, tmp_path,
                                                           capsys):
    """Default panda, as ``executor run``; the provenance line names the plant and its gains."""
    option = [] if plant == "panda" else ["--plant", plant]
    assert main(["reps", "--modes", "baseline", "--updates", "0", "--samples", "2",
                 "--repetitions", "1", "--execute", "--out", str(tmp_path / "reps"),
                 *option]) == 0
    reps = json.loads((tmp_path / "reps" / "reps.json").read_text())
    assert main(["msa-table", "--scenario", "shaking", "--samples", "2", "--execute", "1",
                 "--betas", "--out", str(tmp_path / "msa"), "--json", *option]) == 0
    capsys.readouterr()
    msa = json.loads((tmp_path / "msa" / "shaking" / "msa_table.json").read_text())
    assert len(executed_plants) == 2 + 5 and set(executed_plants) == {plant}
    gains = {"panda": "kp 2500, kd 100", "ideal": "kp 900, kd 60"}[plant]
    for result in (reps, msa):
        assert result["execution"]["settings"]["plant"] == plant
        assert f"plant {plant} (" in result["execution"]["label"]
        assert gains in result["execution"]["label"]
    assert f"plant {plant} (" in (tmp_path / "reps" / "reps.md").read_text()


def test_batch_and_tune_take_the_plant_options(tmp_path, plan_files, capsys):
    out = tmp_path / "out"
    assert main(["batch", plan_files[0], "--backend", "serial", "--out", str(out),
                 "--no-progress", "--plant", "panda", "--mismatch", "0.1"]) == 0
    table = pd.read_parquet(out / "batch.parquet")
    assert list(table["plant.name"]) == ["panda"] and list(table["plant.mismatch"]) == [0.1]
    assert main(["batch", plan_files[0], "--backend", "serial", "--out", str(out),
                 "--no-progress", "--plant", "ideal"]) == 0
    assert list(pd.read_parquet(out / "batch.parquet")["plant.name"]) == ["ideal"]
    code, err = None, ""
    try:
        code = main(["batch", plan_files[0], "--out", str(out), "--mismatch", "-1"])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and "--mismatch" in err and "Traceback" not in err
    tune_parser = build_parser()
    args = tune_parser.parse_args(["tune", "--plant", "ideal", "--mismatch", "0.2"])
    assert (args.plant, args.mismatch) == ("ideal", 0.2)
    assert tune_parser.parse_args(["tune"]).plant == "panda"


@pytest.mark.parametrize("name", ["feeding", "shaking", "handwriting"])
def test_the_shipped_scenario_plans_are_what_their_recipe_makes(name, tmp_path, capsys):
    """plans/README.md's recipe for the plans ``executor.plant_study`` runs per scenario."""
    assert executor_cli.main(["run", name, "--mode", "writhe-mean", "--seed", "0", "--out",
                              str(tmp_path), "--no-plots", "--plant", "ideal"],
                             extra_commands=[add_run_parser]) == 0
    capsys.readouterr()
    made = pd.read_csv(tmp_path / "plan.csv")
    shipped = pd.read_csv(ROOT / "plans" / f"{name}.csv")
    assert list(made.columns) == list(shipped.columns) == ["t", "x", "y", "z"]
    np.testing.assert_allclose(made.to_numpy(), shipped.to_numpy(), rtol=0, atol=1e-12)
