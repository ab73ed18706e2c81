"""One joint-control command alone, plain class and fast path, on each preset's controller.

Part of ``bench/executor_bench.py`` (its ``joint_command_us``): CPU time per call of
:meth:`executor.joint_control.JointTorqueControl.command` and of the loop's
:class:`executor.joint_control_fused.FusedJointTorqueControl`, in alternating rounds.
"""

from __future__ import annotations

import time

import numpy as np

from controllers.panda import PandaModel
from executor.joint_control import JointTorqueControl
from executor.joint_control_fused import FusedJointTorqueControl
from executor.plants import controller_friction, controller_observer, controller_rate_limit
from executor.settings import ExecutorSettings


def joint_command_us(robot: PandaModel, rounds: int, n_calls: int = 3000) -> dict:
    """Median CPU time of one joint-control command (µs) on the ideal and the panda preset's
    controller, plain class and fast path, in alternating rounds; the same ticks for all (near
    the neutral pose, small velocity noise: the torque QP does not run)."""
    rng = np.random.default_rng(0)
    q = robot.q_neutral.tolist()
    ticks = [(q, (0.05 + 1e-3 * rng.standard_normal(robot.nq)).tolist(), q, [0.05] * robot.nq,
              [0.05] * robot.nq) for _ in range(64)]
    controls = {}
    for preset in ("ideal", "panda"):
        settings = ExecutorSettings(plant=preset)
        for name, cls in (("plain", JointTorqueControl), ("fused", FusedJointTorqueControl)):
            controls[f"{preset}_{name}"] = cls(
                robot, settings.kp, settings.kd, settings.dt, controller_friction(settings),
                controller_rate_limit(settings), controller_observer(settings, robot,
                                                                     settings.dt))
    times: dict[str, list[float]] = {name: [] for name in controls}
    for _ in range(rounds):
        for name, control in controls.items():
            control.reset()
            t0 = time.process_time()
            for k in range(n_calls):
                control.command(*ticks[k % 64])
            times[name].append(1e6 * (time.process_time() - t0) / n_calls)
    med = {name: float(np.median(values)) for name, values in times.items()}
    return {**{f"{name}_us": round(value, 2) for name, value in med.items()},
            "panda_fused_vs_plain_ratio": round(med["panda_fused"] / med["panda_plain"], 3),
            "ideal_fused_vs_plain_ratio": round(med["ideal_fused"] / med["ideal_plain"], 3),
            "panda_vs_ideal_fused_ratio": round(med["panda_fused"] / med["ideal_fused"], 3),
            "panda_vs_ideal_plain_ratio": round(med["panda_plain"] / med["ideal_plain"], 3)}


__all__ = ["joint_command_us"]
