"""The chain shaper -> QP in a worker process: errors arrive typed at their tick, a dead or
silent worker is a braked fault, no process outlives a run, and when the worker is not used.

Whole runs bit for bit against the batched and the per-tick chains are in
tests/test_reference_batched.py (every test there runs the three chains).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import gc
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import controllers.errors as controller_errors
import executor.errors as executor_errors
import executor.execution as execution_module
import executor.reference_pipelined as reference_pipelined
from controllers.diffik_fused import FusedDiffIKController
from executor import execute
from executor.faults import Fault
from executor.plan import circle_plan
from executor.prepare import prepare_run
from executor.reference_batched import BatchedReference, ReferenceChain
from executor.reference_pipelined import (
    PipelinedReference,
    ReferenceWorkerError,
    make_reference,
    worker_unavailable,
)
from executor.runfolder import open_run_folder
from executor.runlog import STOP
from executor.shaping import CartesianShaper
from executor.sim import PandaSim
from tests.executor_helpers import FAST, ROOT
from tests.process_helpers import group_processes, without_other_threads, worker_processes

FAIL_AT = 150  # the controller's call that raises: tick 149, inside the third batch of 64
_STEP = PandaSim.step


def _chain(robot, cls, controller_cls=FusedDiffIKController, settings=FAST, n_ticks=10000):
    plan = circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2)
    setup = prepare_run(plan, settings, robot)
    controller = controller_cls(robot, settings.ik_settings())
    controller.reset(setup.q_start)
    shaper = CartesianShaper(setup.reference, setup.cartesian, settings.junction_fraction)
    return cls(setup, shaper, controller, n_ticks, 64)


def _raising(make):
    """A fused controller whose call number FAIL_AT raises ``make()`` (:func:`_at_call`)."""
    def action():
        raise make()
    return _at_call(action)


def _raised(chain, fail, start=0):
    """The ticks ``start`` to ``fail - 1`` handed out, then what tick ``fail`` raises (target,
    then command)."""
    for i in range(start, fail):
        chain.target(i)
        chain.command()
    try:
        chain.target(fail)
        chain.command()
    except Exception as exc:  # whatever it is, it is the result
        return exc
    finally:
        chain.discard()
    raise AssertionError(f"tick {fail} raised nothing")


def _project_errors():
    """Every exception class of the error modules, with an instance to raise."""
    made = {Fault: lambda: Fault("qp_error", "injected fault", 149, {"joint": 3, "by": 1.5})}
    for module in (executor_errors, controller_errors):
        for value in vars(module).values():
            if isinstance(value, type) and issubclass(value, BaseException) and \
                    value.__module__ == module.__name__:
                made[value] = lambda cls=value: cls(f"injected {cls.__name__}: 1.5 mm")
    return made


ERRORS = {**_project_errors(), KeyError: lambda: KeyError("q_ref"),
          ZeroDivisionError: lambda: ZeroDivisionError("float division by zero")}


@pytest.mark.parametrize("cls", list(ERRORS), ids=lambda c: c.__name__)
def test_an_error_in_the_worker_is_raised_as_itself_at_its_tick(robot, cls):
    """The oracle: the same error raised by the batched chain in this process."""
    make = ERRORS[cls]
    here = _raised(_chain(robot, BatchedReference, _raising(make)), FAIL_AT - 1)
    there = _raised(_chain(robot, PipelinedReference, _raising(make)), FAIL_AT - 1)
    assert type(here) is type(there) is cls
    assert (there.args, str(there), vars(there)) == (here.args, str(here), vars(here))
    assert worker_processes() == []


class _TwoArgs(controller_errors.QPInfeasibleError):
    """Default exception pickling calls it with ``args``: it cannot come back."""

    def __init__(self, solver, cost):
        super().__init__(f"{solver}: cost {cost}")


class _Unpicklable(RuntimeError):
    def __init__(self, message):
        super().__init__(message)
        self.callback = lambda: None  # a lambda does not pickle


def test_an_error_that_cannot_cross_is_its_project_base_class_or_typed(robot):
    """Not picklable, at its tick: the nearest project class (so the loop maps it to the same
    fault), else ReferenceWorkerError; both name the original and its message."""
    got = _raised(_chain(robot, PipelinedReference, _raising(lambda: _TwoArgs("daqp", 7))),
                  FAIL_AT - 1)
    assert type(got) is controller_errors.QPInfeasibleError
    assert "_TwoArgs: daqp: cost 7" in str(got)
    got = _raised(_chain(robot, PipelinedReference,
                         _raising(lambda: _Unpicklable("no way back"))), FAIL_AT - 1)
    assert type(got) is ReferenceWorkerError
    assert "_Unpicklable: no way back" in str(got) and "cannot send" in str(got)
    assert worker_processes() == []


def test_the_worker_stops_at_an_error_and_keeps_nothing_of_the_loops(robot):
    """It ends by itself after the failing tick (nothing computed past it); it ignores SIGINT
    and SIGTERM and holds no file descriptor but its pipe and 0-2."""
    chain = _chain(robot, PipelinedReference, _raising(lambda: controller_errors.QPError("x")))
    keep = open(ROOT / "pyproject.toml")  # a descriptor the worker must not inherit
    try:
        chain.target(0)
        chain.command()
        pid = chain.worker_pid
        fds = sorted(int(fd) for fd in os.listdir(f"/proc/{pid}/fd"))
        status = Path(f"/proc/{pid}/status").read_text()
    finally:
        keep.close()
    assert len(fds) == 4 and fds[:3] == [0, 1, 2]
    assert "pipe:" in os.readlink(f"/proc/{pid}/fd/{fds[3]}")
    ignored = int(next(line.split()[1] for line in status.splitlines()
                       if line.startswith("SigIgn:")), 16)
    assert ignored & (1 << (signal.SIGINT - 1)) and ignored & (1 << (signal.SIGTERM - 1))
    worker = chain._worker
    assert worker._exited(block=True) and worker._how == "exited with status 0"
    assert type(_raised(chain, FAIL_AT - 1, start=1)) is controller_errors.QPError


def test_a_chain_never_asked_forks_nothing_and_an_abandoned_one_is_reaped(robot):
    chain = _chain(robot, PipelinedReference)
    assert chain.worker_pid is None and worker_processes() == []
    chain.target(0)
    assert [pid for pid, _ in worker_processes()] == [chain.worker_pid]
    del chain
    gc.collect()
    assert worker_processes() == []


def _at_call(action):
    """A fused controller whose call number FAIL_AT does ``action()`` first (in the worker,
    where the chain runs)."""
    class AtCall(FusedDiffIKController):
        calls = 0

        def command(self, *args, **kwargs):
            self.calls += 1
            if self.calls == FAIL_AT:
                action()
            return super().command(*args, **kwargs)

    return AtCall


@pytest.mark.parametrize("how", ["killed", "silent"])
def test_a_dead_or_silent_worker_is_a_braked_fault_at_the_tick_it_did_not_send(
        monkeypatch, robot, how):
    """SIGKILL inside the worker, or a worker that stops sending (sleeps): the run stops with
    ``simulation_error`` at the first tick of the batch never sent, is braked, and its log
    up to there is the batched run's."""
    without_other_threads(monkeypatch)
    if how == "killed":
        action = lambda: os.kill(os.getpid(), signal.SIGKILL)  # noqa: E731
    else:
        action = lambda: time.sleep(3600)  # noqa: E731
        monkeypatch.setattr(reference_pipelined, "POLL_S", 0.05)
        monkeypatch.setattr(reference_pipelined, "STALL_POLLS", 6)
    monkeypatch.setattr(execution_module, "FusedDiffIKController", _at_call(action))
    plan = circle_plan(frequency_hz=0.5, turns=1.0, ease_s=0.25)
    result = execute(plan, FAST, robot=robot)
    assert worker_processes() == []
    s = result.summary
    assert s["status"] == "simulation_error" and s["reference"]["kind"] == "pipelined"
    tick = s["fault"]["tick"]
    assert tick == 128  # calls 1..149 are ticks 0..148: the batch of ticks 128-191
    assert ("killed by SIGKILL" if how == "killed" else "sent nothing") in s["message"]
    assert result.log["phase"][-1] == STOP and s["final_joint_speed_max"] < 1e-3
    monkeypatch.setattr(execution_module, "FusedDiffIKController", FusedDiffIKController)
    plain = execute(plan, dataclasses.replace(FAST, reference_worker=False), robot=robot)
    for name, array in plain.log.arrays.items():
        if name not in ("tick_us", "qp_solve_us"):
            assert np.array_equal(result.log.arrays[name][:tick], array[:tick],
                                  equal_nan=True), name


