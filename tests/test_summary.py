"""summary.json: status, stop ratios and limit counts against hand computations; units."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from executor.execution import execute
from executor.runlog import PHASES, RunRecorder, column_units
from executor.summary import limit_violations, stop_ratios, units_of
from tests.executor_helpers import QUICK, tiny_plan, two_metre_plan

ALLOWED_UNITS = {"1", "ticks", "s", "Hz", "m", "mm", "rad", "rad/s", "rad/s^2", "deg", "us",
                 "m^2/s^4", "N", "m/s", "m/s^2", "m/s^3", "1/s", "1/s^2", "MB", "m^3"}


def synthetic_log(robot, n=6):
    rec = RunRecorder(n)
    rec.n = rec.n_completed = n
    rec.phase[:] = [PHASES.index(p) for p in ("track",) * 3 + ("stop",) * (n - 3)]
    lim = robot.limits
    rec.q[:] = 0.5 * (lim.q_min + lim.q_max)
    return rec, lim


def test_stop_ratios_and_limit_counts_by_hand(robot):
    rec, lim = synthetic_log(robot)
    dt = 1e-3
    rec.ddq[3, 1] = 0.5 * lim.a_max[1]
    rec.ddq[4, 1] = -0.25 * lim.a_max[1]          # jerk 0.75 a / dt between two stop ticks
    rec.ddq[2, 1] = 2.0 * lim.a_max[1]            # a violation, but not while stopping
    rec.dq[5, 6] = 0.9 * lim.v_max[6]
    rec.tau[4, 0] = -0.6 * lim.tau_max[0]
    rec.q[5, 3] = lim.q_max[3]                    # at the limit: ratio 1
    ratios = stop_ratios(rec.log(), lim, dt)
    assert ratios["stop_joint_acc_peak_ratio"] == pytest.approx(0.5)
    assert ratios["stop_joint_jerk_peak_ratio"] == pytest.approx(
        0.75 * lim.a_max[1] / dt / lim.j_max[1])
    assert ratios["stop_joint_vel_peak_ratio"] == pytest.approx(0.9)
    assert ratios["stop_torque_peak_ratio"] == pytest.approx(0.6)
    assert ratios["stop_joint_pos_peak_ratio"] == pytest.approx(1.0)
    assert ratios["stop_onset_joint_acc_peak_ratio"] == 0.0
    # One period of delay: row 3's acceleration is the last tracking torque's (reported on its
    # own), the jerk into row 4 (the brake's first torque) is the brake's.
    delayed = stop_ratios(rec.log(), lim, dt, delay_periods=1)
    assert delayed["stop_joint_acc_peak_ratio"] == pytest.approx(0.25)
    assert delayed["stop_onset_joint_acc_peak_ratio"] == pytest.approx(0.5)
    assert delayed["stop_joint_jerk_peak_ratio"] == ratios["stop_joint_jerk_peak_ratio"]
    assert delayed["stop_torque_peak_ratio"] == pytest.approx(0.6)
    rec.tau[3, 2] = 0.9 * lim.tau_max[2]          # in the inherited row only
    assert stop_ratios(rec.log(), lim, dt, 1)["stop_torque_peak_ratio"] == pytest.approx(0.6)
    assert stop_ratios(rec.log(), lim, dt)["stop_torque_peak_ratio"] == pytest.approx(0.9)
    from executor.limits import CartesianLimits

    counts = limit_violations(rec.log(), lim, CartesianLimits(1.7, 13.0, 6500.0), dt)
    assert counts["joint_acceleration"] == 1
    # Three steps of the acceleration exceed j_max dt: 0 -> 2a, 2a -> a/2, a/2 -> -a/4.
    assert counts["joint_jerk"] == 3
    assert sum(counts.values()) == 4


@pytest.fixture(scope="module")
def runs(robot, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    return {"ok": execute(tiny_plan(), QUICK, out / "ok", robot=robot),
            "fault": execute(two_metre_plan(), QUICK, out / "fault", robot=robot)}


@pytest.mark.parametrize("name", ["ok", "fault"])
def test_every_numeric_entry_has_a_unit(runs, name):
    result = runs[name]
    on_disk = json.loads((result.out_dir / "summary.json").read_text())
    units = on_disk["units"]
    assert units == units_of({k: v for k, v in on_disk.items() if k != "units"})
    leaves = {}

    def walk(value, path):
        if isinstance(value, dict):
            for key, item in value.items():
                if path == "" and key == "units":
                    continue
                walk(item, f"{path}.{key}" if path else key)
        elif isinstance(value, list):
            if value and all(isinstance(v, int | float) and not isinstance(v, bool)
                             for v in value):
                leaves[path] = value
            else:
                for j, item in enumerate(value):
                    walk(item, f"{path}.{j}")
        elif isinstance(value, int | float) and not isinstance(value, bool):
            leaves[path] = value

    walk(on_disk, "")
    assert set(leaves) == set(units)
    assert set(units.values()) <= ALLOWED_UNITS, set(units.values()) - ALLOWED_UNITS
    for path, unit in units.items():
        leaf = path.split(".")[-1] if not path.split(".")[-1].isdigit() else path.split(".")[-2]
        if leaf.endswith("_mm"):
            assert unit == "mm", path
        if leaf.endswith("_s") and not leaf.endswith("_m_s") and not leaf.endswith("_rad_s"):
            assert unit == "s", path
    assert units["tracking_rms_mm"] == "mm" and units["rate_hz"] == "Hz"
    assert units["settings.measurement_noise_std"] == "rad"
    assert units["planned_msa"] == "m^2/s^4"


def test_log_and_summary_agree_on_units(runs):
    result = runs["fault"]
    frame = pd.read_parquet(result.out_dir / "log.parquet")
    log_units = frame.attrs["units"]
    assert log_units == column_units()
    summary = json.loads((result.out_dir / "summary.json").read_text())
    units = summary["units"]
    # One unit per quantity: positions in m in both (the deviation's positions), the tracking
    # error in m in the log and in mm in the summary, where the name says so.
    assert units["deviation.tcp_pos_m"] == log_units["tcp_pos_x"] == "m"
    assert log_units["tracking_error"] == "m" and units["tracking_max_mm"] == "mm"
    assert summary["tracking_max_mm"] == pytest.approx(
        1e3 * frame["tracking_error"][frame["phase"] == "track"].max())
    assert units["fault.t_s"] == log_units["t"] == "s"
    assert summary["fault"]["t_s"] == pytest.approx(frame["t"].iloc[summary["fault"]["tick"]])
    assert units["stop_joint_acc_peak_ratio"] == "1"
    lim_acc = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
    stop = frame["phase"] == "stop"
    ddq = frame[[f"ddq_{j}" for j in range(1, 8)]][stop].to_numpy()
    assert summary["stop_joint_acc_peak_ratio"] == pytest.approx((np.abs(ddq) / lim_acc).max())
