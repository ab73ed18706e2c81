"""``--gui``: PyBullet's GUI draws the Panda on a virtual display (Xvfb), for track and run."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from scenarios.cli import executor_run
from tests.executor_helpers import tiny_plan
from tests.screen_capture import BACKGROUND, SCREEN_FILE, read_xwd, robot_pixels

WIDTH, HEIGHT = 800, 600


def _write_plan(path) -> None:
    plan = tiny_plan()
    np.savetxt(path, np.column_stack([plan.t, plan.position]), delimiter=",",
               header="t,x,y,z", comments="")


@pytest.mark.skipif(shutil.which("xvfb-run") is None,
                    reason="xvfb-run missing (make test installs the xvfb package)")
def test_the_gui_draws_the_robot_on_a_virtual_display(tmp_path):
    """A short plan under ``--gui``: the screen is read while it runs; a frame must show the
    3-D view (its background) with the Panda's colours in it, and the run must finish ok."""
    _write_plan(tmp_path / "plan.csv")
    screen = tmp_path / "screen"
    screen.mkdir()
    command = ["xvfb-run", "-a", "-s", f"-screen 0 {WIDTH}x{HEIGHT}x24 -fbdir {screen}",
               sys.executable, "-m", "executor", "track", str(tmp_path / "plan.csv"), "--gui",
               "--out", str(tmp_path / "run"), "--settle", "0.05", "--rate", "250",
               "--no-plots", "-q"]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    best, best_count = None, -1
    deadline = time.monotonic() + 240
    while process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.25)
        try:
            frame = read_xwd(screen / SCREEN_FILE)
        except (OSError, ValueError, IndexError):  # not created yet, or being resized
            continue
        count = robot_pixels(frame)
        if count > best_count:
            best, best_count = frame.copy(), count
    if process.poll() is None:
        process.kill()
    output = process.communicate()[0]
    assert process.returncode == 0, output
    assert best is not None, "the virtual screen was never readable"
    assert best.std() > 10.0, "blank screen"
    background = np.all(best == BACKGROUND, axis=2).mean()
    assert background > 0.2, f"the 3-D view is not drawn ({background:.0%} background)"
    assert best_count > 50, f"the Panda is not drawn ({best_count} pixels of its colours)"


def test_run_passes_gui_to_the_executor(monkeypatch, tmp_path):
    seen = {}

    def fake_run_scenario(scenario, context, mode, out, seed, beta, settings, **kwargs):
        seen["gui"] = settings.gui
        raise SystemExit(0)

    monkeypatch.setattr(executor_run, "run_scenario", fake_run_scenario)
    from executor.cli import main

    with pytest.raises(SystemExit):
        main(["run", "feeding", "--gui", "--out", str(tmp_path / "r")],
             extra_commands=[executor_run.add_run_parser])
    assert seen == {"gui": True}
