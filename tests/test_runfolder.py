"""Run folders never lose or mix data: staged, locked, checked, swapped in whole."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from executor.errors import RunFolderBusyError, RunFolderError
from executor.execution import execute
from executor.runfolder import (
    MANIFEST,
    amend_run_folder,
    foreign_files,
    open_run_folder,
    read_manifest,
    staging_path,
)
from executor.settings import ExecutorSettings
from tests.executor_helpers import CIRCLE, QUICK, ROOT, tiny_plan


def listing(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_run_folder_is_complete_and_leaves_nothing_beside_it(robot, tmp_path):
    out = tmp_path / "run"
    execute(tiny_plan(), QUICK, out, robot=robot)
    names = set(listing(out))
    assert {"summary.json", "log.parquet", "plan.csv", MANIFEST} == names
    manifest = read_manifest(out)
    assert manifest["complete"] is True and set(manifest["files"]) == names - {MANIFEST}
    assert foreign_files(out) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no staging, no lock


def test_user_files_are_kept_unless_overwrite_and_then_replaced_wholesale(robot, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    for name in ("summary.json", "log.parquet", "plan.csv", "notes.txt"):
        (out / name).write_text(f"the user's {name}")
    before = listing(out)
    with pytest.raises(RunFolderError, match="holds files no run wrote.*overwrite"):
        execute(tiny_plan(), QUICK, out, robot=robot)
    assert listing(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]
    execute(tiny_plan(), QUICK, out, robot=robot, overwrite=True)
    assert "notes.txt" not in listing(out) and foreign_files(out) == []
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


def test_an_edited_run_is_foreign_and_an_earlier_run_is_replaced_not_merged(robot, tmp_path):
    out = tmp_path / "run"
    execute(tiny_plan(), ExecutorSettings(settle_s=0.1, joint_time_scaling=False), out,
            robot=robot)
    assert any(name.endswith(".png") for name in listing(out))
    execute(tiny_plan(), QUICK, out, robot=robot)  # no plots this time
    assert not any(name.endswith(".png") for name in listing(out))
    (out / "summary.json").write_text("{}")  # edited: its size no longer matches
    assert foreign_files(out) == ["summary.json"]
    with pytest.raises(RunFolderError):
        execute(tiny_plan(), QUICK, out, robot=robot)


def test_out_naming_a_file_is_refused(robot, tmp_path):
    target = tmp_path / "a_file"
    target.write_text("x")
    with pytest.raises(RunFolderError, match="is a file"):
        execute(tiny_plan(), QUICK, target, robot=robot)
    assert target.read_text() == "x"


def test_a_second_writer_is_refused_while_the_first_holds_the_folder(robot, tmp_path):
    out = tmp_path / "run"
    with open_run_folder(out) as first:
        with pytest.raises(RunFolderBusyError, match="another process"):
            execute(tiny_plan(), QUICK, out, robot=robot)
        (first.path / "x.txt").write_text("first")
    assert listing(out).keys() == {"x.txt", MANIFEST}
    # The lock is gone with the first writer.
    execute(tiny_plan(), QUICK, out, robot=robot)


def test_a_failed_block_leaves_the_previous_folder_and_a_marked_partial_one(tmp_path):
    out = tmp_path / "run"
    with open_run_folder(out) as folder:
        (folder.path / "a.txt").write_text("one")
    with pytest.raises(KeyError), open_run_folder(out) as folder:
        (folder.path / "a.txt").write_text("two")
        raise KeyError("boom")
    assert (out / "a.txt").read_text() == "one"
    partial = staging_path(out)
    assert read_manifest(partial)["complete"] is False
    # The next writer removes the partial folder of the one that failed.
    with open_run_folder(out) as folder:
        (folder.path / "a.txt").write_text("three")
    assert (out / "a.txt").read_text() == "three" and not partial.exists()


def test_amended_files_join_the_manifest(tmp_path):
    out = tmp_path / "run"
    with open_run_folder(out) as folder:
        (folder.path / "a.txt").write_text("one")
    with amend_run_folder(out) as folder:
        (folder / "view.rrd").write_bytes(b"\0" * 10)
    assert foreign_files(out) == [] and "view.rrd" in read_manifest(out)["files"]
    with open_run_folder(out) as folder:  # still a run folder: replaced without --overwrite
        pass
    assert listing(out).keys() == {MANIFEST}


# -- killed and concurrent processes ---------------------------------------------------------

KILLER = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, {root!r})
    import executor.runfolder, executor.runlog, executor.execution, executor.prepare
    point = {point!r}

    def die(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGKILL)

    if point == "prepare":
        executor.execution.prepare_run = die
    elif point == "loop":
        original = executor.runlog.LogParts.write
        def write(self, log):
            original(self, log)
            if self.n_parts == 2:
                die()
        executor.runlog.LogParts.write = write
    elif point == "log":
        # Half-way through writing log.parquet, after the loop's parts are all written.
        import pyarrow.parquet as pq
        original_log = executor.execution.write_log
        def write_log(*args, **kwargs):
            original_write = pq.ParquetWriter.write_table
            def write_table(self, table, *a, **k):
                original_write(self, table, *a, **k)
                die()
            pq.ParquetWriter.write_table = write_table
            original_log(*args, **kwargs)
        executor.execution.write_log = write_log
    elif point == "exchange":
        executor.runfolder._exchange = die
    elif point == "cleanup":
        original_rmtree = executor.runfolder.shutil.rmtree
        executor.runfolder.shutil.rmtree = die
    from executor.cli import main
    sys.exit(main(["track", {plan!r}, "--out", {out!r}, "--no-plots", "--seed", {seed!r}]))
""")