def test_an_exception_in_the_loop_leaves_no_worker_and_the_run_folder_free(
        monkeypatch, robot, tmp_path):
    """During a run the worker holds nothing of the run folder (its lock); a run that raises
    leaves no process and the folder can be opened again at once."""
    without_other_threads(monkeypatch)
    seen = []

    def stepping(self, torques):
        if self.n_steps == 300:
            for pid, _ in worker_processes():
                seen.append([os.readlink(f"/proc/{pid}/fd/{fd}")
                             for fd in os.listdir(f"/proc/{pid}/fd")])
        if self.n_steps == 600:
            raise RuntimeError("a bug in the loop")
        return _STEP(self, torques)

    monkeypatch.setattr(PandaSim, "step", stepping)
    with pytest.raises(RuntimeError, match="a bug"):
        execute(circle_plan(frequency_hz=0.5, turns=1.0, ease_s=0.25), FAST,
                tmp_path / "run", robot=robot)
    assert len(seen) == 1 and not any(".lock" in target or str(tmp_path) in target
                                      for target in seen[0])
    assert worker_processes() == []
    with open_run_folder(tmp_path / "run", overwrite=True):
        pass


def test_the_worker_is_used_only_where_forking_is_safe_and_pays_off(monkeypatch, robot):
    threads_before = threading.active_count()  # earlier tests may have left some
    without_other_threads(monkeypatch)
    assert worker_unavailable(FAST, 5000) is None
    assert worker_unavailable(FAST, 10) == "10 ticks: the fork costs more than the worker saves"
    off = dataclasses.replace(FAST, reference_worker=False)
    assert worker_unavailable(off, 5000) == "reference_worker is off"
    gui = dataclasses.replace(FAST, gui=True)
    assert "GUI" in worker_unavailable(gui, 5000)
    monkeypatch.undo()
    done = threading.Event()
    thread = threading.Thread(target=done.wait)
    thread.start()
    try:
        assert worker_unavailable(FAST, 5000) == (f"{threads_before} other threads alive: "
                                                  "forking is unsafe")
        # A short run reads the same wherever it ran (a summary is compared across backends).
        assert worker_unavailable(FAST, 10).startswith("10 ticks")
    finally:
        done.set()
        thread.join()
    without_other_threads(monkeypatch)
    ray = type(sys)("ray")
    ray.is_initialized = lambda: True
    with monkeypatch.context() as patch:
        patch.setitem(sys.modules, "ray", ray)
        assert worker_unavailable(FAST, 5000) == "inside a Ray process: forking is unsafe"
    with monkeypatch.context() as patch:
        patch.setattr(os, "sched_getaffinity", lambda pid: {0})
        assert worker_unavailable(FAST, 5000).startswith("one CPU for this process")
    with monkeypatch.context() as patch:
        patch.setattr(sys, "platform", "darwin")
        assert worker_unavailable(FAST, 5000) == "no fork with PR_SET_PDEATHSIG on darwin"
    # In a process pool's worker (a scenario batch, the reliability suite) its siblings fill
    # the cores already.
    with concurrent.futures.ProcessPoolExecutor(
            1, mp_context=multiprocessing.get_context("fork")) as pool:
        assert pool.submit(worker_unavailable, FAST, 5000).result(timeout=60) == (
            "inside a process pool's worker: its siblings use the other cores")
    parts = _chain(robot, lambda *args: args)[:3]
    n_run = parts[0].n_settle + parts[0].reference.n_steps
    assert n_run < reference_pipelined.MIN_WORKER_TICKS
    chains = [make_reference(*parts, 5000, settings) for settings in (FAST, off)]
    assert [type(c) for c in chains] == [BatchedReference, BatchedReference]
    assert chains[0].worker_unavailable.startswith(f"{n_run} ticks")
    monkeypatch.setattr(reference_pipelined, "MIN_WORKER_TICKS", 0)
    assert type(make_reference(*parts, 5000, FAST)) is PipelinedReference
    assert type(make_reference(*parts, 5000, FAST, 0)) is ReferenceChain
    assert worker_processes() == []


