"""The metrics of a run: ``summary.json``, its status, deviation, limits and units.

Status (:mod:`executor.status`): the fault that stopped the arm if any; else ``deviated`` if the
executed TCP left the (time-scaled) plan by more than ``ExecutorSettings.max_deviation_m``
during tracking and finishing; else ``ok``. Every numeric entry has its unit in
``summary["units"]`` (dotted paths for nested entries); names ending in ``_mm`` are in mm
where the log has m.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from executor.faults import Fault
from executor.plan import Plan
from executor.prepare import RunSetup
from executor.runlog import QP_OK, RunLog
from executor.settings import ExecutorSettings
from executor.status import DEVIATED, OK

#: Units of the summary's numeric entries, by name (the last part of a dotted path); entries
#: not listed are dimensionless counts or ratios ("1").
UNITS = {
    "rate_hz": "Hz", "seed": "1", "n_ticks": "ticks", "duration_s": "s", "n_points": "1",
    "tick": "ticks", "t_s": "s", "time_scaling": "1", "ik_unreachable_at_s": "s",
    "tracked_s": "s", "tracking_rms_mm": "mm", "tracking_max_mm": "mm",
    "orientation_rms_deg": "deg", "orientation_max_deg": "deg",
    "shaping_max_deviation_mm": "mm", "planned_msa": "m^2/s^4", "shaped_msa": "m^2/s^4",
    "executed_msa": "m^2/s^4", "stop_s": "s", "final_joint_speed_max": "rad/s",
    "tick_us_median": "us", "tick_us_p99": "us", "qp_solve_us_median": "us",
    "sim_time_s": "s", "wall_time_s": "s", "cpu_time_s": "s", "estimate_rms_rad": "rad",
    "estimate_velocity_rms_rad_s": "rad/s", "max_mm": "mm", "rms_mm": "mm",
    "tolerance_mm": "mm", "shaped_from_plan_mm": "mm", "executed_from_shaped_mm": "mm",
    "tcp_pos_m": "m", "plan_pos_m": "m", "q_rad": "rad", "dq_rad_s": "rad/s",
    "tracking_error_m": "m", "normal_force_n": "N", "joint": "1", "distance_m": "m",
    "closing_m_s": "m/s", "n_contacts": "1",
    # settings
    "settle_s": "s", "finish_s": "s", "max_tracking_error_m": "m",
    "max_deviation_m": "m", "kp": "1/s^2", "kd": "1/s", "cartesian_v_max": "m/s",
    "cartesian_a_max": "m/s^2", "cartesian_j_max": "m/s^3", "measurement_noise_std": "rad",
    "estimator_accel_std": "rad/s^2", "max_plan_duration_s": "s", "max_log_mb": "MB",
    "half_extents": "m", "position": "m", "rgba": "1", "gain_q": "1", "gain_dq": "1/s",
    "n_limit_violations": "ticks",
    # IKSettings fields (settings.ik)
    "position_gain": "1/s", "orientation_gain": "1/s", "position_deceleration": "m/s^2",
    "orientation_deceleration": "rad/s^2", "posture_gain": "1/s", "dt": "s",
    "solver_tolerance": "rad/s", "position_margin": "rad", "manipulability_threshold": "m^3",
}
# Entries counted in ticks: every count under these.
_TICK_COUNTS = ("limit_violations",)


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


def executed_jerk(log: RunLog, dt: float) -> np.ndarray:
    """Joint jerk ``(ddq[i+1] - ddq[i]) / dt`` (rad/s^3), shape ``(n - 1, 7)``."""
    return np.diff(log["ddq"], axis=0) / dt


def limit_violations(log: RunLog, limits, cartesian, dt: float, rtol: float = 1e-5
                     ) -> dict[str, int]:
    """Ticks at which an executed or shaped quantity exceeds its limit, per kind.

    Joint positions, velocities, accelerations and jerks (executed, i.e. the plant's) and
    applied torques are checked against the robot's limits; the shaped reference's TCP velocity
    and acceleration norms against the Cartesian ones (during settle, track and finish).
    ``rtol`` forgives rounding and the relative disagreement between PyBullet's integration and
    Pinocchio's dynamics (about 4e-6 when a joint is commanded exactly at its acceleration
    limit).

    Parameters
    ----------
    log : RunLog
    limits : controllers.panda_description.PandaLimits
    cartesian : executor.limits.CartesianLimits
    dt : float
        Control period (s).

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
        "joint_jerk": count(np.abs(executed_jerk(log, dt)) > k * limits.j_max),
        "torque": count(np.abs(tau) > k * limits.tau_max),
        "cartesian_velocity": count(
            shaping & (np.linalg.norm(log["shaped_vel"], axis=1) > k * cartesian.v_max)),
        "cartesian_acceleration": count(
            shaping & (np.linalg.norm(log["shaped_acc"], axis=1) > k * cartesian.a_max)),
    }


