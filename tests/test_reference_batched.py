"""The chain shaper -> QP computed a batch ahead (in the loop's process or in a worker process)
gives the loop's per-tick chain, tick by tick and on whole runs: targets, commands, counters,
faults at their ticks, logs and summaries."""

from __future__ import annotations

import dataclasses
import os
import signal

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import executor.execution as execution_module
import executor.loop as loop_module
import executor.reference_pipelined as reference_pipelined
from controllers.diffik_fused import FusedDiffIKController
from controllers.errors import QPInfeasibleError
from executor import execute, load_plan
from executor.errors import ShapingError
from executor.faults import Fault
from executor.plan import Plan, circle_plan
from executor.prepare import prepare_run
from executor.reference_batched import BATCH_TICKS, BatchedReference, ReferenceChain
from executor.reference_pipelined import PipelinedReference
from executor.runlog import FINISH, QP_OK, SETTLE, TRACK
from executor.shaping import CartesianShaper
from executor.shaping_batched import BatchedShaper
from executor.sim import PandaSim
from tests.executor_helpers import CIRCLE, FAST, TABLE, descent_plan, two_metre_plan
from tests.process_helpers import without_other_threads, worker_processes

TIMING = ("tick_us", "qp_solve_us")
# What a run reports of its time; everything else of the summary must be equal.
TIMING_KEYS = ("wall_time_s", "cpu_time_s", "real_time_factor", "real_time_factor_cpu",
               "tick_us_median", "tick_us_p99", "qp_solve_us_median", "wall_s", "cpu_s")
_STEP = PandaSim.step  # the simulator's own, wrapped once per run


def oriented_plan(robot) -> Plan:
    """A short circle whose TCP orientation swings 0.15 rad about x (rotations and omegas)."""
    base = circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2)
    swing = 0.15 * np.sin(np.pi * base.t / base.t[-1])
    start = Rotation.from_matrix(robot.fk(robot.q_neutral)[1])
    orientation = (Rotation.from_rotvec(np.outer(swing, [1.0, 0.0, 0.0])) * start).as_quat()
    return Plan(base.t, base.position, orientation)


def _chain(settings, robot, plan):
    setup = prepare_run(plan, settings, robot)
    controller = FusedDiffIKController(robot, settings.ik_settings())
    controller.reset(setup.q_start)
    shaper = CartesianShaper(setup.reference, setup.cartesian, settings.junction_fraction)
    return setup, controller, shaper


def _per_tick(setup, controller, shaper, n_ticks):
    """The loop's per-tick chain, written out: the phase of tick i, the held or shaped target,
    the QP on the previous target with the secant velocity; rows of what each tick gives."""
    n_settle, n_ref, dt = setup.n_settle, setup.reference.n_steps, setup.reference.dt
    p0 = setup.reference.position[0].tolist()
    q_ref, shaped, rows = setup.q_start.tolist(), p0, []
    for i in range(n_ticks):
        k = i - n_settle
        phase = SETTLE if k < 0 else TRACK if k < n_ref else FINISH
        target = (p0, (0.0,) * 3, (0.0,) * 3, False) if phase == SETTLE else \
            shaper.advance(k + 1)
        kr = min(max(k, 0), n_ref - 1)
        secant = [(b - a) * (1.0 / dt) for a, b in zip(shaped, target[0], strict=True)]
        rotation = None if setup.rotations is None else setup.rotations[kr]
        omega = None if setup.omega is None or phase != TRACK else setup.omega[kr].tolist()
        q_next, dq, _ = controller.command(q_ref, shaped, secant, rotation, omega)
        rows.append((target, q_next, dq, shaper.n_limited, shaper.n_junctions,
                     shaper.at_rest, controller.n_shortcut, controller.n_steps))
        q_ref, shaped = q_next, target[0]
    return rows


def _phase(setup, i):
    k = i - setup.n_settle
    return k, SETTLE if k < 0 else TRACK if k < setup.reference.n_steps else FINISH


@pytest.mark.parametrize(("batch", "cls"), [
    (None, None), (1, BatchedReference), (7, BatchedReference), (256, BatchedReference),
    (5000, BatchedReference), (1, PipelinedReference), (7, PipelinedReference),
    (5000, PipelinedReference)])
