"""The metrics of a run: ``summary.json``, mean squared acceleration and limit violations."""

from __future__ import annotations

from typing import Any

import numpy as np

from executor.faults import Fault
from executor.plan import Plan
from executor.prepare import RunSetup
from executor.runlog import QP_OK, RunLog
from executor.settings import ExecutorSettings


def mean_squared_acceleration(acc: np.ndarray) -> float:
    """MSA, the mean over time of ``||acc||^2`` (paper Sect. 4), in m^2/s^4.

    Parameters
    ----------
    acc : numpy.ndarray, shape (n_steps, 3)
        Accelerations on a uniform time grid (m/s^2).

    Returns
    -------
    float
        0 for an empty array.
    """
    if acc.shape[0] == 0:
        return 0.0
    return float(np.mean(np.sum(acc**2, axis=1)))


def limit_violations(log: RunLog, limits, cartesian, rtol: float = 1e-5) -> dict[str, int]:
    """Ticks at which an executed or shaped quantity exceeds its limit, per kind.

    Joint positions, velocities, accelerations (executed) and applied torques are checked
    against the robot's limits; the shaped reference's TCP velocity and acceleration norms
    against the Cartesian ones (during settle, track and finish). ``rtol`` forgives rounding
    and the relative disagreement between PyBullet's integration and Pinocchio's dynamics
    (about 4e-6 when a joint is commanded exactly at its acceleration limit).

    Parameters
    ----------
    log : RunLog
    limits : controllers.panda.PandaLimits
    cartesian : executor.limits.CartesianLimits

    Returns
    -------
    dict of str to int
    """
    k = 1.0 + rtol
    q, dq, ddq, tau = log["q"], log["dq"], log["ddq"], log["tau"]
    shaping = ~log.phase_mask("stop")

    def count(mask: np.ndarray) -> int:
        return int(np.count_nonzero(mask.any(axis=1) if mask.ndim == 2 else mask))

    return {
        "joint_position": count((q < limits.q_min - rtol) | (q > limits.q_max + rtol)),
        "joint_velocity": count(np.abs(dq) > k * limits.v_max),
        "joint_acceleration": count(np.abs(ddq) > k * limits.a_max),
        "torque": count(np.abs(tau) > k * limits.tau_max),
        "cartesian_velocity": count(
            shaping & (np.linalg.norm(log["shaped_vel"], axis=1) > k * cartesian.v_max)),
        "cartesian_acceleration": count(
            shaping & (np.linalg.norm(log["shaped_acc"], axis=1) > k * cartesian.a_max)),
    }



def summarize(plan: Plan, settings: ExecutorSettings, setup: RunSetup | None, log: RunLog,
              fault: Fault | None, extra: dict) -> dict:
    """The metrics of summary.json, all plain floats/ints/strings (no NaN)."""
    dt = 1.0 / settings.rate_hz
    track = log.phase_mask("track")
    err = log["tracking_error"][track]
    n = len(log)
    summary: dict[str, Any] = {
        "status": "ok" if fault is None else fault.kind,
        "complete": True,
        "message": "" if fault is None else fault.message,
        "plan": {"source": plan.source, "n_points": plan.n_points,
                 "duration_s": plan.duration, "oriented": plan.orientation is not None},
        "rate_hz": settings.rate_hz, "solver": settings.solver, "seed": settings.seed,
        "n_ticks": n,
        # Everything needed to re-run or render the run (scene included).
        "settings": settings.as_dict(),
    }
    if fault is not None:
        summary["fault"] = {"kind": fault.kind, "tick": int(fault.tick),
                            "t_s": float(log["t"][fault.tick]) if fault.tick < n else None,
                            "message": fault.message}
    if setup is None:
        # The arm never moved: nothing was tracked or timed, no limit could be exceeded.
        summary.update({key: None for key in (
            "tracking_rms_mm", "tracking_max_mm", "planned_msa", "executed_msa",
            "tick_us_median", "tick_us_p99", "real_time_factor")})
        summary.update({"time_scaling": 1.0, "joint_acc_peak_ratio": 0.0,
                        "torque_peak_ratio": 0.0, "n_limit_violations": 0})
        return summary
    lim = setup.robot.limits
    scaling = setup.scaling
    violations = limit_violations(log, lim, setup.cartesian)
    stop = log.phase_mask("stop")
    wall, cpu = extra.pop("wall_s", 0.0), extra.pop("cpu_s", 0.0)
    summary.update({
        "time_scaling": scaling.factor,
        "time_scaling_binding": scaling.binding,
        "time_scaling_ratios": scaling.ratios,
        "time_scaling_note": scaling.describe(),
        "ik_unreachable_at_s": setup.unreachable_at_s,
        "tracked_s": float(np.count_nonzero(track) * dt),
        "tracking_rms_mm": float(1e3 * np.sqrt(np.mean(err**2))) if err.size else None,
        "tracking_max_mm": float(1e3 * err.max()) if err.size else None,
        "orientation_rms_deg": float(np.degrees(np.sqrt(np.mean(
            log["orientation_error"][track] ** 2)))) if err.size else None,
        "orientation_max_deg": float(np.degrees(log["orientation_error"][track].max()))
        if err.size else None,
        "shaping_max_deviation_mm": float(1e3 * np.linalg.norm(
            log["shaped_pos"][track] - log["ref_pos"][track], axis=1).max()) if err.size
        else None,
        "planned_msa": mean_squared_acceleration(log["ref_acc"][track]),
        "shaped_msa": mean_squared_acceleration(log["shaped_acc"][track]),
        "executed_msa": mean_squared_acceleration(log["tcp_acc"][track]),
        "joint_vel_peak_ratio": _peak_ratio(log["dq"], lim.v_max),
        "joint_acc_peak_ratio": _peak_ratio(log["ddq"], lim.a_max),
        "torque_peak_ratio": _peak_ratio(log["tau"], lim.tau_max),
        "torque_demand_peak_ratio": _peak_ratio(log["tau_cmd"], lim.tau_max),
        "n_torque_saturated_ticks": int(np.count_nonzero(
            (np.abs(log["tau_cmd"]) > lim.tau_max).any(axis=1))),
        "n_limit_violations": int(sum(violations.values())),
        "limit_violations": violations,
        "stop_s": float(np.count_nonzero(stop) * dt),
        "stop_joint_acc_peak_ratio": _peak_ratio(log["ddq"][stop], lim.a_max),
        "final_joint_speed_max": float(np.abs(log["dq"][-1]).max()) if n else 0.0,
        "tick_us_median": float(np.median(log["tick_us"])) if n else None,
        "tick_us_p99": float(np.percentile(log["tick_us"], 99)) if n else None,
        "qp_solve_us_median": float(np.median(log["qp_solve_us"][log["qp_status"] == QP_OK]))
        if np.any(log["qp_status"] == QP_OK) else None,
        "sim_time_s": n * dt,
        "wall_time_s": wall,
        "real_time_factor": n * dt / wall if wall > 0 else None,
        # CPU time is immune to other processes preempting this one on a shared machine.
        "cpu_time_s": cpu,
        "real_time_factor_cpu": n * dt / cpu if cpu > 0 else None,
        **extra,
    })
    return summary


def _peak_ratio(values: np.ndarray, limit: np.ndarray) -> float:
    return float((np.abs(values) / limit).max()) if values.size else 0.0


__all__ = ["limit_violations", "mean_squared_acceleration", "summarize"]
