"""The safety contract under encoder noise on the realistic plant (the default a user gets): the
observer's residual passes outside the clip, the margins keep the arm within its limits; the
brake stays within them from a stop forced mid-plan; noise-free runs are untouched."""

from __future__ import annotations

import numpy as np
import pytest

import executor.execution as execution_module
import executor.loop as loop_module
from executor.disturbance import OBSERVER_TIME_CONSTANT_S
from executor.errors import SettingsError
from executor.execution import execute
from executor.joint_control import JointTorqueControl
from executor.noise_margin import noise_margins
from executor.plan import Plan, circle_plan, load_plan
from executor.sensing import DEFICIT_STEP_STD, deficit_kalman_gain
from executor.settings import ExecutorSettings
from executor.status import FAULTS
from tests.executor_helpers import CIRCLE, ROOT, STOP_RATIOS, TABLE_TOUCH, short_plan
from tests.test_noise import NOISE_LEVELS

PANDA = ExecutorSettings(plant="panda", plots=False, seed=3)


def _circle() -> Plan:
    """The shipped circle (``circle_plan()``: 10 cm, 0.25 Hz, eased over 1 s at both ends)
    with half a turn instead of two, for the suite's time: 3 s instead of 9. (Cutting the
    shipped file short instead ends the plan moving, and the finish phase's hard stop exceeds
    the acceleration limit at a friction reversal with or without noise.)"""
    plan = circle_plan(turns=0.5)
    shipped = load_plan(CIRCLE)
    np.testing.assert_allclose(plan.position[:100], shipped.position[:100], atol=1e-12)
    return plan


def _assert_within_limits(s: dict) -> None:
    assert s["status"] == "ok" or s["status"] in FAULTS, s["message"]
    assert s["n_limit_violations"] == 0, s["limit_violations"]
    for key in STOP_RATIOS:
        assert s[key] <= 1.0, key


@pytest.mark.parametrize("sigma", NOISE_LEVELS)
@pytest.mark.parametrize("name", ["circle", "table_touch"])
def test_noisy_runs_on_the_panda_plant_stay_within_every_limit(robot, name, sigma):
    plan = _circle() if name == "circle" else load_plan(TABLE_TOUCH)
    result = execute(plan, ExecutorSettings(**{**PANDA.as_dict(), "measurement_noise_std":
                                               sigma}), robot=robot)
    s = result.summary
    _assert_within_limits(s)
    assert s["status"] == "ok", s["message"]
    # The commands stayed within the narrowed box (kept limits less the margin of the
    # deficit filter the realistic plant's sensing uses under noise).
    gain = deficit_kalman_gain(sigma, PANDA.estimator_accel_std, DEFICIT_STEP_STD, PANDA.dt)
    margin = noise_margins(sigma, gain, OBSERVER_TIME_CONSTANT_S, PANDA.dt)[0]
    assert margin > 0.0
    ddq_cmd = np.abs(result.log["ddq_cmd"])
    assert np.all(ddq_cmd <= 0.98 * robot.limits.a_max - margin + 1e-12)


@pytest.mark.parametrize("max_error", [3e-5, 5e-5])
def test_a_stop_forced_mid_plan_brakes_within_every_limit(robot, max_error):
    """The feeding plan with a watchdog tolerance below its tracking error: the observer's
    lag grows while braking (it exceeded the acceleration limit by 0.2 % and 3.8 % with the
    tracking box, docs/design.md)."""
    result = execute(load_plan(ROOT / "plans" / "feeding.csv"),
                     ExecutorSettings(**{**PANDA.as_dict(), "max_tracking_error_m": max_error}),
                     robot=robot)
    s = result.summary
    assert s["status"] in FAULTS and result.log.phase_mask("stop").any()
    _assert_within_limits(s)


def test_noise_free_panda_runs_are_the_controller_without_margins(robot, monkeypatch):
    """A noise-free run (margins 0) against the same run with the joint control built as
    before the margins existed (no margin arguments): every logged array is equal, bit for
    bit (timings aside)."""
    plan = short_plan()
    seen = []

    def without_margins(*args):
        seen.append(args[7:])
        return JointTorqueControl(*args[:7])

    first = execute(plan, PANDA, robot=robot)
    monkeypatch.setattr(loop_module, "JointTorqueControl", without_margins)
    second = execute(plan, PANDA, robot=robot)
    assert seen == [(0.0, 0.0)] and first.summary["status"] == "ok"
    timings = {"qp_solve_us", "tick_us"}
    for name, array in first.log.arrays.items():
        if name not in timings:
            assert np.array_equal(array, second.log.arrays[name], equal_nan=True), name


def test_an_estimator_too_loose_for_the_margins_is_a_typed_error(robot, monkeypatch):
    """A deficit filter modelling 50 rad/s^2 of deficit change per tick is fast and the
    observer's noise (8.7 rad/s^2 at k std) larger than joint 2's box: refused before anything
    runs. (The filter's unknown acceleration no longer can: a larger one makes the deficit
    state, and the observer, quieter.)"""
    settings = ExecutorSettings(**{**PANDA.as_dict(), "measurement_noise_std": 1e-4})
    gain = deficit_kalman_gain(1e-4, settings.estimator_accel_std, 50.0, settings.dt)
    assert noise_margins(1e-4, gain, OBSERVER_TIME_CONSTANT_S, settings.dt)[0] > 7.35
    monkeypatch.setattr(execution_module, "controller_deficit_step", lambda _: 50.0)
    with pytest.raises(SettingsError, match="margins"):
        execute(short_plan(), settings, robot=robot)
