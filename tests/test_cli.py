"""The command line: one exit-status contract (0 ok, 1 stopped, 2 bad input), no tracebacks."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import pandas as pd
import pytest

from executor import cli
from executor.errors import PlanError
from executor.runfolder import staging_path
from tests.executor_helpers import CIRCLE, ROOT, STOP_RATIOS, tiny_plan
from tests.process_helpers import without_other_threads


def run_main(argv, capsys, extra=()):
    """Exit status of ``cli.main(argv)`` (argparse's SystemExit included) and its output."""
    try:
        code = cli.main(argv, extra_commands=extra)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_help_documents_every_option_and_the_exit_statuses(capsys):
    code, text, _ = run_main(["track", "--help"], capsys)
    assert code == 0
    for option in ("--out", "--overwrite", "--solver", "--rate", "--seed", "--gui",
                   "--no-plots", "--settle", "--max-tracking-error", "--max-deviation",
                   "--max-duration", "--no-time-scaling", "--cartesian-scaling-only", "--noise",
                   "--scene", "--no-reference-worker"):
        assert option in text
    flat = " ".join(text.split())
    assert "Exit status: 0 ok; 1 the arm stopped" in flat and "2 bad input" in flat
    code, text, _ = run_main(["--help"], capsys)
    assert code == 0 and "2 bad input" in " ".join(text.split())


@pytest.fixture(scope="module")
def days_long_plan(tmp_path_factory):
    path = tmp_path_factory.mktemp("plans") / "days.csv"
    path.write_text("t,x,y,z\n0,0.45,0,0.45\n259200,0.45,0.1,0.45\n")
    return path


@pytest.mark.parametrize("options, message", [
    (["--seed", "-1"], "--seed: must be an integer"),
    (["--seed", "1.5"], "--seed: must be an integer"),
    (["--rate", "1e6"], "--rate: must be a finite number in [100, 10000] Hz"),
    (["--rate", "nan"], "--rate: must be a finite number"),
    (["--settle", "1e7"], "--settle: must be a finite number in [0, 60] s"),
    (["--noise", "1"], "--noise: must be a finite number in [0, 0.01] rad"),
    (["--max-tracking-error", "0"], "--max-tracking-error"),
    (["--solver", "nope"], "invalid choice: 'nope'"),
])
def test_bad_option_values_are_exit_2_with_a_message(capsys, tmp_path, options, message):
    code, _, err = run_main(["track", str(CIRCLE), "--out", str(tmp_path / "run"), *options],
                            capsys)
    assert code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_bad_inputs_found_later_are_exit_2_with_a_message(capsys, tmp_path, days_long_plan):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    code, _, err = run_main(["track", str(CIRCLE), "--out", str(a_file)], capsys)
    assert code == 2 and "is a file" in err
    code, _, err = run_main(["track", str(CIRCLE), "--out", str(a_file / "below")], capsys)
    assert code == 2 and "is a file" in err
    t0 = time.perf_counter()
    code, _, err = run_main(["track", str(days_long_plan), "--out", str(tmp_path / "days")],
                            capsys)
    # At once: no per-tick work on its 2.6e8 ticks (see tests/test_settings.py for the bound).
    assert code == 2 and "max_plan_duration_s" in err and time.perf_counter() - t0 < 5.0
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z\n0,0.4,0,0.4\n0,0.4,0,0.4\n")
    code, _, err = run_main(["track", str(bad), "--out", str(tmp_path / "bad")], capsys)
    assert code == 2 and "strictly increasing" in err
    scene = tmp_path / "scene.json"
    scene.write_text("[{\"half_extents\": [0.1, 0.1]}]")
    code, _, err = run_main(["track", str(CIRCLE), "--out", str(tmp_path / "s"), "--scene",
                             str(scene)], capsys)
    assert code == 2 and "scene box" in err
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    code, _, err = run_main(["track", str(CIRCLE), "--out", str(mine)], capsys)
    assert code == 2 and "--overwrite" in err and (mine / "notes.txt").exists()
    assert "Traceback" not in err


def test_track_writes_a_run_folder(tmp_path, capsys):
    plan_path = tmp_path / "tiny.npz"
    tiny_plan().to_npz(plan_path)
    out = tmp_path / "run"
    code, text, _ = run_main(["track", str(plan_path), "--out", str(out), "--no-plots",
                              "--settle", "0.1", "--rate", "500", "--seed", "4",
                              "--cartesian-scaling-only"], capsys)
    assert code == cli.EXIT_OK
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["rate_hz"] == 500.0 and summary["seed"] == 4
    assert "status: ok" in text and "stop_joint_acc_peak_ratio" in text
    # A plan the arm cannot follow at its own timing: the arm stops, exit 1.
    fast = tmp_path / "fast.csv"
    from executor.plan import circle_plan

    circle_plan(frequency_hz=2.0, turns=1.0, ease_s=0.25).to_csv(fast)
    code, text, _ = run_main(["track", str(fast), "--out", str(tmp_path / "fast"),
                              "--no-plots", "--no-time-scaling"], capsys)
    assert code == cli.EXIT_FAULT == 1 and "status: ok" not in text


def test_no_reference_worker_runs_the_chain_in_the_loops_process(tmp_path, capsys,
                                                                monkeypatch):
    """The flag reaches the settings and the summary says which chain ran."""
    without_other_threads(monkeypatch)
    plan_path = tmp_path / "circle.csv"
    from executor.plan import circle_plan

    circle_plan(frequency_hz=1.0, turns=1.5, ease_s=0.2).to_csv(plan_path)
    kinds = {}
    for flag in ((), ("--no-reference-worker",)):
        out = tmp_path / f"run{len(flag)}"
        code, _, _ = run_main(["track", str(plan_path), "--out", str(out), "--no-plots",
                               "--plant", "ideal", "-q", *flag], capsys)
        assert code == cli.EXIT_OK
        summary = json.loads((out / "summary.json").read_text())
        assert summary["settings"]["reference_worker"] is not bool(flag)
        kinds[flag] = summary["reference"]
    assert kinds[()]["kind"] == "pipelined" and kinds[()]["worker_unavailable"] is None
    assert kinds[("--no-reference-worker",)] == {
        "kind": "batched", "batch_ticks": 64, "worker_unavailable": "reference_worker is off"}


def test_subcommands_from_outside_get_the_same_contract(capsys, tmp_path):
    class PluginError(Exception):
        pass

    def add_hello(subparsers):
        p = subparsers.add_parser("hello", help="a command registered from outside")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", default=None)
        p.add_argument("--what", default="ok")

        def func(args):
            if args.what == "input":
                raise PluginError("your input was wrong")
            if args.what == "plan":
                raise PlanError("a plan error from below")
            if args.what == "bug":
                raise KeyError("a bug")
            if args.what == "int":
                return 7
            return SimpleNamespace(status=args.what)

        p.set_defaults(func=func, input_errors=(PluginError,))
        return p

    def code_of(*argv):
        return run_main(["hello", *argv], capsys, extra=[add_hello])

    assert code_of()[0] == 0
    assert code_of("--what", "deviated")[0] == 1
    assert code_of("--what", "collision")[0] == 1
    assert code_of("--what", "int")[0] == 7
    code, _, err = code_of("--seed", "-1")
    assert code == 2 and "--seed: must be an integer" in err
    a_file = tmp_path / "f"
    a_file.write_text("x")
    assert code_of("--out", str(a_file))[0] == 2
    code, _, err = code_of("--what", "input")
    assert code == 2 and "your input was wrong" in err and "Traceback" not in err
    assert code_of("--what", "plan")[0] == 2
    code, _, err = code_of("--what", "bug")
    assert code == 3 and "Traceback" in err and "KeyError" in err
    code, text, _ = code_of("--help")
    assert code == 0 and "2 bad input" in " ".join(text.split())


@pytest.mark.slow
@pytest.mark.xdist_group("processes")  # see tests/conftest.py
def test_sigint_brakes_the_arm_then_writes_the_whole_log(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "executor", "track", str(CIRCLE), "--out",
                             str(out), "--no-plots", "--plant", "ideal"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Once the run is in its loop (its first log part is written, ~4 s into the plan).
    parts = staging_path(out) / "log.parts"
    deadline = time.monotonic() + 120
    while not (parts.is_dir() and any(parts.iterdir())) and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    assert "status: interrupted" in stdout and "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["complete"] is True
    assert "SIGINT" in summary["message"]
    assert summary["n_limit_violations"] == 0
    for key in STOP_RATIOS:
        assert summary[key] <= 1.0
    frame = pd.read_parquet(out / "log.parquet")
    assert len(frame) == summary["n_ticks"] and frame.attrs["complete"] is True
    assert frame["phase"].iloc[-1] == "stop"
    assert max(abs(frame[f"dq_{j}"].iloc[-1]) for j in range(1, 8)) < 0.02
    assert summary["tracked_s"] < 9.0  # it did not run to the end
