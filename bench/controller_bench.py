"""Control-tick cost of the differential-IK controller against pink, in one run.

One tick = input checks + kinematics + QP assembly + solve (the executor adds ruckig). Both
controllers track the same TCP circle from the ready pose at 1 kHz; ours and pink (FrameTask
on the TCP + PostureTask, configuration and velocity limits, solver DAQP) run in alternating
blocks so that machine noise hits both alike. Prints one JSON object; the target is a median
ratio pink / ours >= 2.5 with DAQP. That comparison, like the per-solver medians, runs the
fused controller with the solver called every tick (``unconstrained_shortcut=False``), as pink
does; ``ours_plain_daqp`` is the plain :class:`~controllers.DiffIKController` (tasks and
limits summed by ``build_qp``) and ``ours_daqp_shortcut`` the executor's default
(:class:`~controllers.FusedDiffIKController` skipping the solver on ticks where no limit is
active at the unconstrained optimum), in the same alternating blocks.

Usage: ``python bench/controller_bench.py [--ticks N] [--rounds R]``
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from controllers import (  # noqa: E402
    SUPPORTED_SOLVERS,
    DiffIKController,
    FusedDiffIKController,
    IKSettings,
    PandaModel,
)
from controllers.solvers import solver_options  # noqa: E402

TARGET_RATIO = 2.5


def circle(p0: np.ndarray, t: float, radius: float = 0.1, freq: float = 0.5):
    """TCP reference (m, m/s) on a horizontal circle through ``p0``."""
    ph = 2 * np.pi * freq * t
    w = 2 * np.pi * freq
    pos = p0 + radius * np.array([np.sin(ph), 1 - np.cos(ph), 0.0])
    vel = radius * w * np.array([np.cos(ph), np.sin(ph), 0.0])
    return pos, vel


class Ours:
    def __init__(self, robot: PandaModel, solver: str, shortcut: bool = False,
                 plain: bool = False) -> None:
        self.robot = robot
        settings = IKSettings(solver=solver, unconstrained_shortcut=shortcut)
        self.ctrl = (DiffIKController if plain else FusedDiffIKController)(robot, settings)
        self.q = robot.q_neutral.copy()
        self.ctrl.reset(self.q)
        self.p0 = robot.fk(self.q)[0]
        self.t = 0.0

    def tick(self) -> float:
        pos, vel = circle(self.p0, self.t)
        t0 = time.perf_counter()
        res = self.ctrl.step(self.q, pos, vel)
        elapsed = time.perf_counter() - t0
        self.q = res.q_next
        self.t += self.ctrl.settings.dt
        return elapsed


class Pink:
    def __init__(self, robot: PandaModel, settings: IKSettings) -> None:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask, PostureTask

        self.pin, self.pink, self.dt = pin, pink, settings.dt
        model = robot.model.copy()
        model.velocityLimit = robot.limits.v_max.copy()
        self.model = model
        self.q = robot.q_neutral.copy()
        self.conf = pink.Configuration(model, model.createData(), self.q)
        # pink's costs weigh the residual before squaring, and its gains are per step (x dt).
        self.frame = FrameTask(robot.tcp_frame, position_cost=1.0,
                               orientation_cost=float(np.sqrt(settings.orientation_weight)),
                               gain=settings.position_gain * settings.dt)
        self.posture = PostureTask(cost=float(np.sqrt(settings.posture_weight)),
                                   gain=settings.posture_gain * settings.dt)
        self.frame.set_target_from_configuration(self.conf)
        self.posture.set_target(self.q)
        self.R0 = self.conf.get_transform_frame_to_world(robot.tcp_frame).rotation.copy()
        self.p0 = robot.fk(self.q)[0]
        self.limits = [ConfigurationLimit(model), VelocityLimit(model)]
        self.damping = settings.damping
        self.t = 0.0

    def tick(self) -> float:
        pos, _ = circle(self.p0, self.t)
        t0 = time.perf_counter()
        self.conf.update(self.q)
        self.frame.set_target(self.pin.SE3(self.R0, pos))
        v = self.pink.solve_ik(self.conf, [self.frame, self.posture], self.dt, solver="daqp",
                               damping=self.damping, limits=self.limits)
        elapsed = time.perf_counter() - t0
        self.q = self.pin.integrate(self.model, self.q, v * self.dt)
        self.t += self.dt
        return elapsed


def qpsolvers_overhead(robot: PandaModel, n: int) -> dict:
    """Median time of the same assembled QPs through qpsolvers and through DAQP directly."""
    from ctypes import c_int

    import daqp
    import qpsolvers

    ours = Ours(robot, "daqp")
    opts = solver_options("daqp", ours.ctrl.settings.solver_tolerance)
    t_qps, t_raw = [], []
    for _ in range(n):
        ours.tick()
        prob = ours.ctrl.workspace.problem
        t0 = time.perf_counter()
        qpsolvers.solve_problem(prob, "daqp", **opts)
        t1 = time.perf_counter()
        daqp.solve(prob.P, prob.q, np.zeros((0, 7)), prob.ub, prob.lb, np.zeros(7, dtype=c_int),
                   **opts)
        t2 = time.perf_counter()
        t_qps.append(t1 - t0)
        t_raw.append(t2 - t1)
    return {"qpsolvers_daqp_median_us": stats(t_qps)["median_us"],
            "daqp_direct_median_us": stats(t_raw)["median_us"]}


def stats(times_s: list[float]) -> dict:
    us = 1e6 * np.asarray(times_s)
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "n_ticks": int(us.size)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=1000, help="ticks per block")
    parser.add_argument("--rounds", type=int, default=5, help="alternating blocks per side")
    args = parser.parse_args()

    robot = PandaModel()
    ours = Ours(robot, "daqp")
    fast = Ours(robot, "daqp", shortcut=True)
    plain = Ours(robot, "daqp", plain=True)
    pink_ctrl = Pink(robot, ours.ctrl.settings)
    for _ in range(50):  # warm-up: imports, caches, first allocations
        ours.tick()
        fast.tick()
        plain.tick()
        pink_ctrl.tick()
    fast.ctrl.n_steps = fast.ctrl.n_shortcut = 0
    t_ours, t_fast, t_plain, t_pink = [], [], [], []
    for _ in range(args.rounds):
        t_ours += [ours.tick() for _ in range(args.ticks)]
        t_fast += [fast.tick() for _ in range(args.ticks)]
        t_plain += [plain.tick() for _ in range(args.ticks)]
        t_pink += [pink_ctrl.tick() for _ in range(args.ticks)]

    per_solver = {"daqp": stats(t_ours)["median_us"]}
    for solver in SUPPORTED_SOLVERS:
        if solver == "daqp":
            continue
        other = Ours(robot, solver)
        n = args.ticks if solver != "osqp" else max(args.ticks // 5, 50)
        for _ in range(20):
            other.tick()
        per_solver[solver] = stats([other.tick() for _ in range(n)])["median_us"]

    s_ours, s_fast, s_pink = stats(t_ours), stats(t_fast), stats(t_pink)
    overhead = qpsolvers_overhead(robot, args.ticks)
    ratio = s_pink["median_us"] / s_ours["median_us"]
    print(json.dumps({
        "bench": "controller_tick",
        "tick": "input checks + kinematics + QP assembly + solve, 7-DoF Panda, 1 kHz",
        "solve_path": "ours_daqp and solver_median_us: solver every tick (shortcut off)",
        "ours_daqp": s_ours,
        "pink_daqp": s_pink,
        "ours_plain_daqp": stats(t_plain),
        "speedup_vs_pink_plain": s_pink["median_us"] / stats(t_plain)["median_us"],
        "speedup_vs_pink": ratio,
        # The default controller: the solver is skipped where no limit is active.
        "ours_daqp_shortcut": dict(s_fast, shortcut_fraction=fast.ctrl.n_shortcut
                                   / fast.ctrl.n_steps),
        "speedup_vs_pink_shortcut": s_pink["median_us"] / s_fast["median_us"],
        # For information: on a shared machine the p99 is dominated by preemption.
        "speedup_vs_pink_p99": s_pink["p99_us"] / s_ours["p99_us"],
        "target_speedup": TARGET_RATIO,
        "solver_median_us": per_solver,
        "qp_call": overhead,
        "targets_met": bool(ratio >= TARGET_RATIO),
    }, indent=2))


if __name__ == "__main__":
    main()
