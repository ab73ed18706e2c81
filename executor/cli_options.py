"""Checked argparse types for the options every ``python -m executor`` command may have.

:func:`harden` gives each option of a subcommand whose destination is one of :data:`OPTION_TYPES`
(``--seed``, ``--rate``, ``--settle``, ``--out``, ``--noise``, ...) the checked type, so a bad
value is an argparse error (a clear message, exit status 2, no traceback) in every subcommand,
including those registered from outside the executor.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

from executor.plants import PLANTS
from executor.settings import MAX_PHASE_S, RANGES, RATE_RANGE_HZ


def seed(text: str) -> int:
    """A seed: an integer in [0, 2**63)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**63), got {value}")
    return value


def _bounded(name: str, low: float, high: float | None, low_inclusive: bool = True,
             unit: str = "") -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        ok = math.isfinite(value) and (value >= low if low_inclusive else value > low)
        if ok and high is not None:
            ok = value <= high
        if not ok:
            interval = (("[" if low_inclusive else "(") + f"{low:g}, "
                        + ("inf)" if high is None else f"{high:g}]"))
            raise argparse.ArgumentTypeError(f"must be a finite number in {interval}"
                                             f"{' ' + unit if unit else ''}, got {text}")
        return value

    parse.__name__ = name  # argparse names the type in some messages
    return parse


def out_dir(text: str) -> Path:
    """A run folder path: must not name an existing file (nor lie below one)."""
    path = Path(text)
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                raise argparse.ArgumentTypeError(
                    f"{p} is a file; --out takes a folder (created if missing)")
            break
    return path


def _range(name: str, unit: str) -> Callable[[str], float]:
    low, high, inclusive = RANGES[name]
    return _bounded(name, 0.0 if low is None else low, high, inclusive, unit)


#: ``argparse dest -> checked type``.
OPTION_TYPES: dict[str, Callable[[str], object]] = {
    "seed": seed,
    "rate": _bounded("rate", *RATE_RANGE_HZ, unit="Hz"),
    "settle": _bounded("settle", 0.0, MAX_PHASE_S, unit="s"),
    "out": out_dir,
    "noise": _range("measurement_noise_std", "rad"),
    "max_tracking_error": _range("max_tracking_error_m", "m"),
    "max_deviation": _range("max_deviation_m", "m"),
    "max_duration": _range("max_plan_duration_s", "s"),
    "mismatch": _range("mismatch", ""),
    "payload_mass": _range("payload_mass_kg", "kg"),
}
#: The plant a command-line run drives unless told otherwise: the realistic one.
DEFAULT_PLANT = "panda"


def add_plant_options(p: argparse.ArgumentParser) -> None:
    """``--plant``, ``--mismatch``, ``--payload-mass``, ``--payload-com``, ``--payload-known``."""
    p.add_argument("--plant", choices=tuple(PLANTS), default=DEFAULT_PLANT,
                   help="simulated arm: panda (identified dynamics, friction, Franka's torque "
                        "interface) or ideal (the controller's own model)")
    p.add_argument("--mismatch", type=float, default=0.0, metavar="SCALE",
                   help="panda: seeded random scaling of link masses/inertias and friction by "
                        "up to +-SCALE")
    p.add_argument("--payload-mass", type=float, default=0.0, metavar="KG",
                   help="panda: mass fixed to the hand (kg)")
    p.add_argument("--payload-com", type=float, nargs=3, default=(0.0, 0.0, 0.1),
                   metavar=("X", "Y", "Z"), help="payload centre of mass, hand frame (m)")
    p.add_argument("--payload-known", action="store_true",
                   help="the controller's model carries the payload too")
    p.add_argument("--friction-feedforward", action="store_true",
                   help="panda: the controller adds the identified joint friction to its torque")


def plant_settings(args: argparse.Namespace) -> dict:
    """The :class:`~executor.settings.ExecutorSettings` fields of :func:`add_plant_options`."""
    return {"plant": args.plant, "mismatch": args.mismatch,
            "payload_mass_kg": args.payload_mass, "payload_com_m": tuple(args.payload_com),
            "payload_known": args.payload_known,
            "friction_feedforward": args.friction_feedforward}


def add_reference_options(p: argparse.ArgumentParser) -> None:
    """``--no-reference-worker``."""
    p.add_argument("--no-reference-worker", action="store_true",
                   help="compute the chain shaper -> QP in the loop's process (a batch ahead) "
                        "instead of a worker process beside the loop; the run is the same bit "
                        "for bit, the summary's 'reference' says which ran")


def reference_settings(args: argparse.Namespace) -> dict:
    """The :class:`~executor.settings.ExecutorSettings` field of :func:`add_reference_options`."""
    return {"reference_worker": not args.no_reference_worker}


_REPLACEABLE = (None, int, float, str, Path)


def harden(parser: argparse.ArgumentParser) -> None:
    """Give the options of ``parser`` named in :data:`OPTION_TYPES` their checked types.

    Options with a type of their own (anything but int, float, str or Path) are left alone.
    """
    # argparse has no public way to list a parser's actions; _actions is stable since 2.7.
    for action in parser._actions:
        checked = OPTION_TYPES.get(action.dest)
        if checked is not None and action.type in _REPLACEABLE and action.nargs is None:
            action.type = checked


__all__ = ["DEFAULT_PLANT", "OPTION_TYPES", "add_plant_options", "add_reference_options",
           "harden", "out_dir", "plant_settings", "reference_settings", "seed"]
