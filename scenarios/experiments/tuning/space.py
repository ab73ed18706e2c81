"""Controller tuning: the searched settings and their mapping onto :class:`ExecutorSettings`.

:data:`SEARCH_SPACE` lists the knobs (the differential-IK task gains, damping and posture
weight, the computed-torque gains, the Cartesian shaping limits); :func:`settings_from_params`
turns one value per knob into executor settings and :func:`default_params` goes the other way.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import optuna

from controllers.panda_description import PandaLimits
from controllers.settings import IKSettings
from executor.settings import ExecutorSettings
from scenarios.errors import ScenarioInputError


@dataclass(frozen=True)
class Knob:
    """One searched setting.

    Attributes
    ----------
    name : str
        optuna parameter name; an :class:`ExecutorSettings` field, ``"ik.<field>"`` for an
        :class:`~controllers.diffik.IKSettings` field, or ``"damping_ratio"`` (see
        :func:`settings_from_params`).
    low, high : float
        Search range, in the setting's unit.
    log : bool
        Sample uniformly in log space (scale parameters spanning decades).
    """

    name: str
    low: float
    high: float
    log: bool = True


SEARCH_SPACE: tuple[Knob, ...] = (
    Knob("ik.position_gain", 5.0, 500.0),  # 1/s, below 1/dt at 1 kHz
    Knob("ik.orientation_gain", 5.0, 500.0),  # 1/s
    Knob("ik.damping", 1e-8, 1e-2),  # Levenberg-Marquardt, relative to translation rows
    Knob("ik.posture_weight", 1e-6, 1e-1),  # relative to translation rows
    # Computed-torque stiffness (1/s^2), up to 100 rad/s: on the panda plant the period of delay
    # and the torque-rate limit bound what helps (docs/design.md, "Executor: gains for the
    # realistic plant").
    Knob("kp", 100.0, 10000.0),
    Knob("damping_ratio", 0.5, 1.5, log=False),  # kd = 2 damping_ratio sqrt(kp)
    # Shaping limits up to the Panda's own (m/s, m/s^2, m/s^3), bounded below: limits under a
    # plan's peaks make the shaped reference fall behind the plan, an arm that skips the
    # motion with a tiny MSA. The lower bounds sit above the peaks of the shipped plans (the
    # circle: 0.08 m/s, 0.12 m/s^2); a trial that still lags a faster plan deviates from it
    # and is failed (docs/design.md, "Scenarios: batches and tuning").
    Knob("cartesian_v_max", 0.15, 1.7),
    Knob("cartesian_a_max", 0.5, 13.0),
    Knob("cartesian_j_max", 5.0, 6500.0),
)


def default_params(settings: ExecutorSettings | None = None) -> dict[str, float]:
    """The parameters of :data:`SEARCH_SPACE` that reproduce ``settings`` (default: defaults).

    Cartesian limits left at None (the robot's) are given the robot's values.

    Raises
    ------
    ScenarioInputError
        If ``settings.kp`` is 0 (no damping ratio).
    """
    settings = ExecutorSettings() if settings is None else settings
    if settings.kp <= 0:
        raise ScenarioInputError("the damping ratio of kd needs kp > 0, got kp = "
                                 f"{settings.kp}")
    ik = IKSettings(**settings.ik)
    robot_limits = {f.name: f.default for f in dataclasses.fields(PandaLimits)
                    if f.name.startswith("cartesian_")}
    params = {}
    for knob in SEARCH_SPACE:
        if knob.name == "damping_ratio":
            value = settings.kd / (2.0 * math.sqrt(settings.kp))
        elif knob.name.startswith("ik."):
            value = getattr(ik, knob.name[3:])
        else:
            value = getattr(settings, knob.name)
            if value is None:
                value = robot_limits[knob.name]
        params[knob.name] = float(value)
    return params


def settings_from_params(params: Mapping[str, float], base: ExecutorSettings) -> ExecutorSettings:
    """Executor settings with the searched values of ``params`` replacing those of ``base``.

    ``ik.<field>`` sets a field of ``base.ik``; ``damping_ratio`` sets the computed-torque
    damping ``kd = 2 damping_ratio sqrt(kp)`` (1 is critically damped); other names are
    :class:`ExecutorSettings` fields.

    Parameters
    ----------
    params : mapping of str to float
        One value per :data:`SEARCH_SPACE` knob.
    base : ExecutorSettings
        Everything not searched.

    Returns
    -------
    ExecutorSettings

    Raises
    ------
    ScenarioInputError
        If a knob is missing or unknown.
    executor.errors.SettingsError
        If a value is out of the executor's range.
    """
    names = {k.name for k in SEARCH_SPACE}
    if set(params) != names:
        raise ScenarioInputError(f"params must set exactly the knobs {sorted(names)}; missing "
                                 f"{sorted(names - set(params))}, unknown "
                                 f"{sorted(set(params) - names)}")
    ik = dict(base.ik)
    fields: dict[str, Any] = {}
    for name, value in params.items():
        if name.startswith("ik."):
            ik[name[3:]] = float(value)
        elif name != "damping_ratio":
            fields[name] = float(value)
    kp = fields.get("kp", base.kp)
    fields["kd"] = 2.0 * float(params["damping_ratio"]) * math.sqrt(kp)
    return dataclasses.replace(base, ik=ik, **fields)


def suggest_settings(trial: optuna.trial.BaseTrial, base: ExecutorSettings) -> ExecutorSettings:
    """Draw every knob of :data:`SEARCH_SPACE` for ``trial`` and build its settings."""
    params = {k.name: trial.suggest_float(k.name, k.low, k.high, log=k.log)
              for k in SEARCH_SPACE}
    return settings_from_params(params, base)


def tuning_settings(seed: int = 0, **overrides: Any) -> ExecutorSettings:
    """The fixed part of every trial's settings: the realistic plant, no time scaling, no
    plots, ``seed``."""
    return ExecutorSettings(**{"seed": seed, "plant": "panda", "time_scaling": False,
                               "plots": False, **overrides})
