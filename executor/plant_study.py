"""What the realistic plant changes, measured: ``python -m executor.plant_study --out DIR``.

Runs the shipped circle (``plans/circle.csv``) and one shipped plan per scenario
(``plans/feeding.csv``, ``table_touch.csv``, ``shaking.csv``, ``handwriting.csv``; their recipes
in ``plans/README.md``) on the ``ideal`` and ``panda`` plants and prints, per run, the status,
the tracking RMS and maximum (mm), executed / planned MSA, the torque peak (N m), the
torque-rate peak (N m/s) and the limit violations; then runs the table-touch plan on the panda
plant at ``mismatch`` scales 0-0.3 (three seeds each) and writes
``DIR/mismatch_sensitivity.png`` (tracking RMS and executed / planned MSA against the scale) and
``DIR/plant_study.json`` (every number).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from executor.execution import execute
from executor.plan import load_plan
from executor.settings import ExecutorSettings

ROOT = Path(__file__).resolve().parents[1]
PLANS = {name: ROOT / "plans" / f"{name}.csv"
         for name in ("circle", "feeding", "table_touch", "shaking", "handwriting")}
SCALES = (0.0, 0.1, 0.2, 0.3)
SEEDS = (0, 1, 2)


def measure(plan, settings: ExecutorSettings) -> dict:
    """The figures of one run (units in the keys)."""
    result = execute(plan, settings)
    s, tau = result.summary, np.asarray(result.log["tau"])
    return {"status": s["status"], "tracking_rms_mm": s["tracking_rms_mm"],
            "tracking_max_mm": s["tracking_max_mm"],
            "msa_ratio": s["executed_msa"] / s["planned_msa"],
            "torque_peak_nm": float(np.abs(tau).max()),
            "torque_rate_peak_nm_s": float(np.abs(np.diff(tau, axis=0)).max() * settings.rate_hz),
            "n_limit_violations": s["n_limit_violations"]}


def plot_sensitivity(rows: list[dict], path: Path) -> None:
    """Tracking RMS and executed / planned MSA against the mismatch scale (mean and range)."""
    from matplotlib.figure import Figure  # the object-oriented API: no backend switch

    fig = Figure(figsize=(9, 3.6), layout="constrained")
    axes = fig.subplots(1, 2)
    scales = sorted({r["mismatch"] for r in rows})
    for ax, key, label in ((axes[0], "tracking_rms_mm", "tracking RMS (mm)"),
                           (axes[1], "msa_ratio", "executed / planned MSA (1)")):
        values = [[r[key] for r in rows if r["mismatch"] == m] for m in scales]
        mean = [np.mean(v) for v in values]
        ax.fill_between(scales, [min(v) for v in values], [max(v) for v in values], alpha=0.25,
                        label=f"range over {len(SEEDS)} seeds")
        ax.plot(scales, mean, "o-", label="mean")
        ax.set_xlabel("mismatch scale (fraction, 1)")
        ax.set_ylabel(label)
        ax.legend()
    fig.suptitle("table_touch on the panda plant: link masses/inertias and friction scaled by "
                 "up to ±scale")
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    table = []
    for name, path in tqdm(PLANS.items(), desc="plans"):
        for plant in ("ideal", "panda"):
            row = {"plan": name, "plant": plant,
                   **measure(load_plan(path), ExecutorSettings(plant=plant, plots=False))}
            table.append(row)
    sensitivity = []
    plan = load_plan(PLANS["table_touch"])
    for scale in tqdm(SCALES, desc="mismatch"):
        for seed in SEEDS:
            settings = ExecutorSettings(plant="panda", mismatch=scale, seed=seed, plots=False)
            sensitivity.append({"mismatch": scale, "seed": seed, **measure(plan, settings)})
    plot_sensitivity(sensitivity, args.out / "mismatch_sensitivity.png")
    (args.out / "plant_study.json").write_text(json.dumps(
        {"plans": table, "mismatch": sensitivity}, indent=1))
    print("| plan | plant | status | RMS (mm) | max (mm) | exec/plan MSA | torque peak (N m) "
          "| torque-rate peak (N m/s) | limit violations |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in table:
        print(f"| {r['plan']} | {r['plant']} | {r['status']} | {r['tracking_rms_mm']:.3f} | "
              f"{r['tracking_max_mm']:.3f} | {r['msa_ratio']:.3f} | {r['torque_peak_nm']:.1f} | "
              f"{r['torque_rate_peak_nm_s']:.0f} | {r['n_limit_violations']} |")
    for scale in SCALES:
        rows = [r for r in sensitivity if r["mismatch"] == scale]
        print(f"mismatch {scale:.1f}: RMS {np.mean([r['tracking_rms_mm'] for r in rows]):.3f} "
              f"mm, exec/plan MSA {np.mean([r['msa_ratio'] for r in rows]):.3f}, status "
              f"{sorted({r['status'] for r in rows})}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