@pytest.mark.parametrize("oriented", [False, True])
def test_chain_ticks_and_counters_are_the_written_out_chains(robot, batch, cls, oriented):
    """Settle, track, finish: each tick's target, command and counters, per tick (None: the
    loop's per-tick path) and a batch ahead, here or in a worker process (5000: the whole
    run in one batch, longer than the plan), as the chain written out has them at that
    tick."""
    plan = oriented_plan(robot) if oriented else circle_plan(frequency_hz=1.0, turns=0.5,
                                                             ease_s=0.0)
    n_ticks = 1200
    setup, controller, shaper = _chain(FAST, robot, plan)
    expected = _per_tick(setup, controller, shaper, n_ticks)
    assert setup.reference.n_steps + setup.n_settle < n_ticks  # into the finish phase
    assert (setup.rotations is not None) == oriented
    setup, controller, shaper = _chain(FAST, robot, plan)
    chain = (ReferenceChain(setup, shaper, controller) if batch is None else
             cls(setup, BatchedShaper(shaper), controller, n_ticks, batch))
    q_ref, position = setup.q_start.tolist(), setup.reference.position[0].tolist()
    for i, row in enumerate(expected):
        k, phase = _phase(setup, i)
        target, limited = chain.target(i, k, phase)
        assert (*target, limited) == row[0], i
        q_next, dq, qp_us = chain.command(k, phase, q_ref, position, target[0])
        assert (q_next, dq) == (row[1], row[2]), i
        assert 0.0 < qp_us <= chain.tick_us
        assert chain.at_rest == row[5], i
        q_ref, position = q_next, target[0]
    assert expected[-1][4] == 1 and expected[-1][3] > 0  # a junction, limited ticks
    # Nothing computed past the loop's end: the counters are the last tick's (the shaper the
    # chain was given: the run's summary reads it).
    chain.discard()
    assert (chain.shaper.n_limited, controller.n_shortcut, controller.n_steps) == \
        (expected[-1][3], expected[-1][6], expected[-1][7])
    if batch is not None:
        with pytest.raises(ValueError, match="in order"):
            chain.target(n_ticks + 1)


@pytest.mark.parametrize("cls", [BatchedReference, PipelinedReference])
def test_a_stop_discards_the_ticks_ahead_and_restores_the_counters(robot, cls):
    """After tick 150 of batches of 100 (50 computed ahead) the counters are tick 150's (the
    worker's controller and shaper counted; this process's never moved)."""
    plan = circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.0)
    setup, controller, shaper = _chain(FAST, robot, plan)
    expected = _per_tick(setup, controller, shaper, 151)
    setup, controller, shaper = _chain(FAST, robot, plan)
    batched = BatchedShaper(shaper)
    ahead = cls(setup, batched, controller, 1000, 100)
    for i in range(151):
        ahead.target(i)
        ahead.command()
    assert controller.n_steps == (200 if cls is BatchedReference else 0)  # computed ahead
    ahead.discard()
    assert worker_processes() == []
    assert (batched.n_limited, batched.n_junctions, batched.at_rest, controller.n_shortcut,
            controller.n_steps) == expected[-1][3:]


class _FailingController(FusedDiffIKController):
    """The fused controller whose command raises on call ``fail_at`` (1-based), then works."""

    fail_at = 150

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.calls = 0

    def command(self, *args, **kwargs):
        self.calls += 1
        if self.calls == self.fail_at:
            raise QPInfeasibleError("injected QP failure")
        return super().command(*args, **kwargs)


class _FailingShaper(CartesianShaper):
    fail_at = 120

    def advance(self, k):
        result = super().advance(k)
        if k == self.fail_at:
            raise ShapingError(f"rejected at tick {k}")
        return result


