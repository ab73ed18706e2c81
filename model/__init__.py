"""Writhe-augmented ProMPs: pure numpy/scipy/scikit-learn, no robot and no simulator."""

from model.curvature import Curvature, curvature_from_derivatives, curvature_from_samples
from model.errors import (
    InsufficientDataError,
    InvalidInputError,
    ModelError,
    NotFittedError,
    SingularCovarianceError,
)
from model.gaussian import Gaussian, decontextualize
from model.promp import ProMP
from model.writhe import gli_matrix, linking_number, polyline_writhe, segment_gli

__all__ = [
    "Curvature",
    "Gaussian",
    "InsufficientDataError",
    "InvalidInputError",
    "ModelError",
    "NotFittedError",
    "ProMP",
    "SingularCovarianceError",
    "curvature_from_derivatives",
    "curvature_from_samples",
    "decontextualize",
    "gli_matrix",
    "linking_number",
    "polyline_writhe",
    "segment_gli",
]