def stop_ratios(log: RunLog, limits, dt: float, delay_periods: int = 0) -> dict[str, float]:
    """Peaks over the braking ticks, each against its limit (<= 1 is within the limits).

    Position: ``max |q - centre| / half range``; velocity, acceleration, jerk (between
    consecutive braking ticks) and applied torque: ``max |x| / x_max``.

    With a plant that delays its torque by ``delay_periods`` (``D``), the step of a log row
    acts the torque computed ``D`` rows before it: the first ``D`` braking rows' accelerations
    and torques are the last tracking commands' (docs/design.md, "Executor: brake"). They are
    the brake's inheritance, not its commands: the acceleration and torque ratios start at the
    row the brake's first torque acts in, the jerk at the change into it (the brake plans from
    the last command), and ``stop_onset_joint_acc_peak_ratio`` reports the inherited rows on
    their own (0 without a delay). Position and velocity count every braking row. Every row
    stays in :func:`limit_violations`, which counts the whole run.
    """
    stop = log.phase_mask("stop")
    own = stop.copy()
    if delay_periods > 0 and stop.any():
        first = int(np.argmax(stop))
        own[first:first + delay_periods] = False
    onset = stop & ~own
    q = log["q"][stop]
    centre, half = 0.5 * (limits.q_max + limits.q_min), 0.5 * (limits.q_max - limits.q_min)
    # Jerk pairs: both rows braking, the later one the brake's own.
    pairs = stop[:-1] & own[1:]
    return {
        "stop_joint_pos_peak_ratio": _peak_ratio(q - centre, half),
        "stop_joint_vel_peak_ratio": _peak_ratio(log["dq"][stop], limits.v_max),
        "stop_joint_acc_peak_ratio": _peak_ratio(log["ddq"][own], limits.a_max),
        "stop_joint_jerk_peak_ratio": _peak_ratio(executed_jerk(log, dt)[pairs], limits.j_max),
        "stop_torque_peak_ratio": _peak_ratio(log["tau"][own], limits.tau_max),
        "stop_onset_joint_acc_peak_ratio": _peak_ratio(log["ddq"][onset], limits.a_max),
    }