@pytest.mark.parametrize("chain_cls", [BatchedReference, PipelinedReference])
@pytest.mark.parametrize("where", ["qp", "shaper", "unreachable"])
def test_an_error_is_raised_at_its_tick_and_nothing_is_computed_past_it(robot, where, chain_cls):
    """Here: the controller's calls stop at the failing tick; in the worker: its counters
    (snapshot) say so and the worker ends by itself right after the failing tick."""
    plan = two_metre_plan() if where == "unreachable" else circle_plan(frequency_hz=1.0,
                                                                      turns=0.5, ease_s=0.2)
    setup = prepare_run(plan, FAST, robot)
    controller = _FailingController(robot, FAST.ik_settings())
    controller.reset(setup.q_start)
    cls = _FailingShaper if where == "shaper" else CartesianShaper
    shaper = cls(setup.reference, setup.cartesian, FAST.junction_fraction)
    fail = {"qp": _FailingController.fail_at - 1, "shaper": setup.n_settle + 119,
            "unreachable": setup.n_settle + (setup.unreachable_tick or 0) - 1}[where]
    assert (setup.unreachable_tick is not None) == (where == "unreachable")
    if where != "qp":
        controller.fail_at = 10**9
    ahead = chain_cls(setup, shaper, controller, 10000, 64)
    for i in range(fail):
        ahead.target(i)
        ahead.command()
    calls = controller.calls
    if where == "qp":
        ahead.target(fail)
        with pytest.raises(QPInfeasibleError, match="injected"):
            ahead.command()
        expected_calls = fail + 1  # its batch stopped at the failing call
    else:
        with pytest.raises(ShapingError if where == "shaper" else Fault) as raised:
            ahead.target(fail)
        expected_calls = fail  # the failing tick's QP never ran
        if where == "unreachable":
            assert raised.value.kind == "unreachable" and raised.value.tick == fail
    if chain_cls is BatchedReference:
        assert calls == expected_calls
    else:  # the worker stopped after its failing tick: it ended on its own
        assert calls == 0 and ahead._worker._exited(block=True)
        assert ahead._worker._how == "exited with status 0"
        ahead.discard()
        # n_steps counts the QP's successful calls: the failing one is not one
        assert controller.n_steps == fail
    assert worker_processes() == []


def test_bad_batch_and_out_of_order_ticks_are_refused(robot):
    setup, controller, shaper = _chain(FAST, robot, circle_plan(turns=0.25, ease_s=0.1))
    with pytest.raises(ValueError, match="batch"):
        BatchedReference(setup, shaper, controller, 100, 0)
    ahead = BatchedReference(setup, shaper, controller, 100, 8)
    with pytest.raises(ValueError, match="before the first target"):
        ahead.command()
    with pytest.raises(ValueError, match="after tick"):
        ahead.target(1)


# -- whole runs ----------------------------------------------------------------------------------


def _run(monkeypatch, batch, plan, settings, robot, controller=FusedDiffIKController,
         shaper=CartesianShaper, inject=None, worker=False):
    """One run with ``batch`` ticks ahead (0: the loop's per-tick path), in a worker process
    if ``worker`` (however short the run); its result and its controller (counters)."""
    made = []
    settings = dataclasses.replace(settings, reference_worker=worker)
    monkeypatch.setattr(reference_pipelined, "MIN_WORKER_TICKS", 0)
    without_other_threads(monkeypatch)

    class Recorded(controller):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(loop_module, "REFERENCE_BATCH_TICKS", batch)
    monkeypatch.setattr(execution_module, "FusedDiffIKController", Recorded)
    monkeypatch.setattr(execution_module, "CartesianShaper", shaper)
    if inject is not None:  # SIGINT to this process before the plant's step number inject
        def signalling(self, torques):
            if self.n_steps == inject:
                os.kill(os.getpid(), signal.SIGINT)
            return _STEP(self, torques)

        monkeypatch.setattr(PandaSim, "step", signalling)
    result = execute(plan, settings, robot=robot)
    kind = "pipelined" if worker and batch else "batched" if batch else "per_tick"
    assert result.summary["reference"]["kind"] == kind
    cpu = result.cpu_s  # the chain's CPU time is the worker's, where it ran in one
    assert (cpu["reference_worker"] > 0) == (kind == "pipelined")
    assert cpu["total"] == result.summary["cpu_time_s"] == cpu["loop"] + cpu["reference_worker"]
    assert worker_processes() == []  # killed and reaped, whatever ended the run
    return result, made[0]


