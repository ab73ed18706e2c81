"""A batch loses only what failed, and its folder follows the executor's run-folder rules.

The batches run through ``python -m scenarios batch`` in a child process, as a user runs them:
the worker of the plan whose file name contains ``KILL`` kills itself with SIGKILL (the test hook
:data:`scenarios.batch.worker.KILL_HOOK_ENV`), and the table must still list every plan.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from executor.errors import RunFolderBusyError, RunFolderError
from executor.runfolder import open_run_folder, read_manifest
from executor.settings import ExecutorSettings
from scenarios.batch.runner import run_batch
from scenarios.batch.worker import KILL_HOOK_ENV
from scenarios.cli.app import main

ROOT = Path(__file__).resolve().parents[2]
SETTINGS = ExecutorSettings(settle_s=0.05, finish_s=0.2, stop_s=0.3, plots=False)


def _write_plan(path: Path, z: float, duration: float = 0.4) -> Path:
    t = np.linspace(0.0, duration, 21)
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration)
    xyz = np.column_stack([0.45 + 0.03 * s, 0.02 * s, np.full_like(t, z)])
    np.savetxt(path, np.column_stack([t, xyz]), delimiter=",", header="t,x,y,z", comments="")
    return path


def _plans(folder: Path, names: list[str], duration: float = 0.4) -> list[Path]:
    folder.mkdir(exist_ok=True)
    return [_write_plan(folder / f"{name}.csv", 0.40 + 0.02 * i, duration)
            for i, name in enumerate(names)]


def _batch(plans: list[Path], out: Path, *extra: str, env: dict | None = None,
           wait: bool = True) -> subprocess.CompletedProcess | subprocess.Popen:
    cmd = [sys.executable, "-m", "scenarios", "batch", *map(str, plans), "--out", str(out),
           "--no-progress", *extra]
    full_env = {**os.environ, "MPLBACKEND": "Agg", **(env or {})}
    if not wait:
        return subprocess.Popen(cmd, cwd=ROOT, env=full_env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
    return subprocess.run(cmd, cwd=ROOT, env=full_env, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.xdist_group("processes")  # see tests/conftest.py
def test_a_sigkilled_worker_costs_only_its_item(tmp_path):
    plans = _plans(tmp_path / "plans", ["a", "b", "KILL", "c", "d"])
    out = tmp_path / "batch"
    done = _batch(plans, out, "--jobs", "2", env={KILL_HOOK_ENV: "KILL"})
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    table = pd.read_csv(out / "batch.csv")
    assert list(table["batch_index"]) == [0, 1, 2, 3, 4]
    assert list(table["status"]) == ["ok", "ok", "crashed", "ok", "ok"]
    assert "worker process died" in table.loc[2, "message"]
    assert pd.read_parquet(out / "batch.parquet")["status"].tolist() == table["status"].tolist()
    for i in (0, 1, 3, 4):  # the healthy items' run folders are complete, where the table says
        run = Path(table.loc[i, "run_dir"])
        assert run == out / f"run_{i:04d}" and read_manifest(run)["complete"]
    assert read_manifest(out)["complete"] and not (tmp_path / "batch.incomplete").exists()


def test_batch_folder_rules(tmp_path, capsys):
    plans = _plans(tmp_path / "plans", ["a"])
    out = tmp_path / "batch"
    out.mkdir()
    (out / "notes.txt").write_text("a user's file")
    with pytest.raises(RunFolderError, match="holds files no run wrote"):
        run_batch(plans, SETTINGS, out_dir=out, progress=False)
    assert main(["batch", *map(str, plans), "--out", str(out)]) == 2  # the CLI says so in a line
    assert "holds files no run wrote" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "a user's file"

    run_batch(plans, SETTINGS, out_dir=out, progress=False, overwrite=True)
    assert not (out / "notes.txt").exists() and (out / "batch.csv").is_file()
    run_batch(plans, SETTINGS, out_dir=out, progress=False)  # an earlier batch is not foreign
    first = (out / "batch.csv").read_text()

    other = open_run_folder(out, writer="another batch")  # holds the lock, as a running batch
    try:
        with pytest.raises(RunFolderBusyError, match="another process is writing"):
            run_batch(plans, SETTINGS, out_dir=out, progress=False)
        assert main(["batch", *map(str, plans), "--out", str(out)]) == 2
    finally:
        shutil.rmtree(other.abandon())
    assert (out / "batch.csv").read_text() == first


@pytest.mark.xdist_group("processes")  # see tests/conftest.py
def test_a_killed_batch_leaves_the_earlier_one_intact(tmp_path):
    plans = _plans(tmp_path / "plans", ["a", "b", "c", "d"])
    out = tmp_path / "batch"
    run_batch(plans[:1], SETTINGS, out_dir=out, progress=False)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    staged = tmp_path / "batch.incomplete"
    proc = _batch(plans, out, wait=False)
    deadline = time.monotonic() + 120
    while not (staged / "run_0000").exists() and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert len(pd.read_csv(out / "batch.csv")) == 1
    assert read_manifest(staged)["complete"] is False  # the partial batch says so
    run_batch(plans[:2], SETTINGS, out_dir=out, progress=False)  # the next batch removes it
    assert not staged.exists() and len(pd.read_csv(out / "batch.csv")) == 2
    assert read_manifest(out)["complete"]


@pytest.mark.parametrize("backend", ["joblib", "ray"])
@pytest.mark.xdist_group("processes")  # see tests/conftest.py
def test_sigint_brakes_the_running_items_and_writes_the_table(tmp_path, backend):
    if backend == "ray":
        pytest.importorskip("ray")
    # Plans long enough (10 s, about 1 s of computing on an idle core) that both running items
    # are still running half a second after the second one started; Ray starts its second
    # worker process when the second task is submitted, seconds after the first one: 60 s.
    duration = 60.0 if backend == "ray" else 10.0
    plans = _plans(tmp_path / "plans", ["a", "b", "c", "d"], duration=duration)
    out = tmp_path / "batch"
    proc = _batch(plans, out, "--jobs", "2", "--backend", backend, wait=False)
    deadline = time.monotonic() + 120
    while not (tmp_path / "batch.incomplete" / "run_0001.incomplete").exists():
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole process group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "Traceback" not in err
    table = pd.read_csv(out / "batch.csv")
    assert (table["status"] == "interrupted").all()
    started = table["message"].str.startswith("SIGINT received")
    assert started[:2].all() and not started[2:].any()  # the two running ones braked
    assert (table.loc[:1, "stop_joint_acc_peak_ratio"] <= 1.0).all()
    # The folder is the committed batch: every started run committed, nothing staged or locked.
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["run_0000", "run_0001"]
    assert not list(out.glob("*.lock")) and not (tmp_path / "batch.incomplete").exists()
    assert read_manifest(out)["complete"]


@pytest.mark.parametrize("option", [["--jobs", "0"], ["--rate", "-5"], ["--seed", "-1"],
                                    ["--backend", "dask"], ["--noise", "nan"]])
def test_bad_option_values_exit_2_without_a_traceback(tmp_path, capsys, option):
    plans = _plans(tmp_path / "plans", ["a"])
    code = main(["batch", *map(str, plans), "--out", str(tmp_path / "batch"), *option])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and err.count("\n") == 1
    assert option[0] in err and not (tmp_path / "batch").exists()
