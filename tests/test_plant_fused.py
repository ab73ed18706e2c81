"""The fused step of the realistic plant against the plain one (``executor/plant_fused.py``).

The reference is :class:`executor.plant_panda.PandaPlant`, whose staged step (rate box, torque
limits, friction law, then the simulator's own step) is what the other plant tests check
against independent computations. Here the fused step must give the same numbers bit for bit,
step by step under random commands and on whole noise-free runs of the shipped plans.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

from executor import execute
from executor.errors import SimulationError
from executor.plan import load_plan
from executor.plant_friction import GazFriction
from executor.plant_fused import FusedPandaPlant
from executor.plant_panda import PandaPlant
from executor.plants import PLANTS, make_plant, panda_plant
from executor.settings import ExecutorSettings
from executor.sim import PandaSim
from tests.executor_helpers import CIRCLE, TABLE_TOUCH

#: The log's timing columns: wall-clock measurements, different in every run.
TIMINGS = {"qp_solve_us", "tick_us"}


def _pair(robot, **kw):
    settings = ExecutorSettings(plant="panda", **kw)
    return panda_plant(settings, robot, PandaPlant), panda_plant(settings, robot)


def test_the_preset_builds_the_fused_plant(robot):
    with make_plant(ExecutorSettings(plant="panda"), robot) as plant:
        assert type(plant) is FusedPandaPlant


def test_the_friction_constants_are_the_laws(robot):
    a, phi, alpha, offset = GazFriction([1.1] * 7).per_joint()
    np.testing.assert_array_equal(a, 1.1 * np.asarray(GazFriction().a))
    np.testing.assert_allclose(offset, np.asarray(a) / (1 + np.exp(-np.asarray(alpha)
                                                                   * np.asarray(phi))),
                               rtol=1e-15)


@pytest.mark.parametrize("mismatch", [0.0, 0.3])
def test_the_fused_step_is_the_plain_step_bit_for_bit(robot, mismatch):
    """Random commands from within the rate box to far beyond the torque limits (around the
    torque that holds the arm, so that it stays in the workspace), resets with random
    velocities, steps with and without reading the state in between, lists and arrays."""
    rng = np.random.default_rng(3)
    plain, fused = _pair(robot, mismatch=mismatch)
    n_rate = n_limit = 0
    with plain, fused:
        for episode in range(4):
            q = rng.uniform(robot.limits.q_min + 0.3, robot.limits.q_max - 0.3)
            dq = rng.uniform(-1.5, 1.5, 7)
            plain.reset(q, dq)
            fused.reset(q, dq)
            previous = None
            for k in range(120):
                hold = pin.rnea(robot.model, robot.data, q, dq, -10.0 * dq)
                # Small changes (inside the 1 N m rate box), larger ones, now and then far
                # beyond the limits (the rate box then cuts them to 1 N m a step).
                scale = 200.0 if k % 10 == 9 else (0.3, 3.0)[k % 2]
                tau = hold + rng.normal(0.0, scale, 7)
                if 40 <= k < 65:  # held far beyond: the rate box ramps up to the limits
                    tau = np.where(np.arange(7) % 2, 200.0, -200.0) * (-1) ** episode
                cmd = tau if episode % 2 else tau.tolist()
                acting = fused.step(cmd)
                assert plain.step(cmd) == acting
                n_limit += int(np.any(np.abs(acting) == fused.tau_max))
                if k:
                    n_rate += int(np.any(np.abs(np.subtract(acting, previous)) > 1 - 1e-9))
                previous = acting
                assert plain.friction_last == fused.friction_last
                if k % 5:  # else the next step reads the velocity itself
                    state = plain.state()
                    assert fused.state() == state
                    assert fused._dq == plain._dq == state[1]  # kept for the friction
                    q, dq = np.array(state[0]), np.array(state[1])
            assert plain.state() == fused.state()
            assert plain.n_steps == fused.n_steps
    assert n_rate > 50 and n_limit > 0  # both limits were exercised


def test_the_fused_step_refuses_what_the_plain_one_refuses(robot):
    plain, fused = _pair(robot)
    with plain, fused:
        for bad in ([np.nan] * 7, [0.0] * 6, [0.0] * 6 + [np.inf]):
            for plant in (plain, fused):
                plant.reset(robot.q_neutral)
                with pytest.raises(SimulationError, match="finite joint torques"):
                    plant.step(bad)


def test_a_runaway_arm_is_a_simulation_error_in_both(robot):
    """Beyond about -41 rad/s on joint 6 the law's exp overflows: a typed error, not a crash,
    and both plants leave the interface alike (the new command in flight, the torque acting)."""
    plain, fused = _pair(robot)
    dq = np.zeros(7)
    dq[5] = -60.0
    with plain, fused:
        for plant in (plain, fused):
            plant.reset(robot.q_neutral)
            plant.step(np.full(7, 0.5))
            PandaSim.reset(plant, robot.q_neutral, dq)  # teleport, the history kept
            with pytest.raises(SimulationError, match="ran away"):
                plant.step(np.full(7, 5.0))
        assert plain._acting == fused._acting == [0.5] * 7
        assert plain._pending == fused._pending == [5.0] * 7
        assert plain.friction_last == fused.friction_last
        assert plain.n_steps == fused.n_steps == 1


def _run(robot, plan, cls):
    settings = ExecutorSettings(plant="panda", plots=False)
    assert settings.measurement_noise_std == 0.0  # noise-free: the runs are deterministic
    saved = PLANTS["panda"]
    PLANTS["panda"] = functools.partial(panda_plant, cls=cls)
    try:
        return execute(plan, settings, robot=robot)
    finally:
        PLANTS["panda"] = saved


@pytest.mark.parametrize("path", [CIRCLE, TABLE_TOUCH], ids=["circle", "table_touch"])
def test_a_run_on_the_fused_plant_is_the_run_on_the_plain_one(robot, path):
    plan = load_plan(path)
    plain, fused = _run(robot, plan, PandaPlant), _run(robot, plan, FusedPandaPlant)
    assert fused.summary["status"] == plain.summary["status"]
    assert fused.summary["plant"] == plain.summary["plant"]
    assert fused.summary["n_ticks"] == plain.summary["n_ticks"] > 1000
    for name in ("tracking_rms_mm", "n_limit_violations"):
        assert fused.summary[name] == plain.summary[name]
    assert set(fused.log.arrays) == set(plain.log.arrays)
    for name in sorted(set(plain.log.arrays) - TIMINGS):
        expected = plain.log[name]
        got = fused.log[name]
        if np.issubdtype(expected.dtype, np.floating):
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12, err_msg=name)
        else:
            np.testing.assert_array_equal(got, expected, err_msg=name)
