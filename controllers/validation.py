"""Input checks cheap enough for every control period: finite vectors and rotation matrices."""

from __future__ import annotations

import math

import numpy as np

from controllers.errors import InvalidConfigurationError

_FLOAT64 = np.dtype(np.float64)


def as_finite_vector(x: object, n: int, name: str) -> np.ndarray:
    """Return ``x`` as a float64 array of shape ``(n,)``, all finite (cheap: runs at 1 kHz).

    Raises
    ------
    InvalidConfigurationError
        On a wrong shape, a non-numeric value, NaN or infinity.
    """
    # Identity of the (singleton) native float64 dtype is the cheap test; anything else, a
    # byte-swapped float64 included, goes through asarray.
    if not (type(x) is np.ndarray and x.dtype is _FLOAT64):
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidConfigurationError(f"{name} must be numeric, got {x!r}") from exc
    if x.shape != (n,):
        raise InvalidConfigurationError(f"{name} must have shape ({n},), got {x.shape}")
    # NaN or +-inf anywhere makes the sum non-finite; on a few elements a Python sum is several
    # times cheaper than np.isfinite(x).all() (this runs every control period).
    if not math.isfinite(sum(x.tolist())):
        raise InvalidConfigurationError(f"{name} must be finite, got {x}")
    return x


def as_rotation_matrix(R: object, name: str) -> np.ndarray:
    """Return ``R`` as a float64 array of shape ``(3, 3)`` if it is a rotation matrix (tol 1e-6).

    Raises
    ------
    InvalidConfigurationError
        On a wrong shape, a non-numeric value, NaN, infinity, ``|R R^T - I| >= 1e-6`` or
        ``det R <= 0``.
    """
    if not (type(R) is np.ndarray and R.dtype is _FLOAT64):
        try:
            R = np.asarray(R, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidConfigurationError(f"{name} must be numeric, got {R!r}") from exc
    if R.shape != (3, 3):
        raise InvalidConfigurationError(f"{name} must be a finite (3, 3) rotation matrix")
    # Nine Python floats: the checks below cost a few numpy calls' worth in total (this runs
    # every control period when the orientation is tracked).
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    if not math.isfinite(a + b + c + d + e + f + g + h + i):
        raise InvalidConfigurationError(f"{name} must be a finite (3, 3) rotation matrix")
    # max |R R^T - I| over the six distinct entries of the symmetric residual.
    err = max(abs(a * a + b * b + c * c - 1.0), abs(d * d + e * e + f * f - 1.0),
              abs(g * g + h * h + i * i - 1.0), abs(a * d + b * e + c * f),
              abs(a * g + b * h + c * i), abs(d * g + e * h + f * i))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) if err < 1e-6 else -1.0
    if not det > 0:
        raise InvalidConfigurationError(f"{name} is not a rotation matrix (|R R^T - I| = "
                                        f"{err:.2g}, det {det:.3g})")
    return R