def _assert_same_run(batched, plain) -> None:
    """Equal logs, summaries and counters, but for the time taken and which chain ran."""
    (b, b_ctrl), (p, p_ctrl) = batched, plain
    keys = set(p.summary) - set(TIMING_KEYS) - {"reference", "settings"}
    assert set(b.summary) - set(TIMING_KEYS) - {"reference", "settings"} == keys
    for key in keys:
        assert b.summary[key] == p.summary[key], key
    assert ({**b.summary["settings"], "reference_worker": None}
            == {**p.summary["settings"], "reference_worker": None})
    assert b.summary["reference"]["batch_ticks"] >= 1
    assert set(b.log.arrays) == set(p.log.arrays)
    for name, array in p.log.arrays.items():
        if name not in TIMING:
            assert np.array_equal(b.log.arrays[name], array, equal_nan=True), name
    assert (b_ctrl.n_shortcut, b_ctrl.n_steps) == (p_ctrl.n_shortcut, p_ctrl.n_steps)
    # qp_solve_us is the tick's QP call, tick_us its shaping and QP: both where the QP ran.
    ran = p.log["qp_status"] == QP_OK
    assert np.array_equal(b.log["qp_solve_us"] > 0, ran)
    assert np.all(b.log["tick_us"][ran] >= b.log["qp_solve_us"][ran])


@pytest.mark.parametrize(("plant", "noise", "plan"), [
    ("ideal", 0.0, "circle"), ("panda", 2e-4, "circle"), ("ideal", 0.0, "oriented")])
def test_runs_are_the_per_tick_loops(monkeypatch, robot, plant, noise, plan):
    """Settle, track and finish on both plants, with encoder noise, with orientations:
    batches of the loop's size and of 7 give the per-tick loop's summary, log and counters."""
    settings = dataclasses.replace(FAST, plant=plant, measurement_noise_std=noise, seed=4)
    loaded = load_plan(CIRCLE) if plan == "circle" else oriented_plan(robot)
    plain = _run(monkeypatch, 0, loaded, settings, robot)
    assert plain[0].status == "ok"
    phases = set(np.unique(plain[0].log["phase"]))
    assert {SETTLE, TRACK, FINISH} <= phases
    for batch in (BATCH_TICKS, 7):
        for worker in (False, True):
            _assert_same_run(_run(monkeypatch, batch, loaded, settings, robot, worker=worker),
                             plain)


@pytest.mark.parametrize(("case", "status"), [
    ("qp", "qp_infeasible"), ("shaper", "shaping_error"), ("unreachable", "unreachable"),
    ("sigint", "interrupted"), ("collision", "collision"), ("short", "ok")])
def test_runs_that_stop_mid_batch_are_the_per_tick_loops(monkeypatch, robot, case, status):
    """A QP failure, a shaping error, an unreachable tick, SIGINT and a collision inside a
    batch of the loop's size (and of 7) stop the run at the per-tick loop's tick with its
    fault; a plan shorter than a batch (of 256, of 5000: longer than the run) runs as per
    tick."""
    settings, plan, kwargs = FAST, circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2), {}
    if case == "qp":
        kwargs["controller"] = _FailingController
    elif case == "shaper":
        kwargs["shaper"] = _FailingShaper
    elif case == "unreachable":
        plan = two_metre_plan()
    elif case == "sigint":
        kwargs["inject"] = 400
    elif case == "collision":
        settings, plan = dataclasses.replace(FAST, scene=(TABLE,)), descent_plan()
    else:
        plan = circle_plan(frequency_hz=0.5, turns=0.05, ease_s=0.1)  # 201 ticks
    plain = _run(monkeypatch, 0, plan, settings, robot, **kwargs)
    assert plain[0].status == status
    batches = (256, 5000) if case == "short" else (BATCH_TICKS, 7)
    if case == "short":
        assert prepare_run(plan, settings, robot).reference.n_steps < 256
    else:  # inside a batch, not at its first or last tick
        assert plain[0].summary["fault"]["tick"] % BATCH_TICKS not in (0, BATCH_TICKS - 1)
    for batch in batches:
        for worker in (False, True):
            batched = _run(monkeypatch, batch, plan, settings, robot, worker=worker, **kwargs)
            _assert_same_run(batched, plain)