def deviation(log: RunLog, settings: ExecutorSettings, setup: RunSetup) -> dict[str, Any]:
    """How far the executed TCP left the (time-scaled) plan while tracking and finishing.

    Returns
    -------
    dict
        ``max_mm``, ``rms_mm`` and ``tolerance_mm``; at the worst tick: ``tick``, ``t_s``,
        ``tcp_pos_m``, ``plan_pos_m``, how much of it is the shaper's (``shaped_from_plan_mm``)
        and the tracking's (``executed_from_shaped_mm``); ``causes``, the reasons found.
    """
    mask = log.phase_mask("track") | log.phase_mask("finish")
    tolerance_mm = 1e3 * settings.max_deviation_m
    if not mask.any():
        return {"max_mm": 0.0, "rms_mm": 0.0, "tolerance_mm": tolerance_mm, "causes": []}
    ticks = np.flatnonzero(mask)
    err = log["tracking_error"][ticks]
    worst = int(ticks[np.argmax(err)])
    tcp, ref, shaped = log["tcp_pos"][worst], log["ref_pos"][worst], log["shaped_pos"][worst]
    shaped_mm = 1e3 * float(np.linalg.norm(shaped - ref))
    lag_mm = 1e3 * float(np.linalg.norm(tcp - shaped))
    causes = []
    scaling = setup.scaling
    if not settings.time_scaling:
        over = {k: v for k, v in scaling.ratios.items() if v > 1.0}
        causes.append("time scaling off" + (
            f": at its own timing the plan reaches {max(over.values()):.3g}x its "
            f"{max(over, key=over.get)} limit" if over else ""))
    n_shaped = int(np.count_nonzero(log["shaping_limited"][ticks]))
    if n_shaped and shaped_mm >= 0.5 * 1e3 * float(err.max()):
        causes.append(f"shaping limited: the shaped reference was {shaped_mm:.3g} mm from the "
                      f"plan there ({n_shaped} limited ticks)")
    tau_max = setup.robot.limits.tau_max
    n_torque = int(np.count_nonzero((np.abs(log["tau_cmd"][ticks]) > tau_max).any(axis=1)))
    if n_torque:
        causes.append(f"torque saturated on {n_torque} ticks")
    n_command = int(np.count_nonzero(log["command_limited"][ticks]))
    if n_command:
        causes.append(f"acceleration command cut to the joint limits on {n_command} ticks")
    if settings.measurement_noise_std > 0:
        causes.append(f"measurement noise {settings.measurement_noise_std:g} rad")
    if not causes:
        causes.append(f"tracking lag: the arm was {lag_mm:.3g} mm from the shaped reference")
    return {
        "max_mm": 1e3 * float(err.max()),
        "rms_mm": 1e3 * float(np.sqrt(np.mean(err**2))),
        "tolerance_mm": tolerance_mm,
        "tick": worst, "t_s": float(log["t"][worst]),
        "tcp_pos_m": tcp.tolist(), "plan_pos_m": ref.tolist(),
        "shaped_from_plan_mm": shaped_mm, "executed_from_shaped_mm": lag_mm,
        "causes": causes,
    }


