"""Reliability suite of the executor: hundreds of random and faulty runs; prints one JSON object.

Every case is drawn from one seed (``--seed``) and executed into a fresh run folder:

- ``random``: random plans (circles, lines, figure eights, splines through random points,
  table-touch strokes) at speeds from slow to several times past the limits, encoder noise
  from 0 to 3e-3 rad, time scaling on or off;
- on the panda plant, a quarter of every kind's cases with the friction feedforward on
  (``friction_feedforward``, drawn from the case's seed on a stream of its own, so the other
  draws are those without it);
- ``nan_state``: the simulator's joint state turns NaN at a random tick;
- ``nan_plan``: a plan file with a NaN row (refused as bad input before anything runs);
- ``unreachable``: a plan that leaves the workspace;
- ``qp_failure``: the QP raises (infeasible or failed) at a random tick;
- ``collision``: the TCP driven down into a collidable table box at a random place and speed;
- ``sigint``: SIGINT at a random tick, in process; and a few ``python -m executor track``
  processes interrupted from outside (``sigint_cli``).

It counts runs, statuses and faults by kind, the limit violations of every braking phase (the
``stop_*`` ratios above 1: must be 0), limit violations outside stops (for information), the
logs that load (``pandas.read_parquet``, as many rows as ticks, marked complete: must be all)
and the folders that are consistent (complete manifest, no foreign or leftover files, the
summary's status the run's: must be all). Cases run in parallel (joblib, ``--jobs``).

Usage: ``python bench/reliability_bench.py [--runs N] [--jobs J] [--seed S] [--plant P]
[--list-violations]``
(P: panda, the realistic plant the command line runs by default, or ideal)
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import functools
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pandas as pd  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402
from tqdm import tqdm  # noqa: E402

import executor.execution as execution_module  # noqa: E402
from controllers.diffik_fused import FusedDiffIKController  # noqa: E402
from controllers.errors import QPError, QPInfeasibleError  # noqa: E402
from controllers.panda import PandaModel  # noqa: E402
from executor import ExecutorSettings, Plan, execute, load_plan  # noqa: E402
from executor.errors import PlanError  # noqa: E402
from executor.plant_fused import FusedPandaPlant  # noqa: E402
from executor.plant_panda import PandaPlant  # noqa: E402
from executor.runfolder import foreign_files, read_manifest, staging_path  # noqa: E402
from executor.sim import PandaSim  # noqa: E402
from executor.status import FAULTS  # noqa: E402

STOP_RATIOS = ("stop_joint_pos_peak_ratio", "stop_joint_vel_peak_ratio",
               "stop_joint_acc_peak_ratio", "stop_joint_jerk_peak_ratio",
               "stop_torque_peak_ratio")
NOISE = (0.0, 0.0, 1e-4, 5e-4, 1e-3, 3e-3)
# Case kinds and their share of the runs (the rest are "random").
SHARES = {"nan_state": 0.06, "nan_plan": 0.03, "unreachable": 0.06, "qp_failure": 0.08,
          "collision": 0.08, "sigint": 0.06}
WORKSPACE = (np.array([0.35, -0.25, 0.25]), np.array([0.6, 0.25, 0.6]))
#: Share of the panda plant's cases run with the friction feedforward.
FEEDFORWARD_SHARE = 0.25


@functools.cache
def _robot() -> PandaModel:
    return PandaModel()


# -- plans --------------------------------------------------------------------------------------


def _smooth_time(n: int, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Times and a smoothstep phase in [0, 1] (the plan starts and ends at rest)."""
    t = np.linspace(0.0, duration, n)
    u = t / duration
    return t, u * u * u * (10 - 15 * u + 6 * u * u)


def random_plan(rng: np.random.Generator) -> tuple[Plan, str]:
    """A plan of a random shape and speed inside the Panda's workspace."""
    shape = rng.choice(["circle", "line", "eight", "spline", "touch"])
    duration = float(rng.uniform(0.4, 3.0))
    centre = rng.uniform(*WORKSPACE)
    size = float(rng.uniform(0.03, 0.15))
    t, s = _smooth_time(int(max(20, 60 * duration)), duration)
    if shape == "circle":
        phase = 2 * np.pi * rng.uniform(0.5, 2.0) * s
        position = centre + size * np.column_stack([np.zeros_like(s), np.cos(phase),
                                                    np.sin(phase)])
    elif shape == "line":
        end = np.clip(centre + rng.normal(scale=size * 2, size=3), *WORKSPACE)
        position = centre + np.outer(s, end - centre)
    elif shape == "eight":
        phase = 2 * np.pi * s
        position = centre + size * np.column_stack([0.3 * np.sin(2 * phase), np.sin(phase),
                                                    0.5 * np.sin(2 * phase)])
    elif shape == "spline":
        from scipy.interpolate import CubicSpline

        knots = np.clip(centre + rng.normal(scale=size, size=(5, 3)), *WORKSPACE)
        spline = CubicSpline(np.linspace(0, 1, 5), knots, bc_type="clamped")
        position = spline(s)
    else:  # down to a touch point and back up, like the table-touch scenario
        touch = centre - [0.0, 0.0, size]
        bump = np.sin(np.pi * s) ** 2
        position = centre + np.outer(bump, touch - centre)
    return Plan(t, position, source=f"random {shape}"), str(shape)


