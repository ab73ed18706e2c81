"""One control period's output of the differential-IK controller (:class:`IKResult`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_new_object = object.__new__


@dataclass(frozen=True)
class IKResult:
    """One control period's output.

    Attributes
    ----------
    dq : numpy.ndarray, shape (7,)
        Joint velocity command for the next period (rad/s).
    q_next : numpy.ndarray, shape (7,)
        ``q + dq dt`` (rad).
    solve_time_us : float
        Time spent in kinematics, QP assembly and solve (µs).
    position_error : float
        ``||target - fk(q)||`` before the step (m).
    status : str
        "ok".
    """

    dq: np.ndarray
    q_next: np.ndarray
    solve_time_us: float
    position_error: float
    status: str = "ok"

    @classmethod
    def of(cls, dq: np.ndarray, q_next: np.ndarray, solve_time_us: float,
           position_error: float) -> IKResult:
        """``IKResult(dq, q_next, solve_time_us, position_error)``, built for the 1 kHz loop.

        A frozen dataclass's ``__init__`` sets every field through ``object.__setattr__``;
        that measured ~3 µs per tick here, against ~0.7 µs for filling the instance
        dictionary, which is all it does (there is no ``__post_init__``). The result is an
        ordinary, still frozen, IKResult (tests/test_diffik.py compares the two).
        """
        result = _new_object(cls)
        fields_ = result.__dict__
        fields_["dq"] = dq
        fields_["q_next"] = q_next
        fields_["solve_time_us"] = solve_time_us
        fields_["position_error"] = position_error
        fields_["status"] = "ok"
        return result