def summarize(plan: Plan, settings: ExecutorSettings, setup: RunSetup | None, log: RunLog,
              fault: Fault | None, extra: dict) -> dict:
    """The metrics of summary.json, all plain floats/ints/strings (no NaN), with units."""
    dt = settings.dt
    track = log.phase_mask("track")
    err = log["tracking_error"][track]
    n = len(log)
    summary: dict[str, Any] = {
        "status": OK if fault is None else fault.kind,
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
                            "message": fault.message, **fault.detail}
    if setup is None:
        # The arm never moved: nothing was tracked or timed, no limit could be exceeded.
        summary.update({key: None for key in (
            "tracking_rms_mm", "tracking_max_mm", "planned_msa", "executed_msa",
            "tick_us_median", "tick_us_p99", "real_time_factor")})
        summary.update({"time_scaling": 1.0, "joint_acc_peak_ratio": 0.0,
                        "torque_peak_ratio": 0.0, "n_limit_violations": 0,
                        "stop_joint_acc_peak_ratio": 0.0, **extra})
        summary["units"] = units_of(summary)
        return summary
    lim = setup.robot.limits
    scaling = setup.scaling
    violations = limit_violations(log, lim, setup.cartesian, dt)
    stop = log.phase_mask("stop")
    wall, cpu = extra.pop("wall_s", 0.0), extra.pop("cpu_s", 0.0)
    off_plan = deviation(log, settings, setup)
    if fault is None and off_plan["max_mm"] > off_plan["tolerance_mm"]:
        summary["status"] = DEVIATED
        summary["message"] = (f"the executed TCP was {off_plan['max_mm']:.3g} mm from the plan "
                              f"at t = {off_plan['t_s']:.3f} s (tolerance "
                              f"{off_plan['tolerance_mm']:.3g} mm): "
                              + "; ".join(off_plan["causes"]))
    estimate_error = log["q_est"] - log["q"]
    summary.update({
        "time_scaling": scaling.factor,
        "time_scaling_binding": scaling.binding,
        "time_scaling_ratios": scaling.ratios,
        "time_scaling_note": scaling.describe(),
        "ik_unreachable_at_s": setup.unreachable_at_s,
        "deviation": off_plan,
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
        "joint_jerk_peak_ratio": _peak_ratio(executed_jerk(log, dt), lim.j_max),
        "torque_peak_ratio": _peak_ratio(log["tau"], lim.tau_max),
        "torque_demand_peak_ratio": _peak_ratio(log["tau_cmd"], lim.tau_max),
        "n_torque_saturated_ticks": int(np.count_nonzero(
            (np.abs(log["tau_cmd"]) > lim.tau_max).any(axis=1))),
        "n_command_limited_ticks": int(np.count_nonzero(log["command_limited"])),
        "n_limit_violations": int(sum(violations.values())),
        "limit_violations": violations,
        "stop_s": float(np.count_nonzero(stop) * dt),
        **stop_ratios(log, lim, dt, int(extra.get("plant", {}).get("delay_periods", 0))),
        "estimate_rms_rad": float(np.sqrt(np.mean(estimate_error**2))) if n else 0.0,
        "estimate_velocity_rms_rad_s": float(np.sqrt(np.mean((log["dq_est"] - log["dq"])**2)))
        if n else 0.0,
        "final_joint_speed_max": float(np.abs(log["dq"][-1]).max()) if n else 0.0,
        "tick_us_median": float(np.median(log["tick_us"])) if n else None,
        "tick_us_p99": float(np.percentile(log["tick_us"], 99)) if n else None,
        "qp_solve_us_median": float(np.median(log["qp_solve_us"][log["qp_status"] == QP_OK]))
        if np.any(log["qp_status"] == QP_OK) else None,
        "sim_time_s": n * dt,
        "wall_time_s": wall,
        "real_time_factor": n * dt / wall if wall > 0 else None,
        # CPU time is immune to other processes preempting this one on a shared machine; with
        # the chain in a worker process, the worker's is in it too (the work done, not the
        # loop's share).
        "cpu_time_s": cpu,
        "real_time_factor_cpu": n * dt / cpu if cpu > 0 else None,
        **extra,
    })
    summary["units"] = units_of(summary)
    return summary


def units_of(summary: dict) -> dict[str, str]:
    """``dotted path -> unit`` of every numeric entry of ``summary`` (lists by their path)."""
    units: dict[str, str] = {}

    def walk(value: object, path: str, name: str, counts: bool) -> None:
        if isinstance(value, dict):
            for key, item in value.items():
                walk(item, f"{path}.{key}" if path else key, key,
                     counts or key in _TICK_COUNTS)
        elif isinstance(value, list | tuple):
            if value and all(isinstance(v, int | float) and not isinstance(v, bool)
                             for v in value):
                units[path] = _unit(name, counts)
            else:
                for j, item in enumerate(value):
                    walk(item, f"{path}.{j}", name, counts)
        elif isinstance(value, int | float) and not isinstance(value, bool):
            units[path] = _unit(name, counts)

    walk(summary, "", "", False)
    return units


def _unit(name: str, counts: bool) -> str:
    if counts or name.endswith("_ticks"):
        return "ticks"
    if name in UNITS:
        return UNITS[name]
    for suffix, unit in (("_mm", "mm"), ("_us", "us"), ("_s", "s"), ("_hz", "Hz"),
                         ("_m", "m"), ("_rad", "rad"), ("_deg", "deg")):
        if name.endswith(suffix):
            return unit
    return "1"


def _peak_ratio(values: np.ndarray, limit: np.ndarray) -> float:
    return float((np.abs(values) / limit).max()) if values.size else 0.0


__all__ = ["UNITS", "deviation", "executed_jerk", "limit_violations",
           "mean_squared_acceleration", "stop_ratios", "summarize", "units_of"]