_SCRIPT = """
import json, sys
from executor import ExecutorSettings, execute
from executor.plan import circle_plan
from executor.runlog import STOP
plan = circle_plan(frequency_hz=0.5, turns=10.0, ease_s=0.5)
result = execute(plan, ExecutorSettings(plant="ideal", plots=False, joint_time_scaling=False))
print(json.dumps({"status": result.status, "reference": result.summary["reference"]["kind"],
                  "braked": bool(result.log["phase"][-1] == STOP),
                  "speed": result.summary["final_joint_speed_max"]}))
"""


def _start_run():
    """A 20 s plan executed in a process of its own group; returned once its worker runs."""
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    deadline = time.monotonic() + 120
    while len(group_processes(proc.pid)) < 2:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"no worker appeared: {proc.communicate()}")
        time.sleep(0.005)
    return proc


def _gone(pgrp: int, wait_s: float = 5.0) -> bool:
    deadline = time.monotonic() + wait_s
    while group_processes(pgrp):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


@pytest.mark.xdist_group("processes")
def test_sigkill_of_the_loops_process_takes_the_worker_with_it():
    proc = _start_run()
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert _gone(proc.pid), group_processes(proc.pid)


@pytest.mark.xdist_group("processes")
def test_sigint_to_the_process_group_brakes_the_run_and_ends_the_worker():
    """A terminal's Ctrl-C reaches the loop and its worker: the worker ignores it, the loop
    brakes the arm and kills the worker."""
    proc = _start_run()
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report == {**report, "status": "interrupted", "reference": "pipelined",
                      "braked": True}
    assert report["speed"] < 1e-3
    assert _gone(proc.pid, 1.0), group_processes(proc.pid)


def test_a_failed_fork_runs_the_batched_chain_here_and_says_so(monkeypatch, robot):
    def no_fork():
        raise BlockingIOError(11, "Resource temporarily unavailable")

    plan = circle_plan(frequency_hz=0.5, turns=1.0, ease_s=0.25)
    plain = execute(plan, dataclasses.replace(FAST, reference_worker=False), robot=robot)
    without_other_threads(monkeypatch)
    monkeypatch.setattr(os, "fork", no_fork)
    result = execute(plan, FAST, robot=robot)
    reference = result.summary["reference"]
    assert reference["kind"] == "batched" and result.cpu_s["reference_worker"] == 0.0
    assert reference["worker_unavailable"].startswith("fork failed: [Errno 11]")
    for name, array in plain.log.arrays.items():
        if name not in ("tick_us", "qp_solve_us"):
            assert np.array_equal(result.log.arrays[name], array, equal_nan=True), name
    assert result.summary["tracking_rms_mm"] == plain.summary["tracking_rms_mm"]
    assert worker_processes() == []