def run_track(out: Path, seed: int = 0, point: str | None = None) -> subprocess.CompletedProcess:
    code = KILLER.format(root=str(ROOT), point=point, plan=str(CIRCLE), out=str(out),
                         seed=str(seed))
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=300)


@pytest.mark.slow
@pytest.mark.parametrize("point", ["prepare", "loop", "log", "exchange", "cleanup"])
def test_a_run_killed_anywhere_leaves_the_earlier_run_and_no_debris_a_later_run_keeps(
        tmp_path, point):
    out = tmp_path / "run"
    assert run_track(out, seed=1).returncode == 0
    earlier = listing(out)
    killed = run_track(out, seed=2, point=point)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    partial = staging_path(out)
    if point == "cleanup":
        # Killed after the swap: the new run is in place, the old one in the staging folder.
        assert json.loads((out / "summary.json").read_text())["seed"] == 2
        assert foreign_files(out) == []
    else:
        assert listing(out) == earlier  # the earlier run, byte for byte
        summary = json.loads((partial / "summary.json").read_text())
        if point != "exchange":
            assert summary["status"] == "incomplete" and summary["complete"] is False
            assert read_manifest(partial)["complete"] is False
        if point in ("loop", "log"):
            # Its partial log loads, marked incomplete.
            frame = pd.read_parquet(partial / "log.parts")
            assert len(frame) >= 2 * 4096 - 2
    later = run_track(out, seed=3)
    assert later.returncode == 0, later.stderr
    assert json.loads((out / "summary.json").read_text())["seed"] == 3
    assert foreign_files(out) == [] and not partial.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert not list(out.rglob("*.tmp")) and not (out / "log.parts").exists()


@pytest.mark.slow
def test_two_concurrent_writers_never_mix(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "executor", "track", str(CIRCLE), "--out", str(out),
           "--no-plots"]
    procs = [subprocess.Popen([*cmd, "--seed", str(seed)], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for seed in (11, 12)]
    results = [p.communicate(timeout=300) + (p.returncode,) for p in procs]
    codes = sorted(r[2] for r in results)
    assert codes == [0, 2], results  # one ran, the other was refused as bad input
    refused = next(r for r in results if r[2] == 2)
    assert "another process is writing" in refused[1] and "Traceback" not in refused[1]
    winner = 11 if results[0][2] == 0 else 12
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == winner and summary["settings"]["seed"] == winner
    assert len(pd.read_parquet(out / "log.parquet")) == summary["n_ticks"]
    assert foreign_files(out) == []


def test_a_crashed_run_leaves_its_log_marked_incomplete_beside_the_earlier_run(
        robot, tmp_path, monkeypatch):
    from executor.sim import PandaSim

    out = tmp_path / "run"
    execute(tiny_plan(), QUICK, out, robot=robot)
    earlier = listing(out)
    original = PandaSim.step

    def crashing_step(self, torques):
        if self.n_steps == 250:
            raise RuntimeError("simulated crash")
        return original(self, torques)

    monkeypatch.setattr(PandaSim, "step", crashing_step)
    with pytest.raises(RuntimeError, match="simulated crash"):
        execute(tiny_plan(), QUICK, out, robot=robot)
    assert listing(out) == earlier
    partial = staging_path(out)
    summary = json.loads((partial / "summary.json").read_text())
    assert summary["status"] == "crashed" and summary["complete"] is False
    assert "simulated crash" in summary["message"]
    frame = pd.read_parquet(partial / "log.parquet")
    assert len(frame) == 250 == summary["n_ticks"] and frame.attrs["complete"] is False
