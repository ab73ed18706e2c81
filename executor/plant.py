"""The plant: the simulated arm the control loop drives, as a contract.

The loop talks to the arm through :class:`Plant` only: it resets it, sends one torque command
per period and reads back the joint state (ground truth, which the loop hands to its
:class:`~executor.sensing.StateEstimator`) and any contacts. The controller keeps its own model
(:class:`controllers.panda.PandaModel`); nothing here assumes the plant's dynamics equal it. A
plant that differs from the model (other inertial parameters, joint friction, a torque-rate
limit, a period of actuation delay, a payload) implements :meth:`Plant.step` accordingly and
reports the torque that acted; the loop and the log do not change. The plants on offer are
listed in :mod:`executor.plants`.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Contact:
    """The arm touching a scene body after a step.

    Attributes
    ----------
    link : str
        The arm's link (URDF name).
    body : str
        The scene body's name.
    distance_m : float
        Signed contact distance (m; negative: penetration).
    normal_force_n : float
        Normal force of the contact point (N).
    """

    link: str
    body: str
    distance_m: float
    normal_force_n: float


class Plant(abc.ABC):
    """The simulated arm under joint torque control, stepped at a fixed period.

    Attributes
    ----------
    dt : float
        Step period (s).
    touchable : bool
        Whether any scene body can be touched (else :meth:`contacts` and :meth:`clearance`
        find nothing and the loop does not ask).
    description : dict
        Name and parameters of the plant, JSON-friendly; recorded in ``summary.json``.
    """

    dt: float
    touchable: bool = False

    @property
    @abc.abstractmethod
    def description(self) -> dict:
        """``{"name": ..., **parameters}`` (JSON-friendly)."""

    @abc.abstractmethod
    def reset(self, q: Sequence[float], dq: Sequence[float] | None = None) -> None:
        """Place the arm at ``q`` (rad) moving at ``dq`` (rad/s, default 0); clear its history."""

    @abc.abstractmethod
    def step(self, torques: Sequence[float]) -> list[float]:
        """Command joint torques (N m) for one period, advance, and return the torques that
        acted on the joints during it (N m): the command itself for an ideal actuator.

        Raises
        ------
        SimulationError
            On a malformed or non-finite command, or if the simulator fails.
        """

    @abc.abstractmethod
    def state(self) -> tuple[list[float], list[float]]:
        """The joint positions (rad) and velocities (rad/s) now: ground truth, as lists."""

    def contacts(self) -> list[Contact]:
        """Contacts between the arm and scene bodies after the last step."""
        return []

    def clearance(self, max_distance_m: float) -> Contact | None:
        """The closest pair of arm link and scene body within ``max_distance_m`` (m), or None.

        Its ``distance_m`` is the gap (m; negative if they overlap), ``normal_force_n`` 0.
        """
        return None

    def close(self) -> None:  # noqa: B027 (a plant without resources needs no close)
        """Release the simulator (idempotent)."""

    def __enter__(self) -> Plant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["Contact", "Plant"]