def descent(rng: np.random.Generator) -> tuple[Plan, dict]:
    """The TCP going down into a collidable table box."""
    xy = rng.uniform([0.35, -0.2], [0.6, 0.2])
    top = float(rng.uniform(0.08, 0.2))
    start = np.array([*xy, top + rng.uniform(0.15, 0.3)])
    duration = float(rng.uniform(0.8, 3.0))
    t, s = _smooth_time(40, duration)
    plan = Plan(t, start + np.outer(s, [0.0, 0.0, top - 0.05 - start[2]]), source="descent")
    table = {"name": "table", "half_extents": [0.15, 0.15, top / 2], "collision": True,
             "position": [*xy, top / 2]}
    return plan, table


# -- cases --------------------------------------------------------------------------------------


def draw_cases(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    kinds = []
    for kind, share in SHARES.items():
        kinds += [kind] * int(round(share * n))
    kinds += ["random"] * (n - len(kinds))
    return [{"index": i, "kind": kind, "seed": int(rng.integers(2**31)),
             "noise": float(rng.choice(NOISE)), "time_scaling": bool(rng.random() < 0.7)}
            for i, kind in enumerate(kinds)]


@contextlib.contextmanager
def injected(kind: str, rng: np.random.Generator):
    """The fault of ``kind`` injected for the duration (nothing for the others)."""
    at = int(rng.integers(300, 1200))
    with contextlib.ExitStack() as stack:
        if kind == "nan_state":
            # Every plant's own state: the realistic plants read PyBullet themselves.
            for cls in (PandaSim, PandaPlant, FusedPandaPlant):
                stack.enter_context(mock.patch.object(cls, "state", _nan_state(cls.state, at)))
        elif kind == "qp_failure":
            error = QPInfeasibleError if rng.random() < 0.5 else QPError

            # The loop calls ``command`` (which falls back to ``step`` on ticks it cannot
            # shortcut): the failure is injected there, counted by the loop's own calls.
            class Failing(FusedDiffIKController):
                calls = 0

                def command(self, *args, **kwargs):
                    self.calls += 1
                    if self.calls > at:
                        raise error("injected QP failure")
                    return super().command(*args, **kwargs)

            stack.enter_context(mock.patch.object(execution_module, "FusedDiffIKController",
                                                  Failing))
        elif kind == "sigint":
            # Every plant's own step: the panda preset's fused step does not call PandaSim's
            # (patching that alone never sent the signal on the realistic plant).
            for cls in (PandaSim, FusedPandaPlant):
                stack.enter_context(mock.patch.object(cls, "step", _signalling(cls.step, at)))
        yield


def _nan_state(state, at: int):
    """``state`` whose first joint position reads NaN at the plant's step number ``at``."""

    def reading(self):
        q, dq = state(self)
        return ([float("nan")] + q[1:], dq) if self.n_steps == at else (q, dq)

    return reading


def _signalling(step, at: int):
    """``step`` that sends this process SIGINT before the plant's step number ``at``."""

    def stepping(self, torques):
        if self.n_steps == at:
            os.kill(os.getpid(), signal.SIGINT)
        return step(self, torques)

    return stepping


def run_case(case: dict, root: str) -> dict:
    """Execute one case into its own folder and check what it left."""
    logging.getLogger("executor").setLevel(logging.ERROR)  # faults are counted, not printed
    rng = np.random.default_rng(case["seed"])
    kind = case["kind"]
    out = Path(root) / f"run{case['index']:04d}"
    scene = ()
    if kind == "collision":
        plan, table = descent(rng)
        scene = (table,)
    elif kind == "unreachable":
        plan, _ = random_plan(rng)
        plan = Plan(plan.t, plan.position + np.outer(np.linspace(0, 1, plan.n_points),
                                                     [1.5, 0.0, 0.0]), source="unreachable")
    else:
        plan, _ = random_plan(rng)
    plant = case.get("plant", "panda")
    feedforward = plant == "panda" and bool(
        np.random.default_rng([case["seed"], 1]).random() < FEEDFORWARD_SHARE)
    settings = ExecutorSettings(settle_s=0.1, plots=False, seed=case["seed"], plant=plant,
                                measurement_noise_std=case["noise"],
                                time_scaling=case["time_scaling"] or kind == "collision",
                                friction_feedforward=feedforward, scene=scene)
    record = {"kind": kind, "index": case["index"], "seed": case["seed"], "noise": case["noise"],
              "time_scaling": settings.time_scaling, "friction_feedforward": feedforward}
    if kind == "nan_plan":
        path = Path(root) / f"nan{case['index']:04d}.csv"
        plan.to_csv(path)
        lines = path.read_text().splitlines()
        row = 1 + len(lines[1:]) // 2
        lines[row] = ",".join([lines[row].split(",")[0], "nan", "0", "0"])
        path.write_text("\n".join(lines) + "\n")
        try:
            execute(load_plan(path), settings, out, robot=_robot())
            record["status"] = "accepted"
        except PlanError:
            record["status"] = "refused_input"
        record.update(log_loads=True, folder_consistent=not out.exists())
        return record
    with injected(kind, rng):
        result = execute(plan, settings, out, robot=_robot())
    s = result.summary
    stopped = s.get("stop_s", 0.0) > 0
    if stopped:
        record["stop_worst"] = stop_worst(result.log, _robot().limits, settings.dt,
                                          int(s.get("plant", {}).get("delay_periods", 0)))
    record.update({
        "status": s["status"],
        "stopped": stopped,
        "stop_violations": int(sum(s.get(k, 0.0) > 1.0 for k in STOP_RATIOS)) if stopped else 0,
        "stop_peaks": {k: s.get(k, 0.0) for k in STOP_RATIOS},
        "n_limit_violations": s["n_limit_violations"],
        "time_scaling_factor": s["time_scaling"],
    })
    record.update(check_folder(out, s))
    return record


def stop_worst(log, limits, dt: float, delay_periods: int = 0) -> dict:
    """Where each braking quantity peaked: ``{name: (ratio, joint (1-based), tick of the stop
    (0: the first braking row))}``, over the rows the summary's ``stop_*`` ratios count
    (acceleration and torque from the row the brake's first torque acts in,
    :func:`executor.summary.stop_ratios`)."""
    stop = np.flatnonzero(log.phase_mask("stop"))
    own = stop[delay_periods:]
    centre, half = 0.5 * (limits.q_max + limits.q_min), 0.5 * (limits.q_max - limits.q_min)
    ddq = log["ddq"]
    jerk = np.diff(ddq, axis=0) / dt
    pairs = own[own > stop[0]] - 1  # jerk into each of the brake's own rows
    series = {"position": (np.abs(log["q"][stop] - centre) / half, stop),
              "velocity": (np.abs(log["dq"][stop]) / limits.v_max, stop),
              "acceleration": (np.abs(ddq[own]) / limits.a_max, own),
              "jerk": (np.abs(jerk[pairs]) / limits.j_max, pairs),
              "torque": (np.abs(log["tau"][own]) / limits.tau_max, own)}
    worst = {}
    for name, (ratio, ticks) in series.items():
        if ratio.size:
            k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            worst[name] = (round(float(ratio[k, j]), 4), int(j) + 1, int(ticks[k] - stop[0]))
    return worst


def check_folder(out: Path, summary: dict) -> dict:
    """Whether the run's log loads in full and its folder is exactly a complete run."""
    try:
        frame = pd.read_parquet(out / "log.parquet")
        loads = (len(frame) == summary["n_ticks"] and frame.attrs.get("complete") is True
                 and "units" in frame.attrs)
    except Exception:
        loads = False
    manifest = read_manifest(out)
    on_disk = json.loads((out / "summary.json").read_text())
    consistent = (manifest is not None and manifest.get("complete") is True
                  and foreign_files(out) == [] and not staging_path(out).exists()
                  and on_disk["status"] == summary["status"]
                  and not (out / "log.parts").exists() and not list(out.rglob("*.tmp")))
    return {"log_loads": bool(loads), "folder_consistent": bool(consistent)}


def sigint_cli(index: int, root: str, seed: int) -> dict:
    """``python -m executor track`` interrupted from outside once its loop is running."""
    rng = np.random.default_rng(seed)
    out = Path(root) / f"cli{index:02d}"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "executor", "track",
                             str(ROOT / "plans" / "circle.csv"), "--out", str(out), "--no-plots",
                             "--noise", str(float(rng.choice(NOISE)))], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = staging_path(out) / "log.parts"
    deadline = time.monotonic() + 120
    while not (parts.is_dir() and any(parts.iterdir())) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(float(rng.uniform(0.0, 0.3)))
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    summary = json.loads((out / "summary.json").read_text())
    record = {"kind": "sigint_cli", "status": summary["status"], "exit_code": proc.returncode,
              "stopped": True, "n_limit_violations": summary["n_limit_violations"],
              "stop_violations": int(sum(summary[k] > 1.0 for k in STOP_RATIOS)),
              "stop_peaks": {k: summary[k] for k in STOP_RATIOS},
              "traceback": "Traceback" in stderr}
    record.update(check_folder(out, summary))
    return record


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=320, help="in-process executions")
    parser.add_argument("--cli-runs", type=int, default=6, help="interrupted CLI processes")
    parser.add_argument("--jobs", type=int, default=2, help="parallel workers")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--list-violations", action="store_true",
                        help="also list the stops that exceed a limit: the case (index, kind, "
                             "seed, noise, time scaling) and where each quantity peaked (ratio, "
                             "joint, tick of the stop)")
    parser.add_argument("--plant", choices=("panda", "ideal"), default="panda",
                        help="simulated arm of the in-process runs (the command line's default: "
                             "panda; the interrupted processes use the command line's default)")
    args = parser.parse_args(argv)
    cases = [dict(c, plant=args.plant) for c in draw_cases(args.runs, args.seed)]
    # Workers load the cases' function by module name (run as a script, this is __main__).
    from bench.reliability_bench import run_case as worker

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as root:
        runs = Parallel(n_jobs=args.jobs, return_as="generator")(
            delayed(worker)(c, root) for c in cases)
        records = list(tqdm(runs, total=len(cases), desc="runs", unit="run"))
        records += [sigint_cli(i, root, args.seed + i)
                    for i in tqdm(range(args.cli_runs), desc="interrupted processes")]
    elapsed = time.perf_counter() - t0
    statuses = collections.Counter(r["status"] for r in records)
    by_kind: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for r in records:
        by_kind[r["kind"]][r["status"]] += 1
    stops = [r for r in records if r.get("stopped")]
    peaks = {k: max((r["stop_peaks"][k] for r in stops), default=0.0) for k in STOP_RATIOS}
    report = {
        "benchmark": "executor reliability: random plans and injected faults, one run folder "
                     "each",
        "seed": args.seed,
        "plant": args.plant,
        "runs": len(records),
        "ok": statuses["ok"],
        "deviated": statuses["deviated"],
        "interrupted": statuses["interrupted"],
        "faults": {kind: statuses[kind] for kind in FAULTS if statuses[kind]},
        "refused_inputs": statuses["refused_input"],
        "statuses_by_case": {k: dict(v) for k, v in sorted(by_kind.items())},
        "runs_with_a_stop": len(stops),
        "limit_violations_in_stops": int(sum(r["stop_violations"] for r in stops)),
        "stop_peak_ratios_max": {k: round(v, 4) for k, v in peaks.items()},
        "limit_violation_ticks_outside_stops": int(sum(
            r.get("n_limit_violations", 0) for r in records if not r.get("stopped"))),
        "limit_violation_ticks_in_runs_with_a_stop": int(sum(
            r.get("n_limit_violations", 0) for r in stops)),
        "logs_loaded": sum(r["log_loads"] for r in records),
        "folders_consistent": sum(r["folder_consistent"] for r in records),
        "cli_interrupts": {"runs": args.cli_runs,
                           "exit_codes": sorted({r["exit_code"] for r in records
                                                 if r["kind"] == "sigint_cli"}),
                           "tracebacks": sum(r.get("traceback", False) for r in records)},
        "noise_levels_rad": sorted({r["noise"] for r in records if "noise" in r}),
        "time_scaling_off_runs": sum(not r.get("time_scaling", True) for r in records),
        "friction_feedforward_runs": sum(bool(r.get("friction_feedforward")) for r in records),
        "wall_s": round(elapsed, 1),
        "jobs": args.jobs,
        "targets_met": {
            "limit_violations_in_stops_zero": all(r["stop_violations"] == 0 for r in stops),
            "all_logs_load": all(r["log_loads"] for r in records),
            "all_folders_consistent": all(r["folder_consistent"] for r in records),
            "nan_plans_refused": by_kind["nan_plan"]["refused_input"] == sum(
                by_kind["nan_plan"].values()),
        },
    }
    if args.list_violations:
        report["stop_violations"] = [
            {key: r.get(key) for key in ("index", "kind", "seed", "noise", "time_scaling",
                                         "friction_feedforward", "status", "stop_worst")}
            for r in records if r.get("stop_violations")]
    print(json.dumps(report))
    return report


if __name__ == "__main__":
    main()
