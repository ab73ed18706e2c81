"""Plans, settings and assertions shared by the executor's test modules."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from executor.plan import Plan, circle_plan
from executor.settings import ExecutorSettings

ROOT = Path(__file__).resolve().parents[1]
CIRCLE = ROOT / "plans" / "circle.csv"
TABLE_TOUCH = ROOT / "plans" / "table_touch.csv"
FAST = ExecutorSettings(plant="ideal", settle_s=0.1, plots=False)
# For runs whose time scaling is beside the point: skips the IK pass along the plan.
QUICK = ExecutorSettings(plant="ideal", settle_s=0.1, plots=False, joint_time_scaling=False)
SUMMARY_KEYS = ("status", "tracking_rms_mm", "tracking_max_mm", "planned_msa", "executed_msa",
                "joint_acc_peak_ratio", "torque_peak_ratio", "time_scaling", "tick_us_median",
                "tick_us_p99", "real_time_factor", "n_limit_violations")
STOP_RATIOS = ("stop_joint_pos_peak_ratio", "stop_joint_vel_peak_ratio",
               "stop_joint_acc_peak_ratio", "stop_joint_jerk_peak_ratio",
               "stop_torque_peak_ratio")
TABLE = {"name": "table", "half_extents": [0.2, 0.2, 0.05], "position": [0.5, 0.0, 0.1],
         "collision": True}


def short_plan() -> Plan:
    return circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2)


def tiny_plan() -> Plan:
    return circle_plan(frequency_hz=1.0, turns=0.25, ease_s=0.1)


def descent_plan(depth: float = 0.25) -> Plan:
    """The TCP going straight down from 30 cm over 2 s (into :data:`TABLE` for depth 0.25 m)."""
    t = np.linspace(0.0, 2.0, 21)
    u = t / 2.0
    u = u * u * (3 - 2 * u)
    return Plan(t, np.array([0.5, 0.0, 0.3]) + np.outer(u, [0.0, 0.0, -depth]),
                source="descent")


def two_metre_plan() -> Plan:
    """A straight line 2 m out from a reachable start: it leaves the workspace."""
    t = np.linspace(0.0, 1.5, 16)
    s = t / 1.5
    s = s * s * (3 - 2 * s)
    return Plan(t, np.array([0.45, 0.05, 0.45]) + np.outer(s, [2.0, 0.0, 0.0]))


def assert_stopped_within_limits(result) -> None:
    """A complete run that ended braking, within every limit, at rest."""
    s, log = result.summary, result.log
    assert s["complete"] is True
    assert s["n_limit_violations"] == 0, s["limit_violations"]
    stop = log.phase_mask("stop")
    assert stop.any() and stop[-1], "the run must end braking"
    for key in STOP_RATIOS:
        assert 0.0 <= s[key] <= 1.0, (key, s[key])
    assert np.abs(log["dq"][-1]).max() < 0.02  # rad/s: at rest
    # The brake's reference velocity ends at zero.
    np.testing.assert_allclose(log["dq_cmd"][-1], 0.0, atol=1e-9)
