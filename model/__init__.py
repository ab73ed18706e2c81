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
from model.metrics import diversity, mean_squared_acceleration, reward
from model.promp import ProMP
from model.rest import REST_MODES
from model.segments import find_segments
from model.writhe import gli_matrix, linking_number, polyline_writhe, segment_gli
from model.writhe_basis import WritheBasis
from model.writhe_promp import MODES, WritheProMP, WritheSamples
from model.writhe_vector import writhe_vectors

__all__ = [
    "MODES",
    "Curvature",
    "Gaussian",
    "InsufficientDataError",
    "InvalidInputError",
    "ModelError",
    "NotFittedError",
    "ProMP",
    "REST_MODES",
    "SingularCovarianceError",
    "WritheBasis",
    "WritheProMP",
    "WritheSamples",
    "curvature_from_derivatives",
    "curvature_from_samples",
    "decontextualize",
    "diversity",
    "find_segments",
    "gli_matrix",
    "linking_number",
    "mean_squared_acceleration",
    "polyline_writhe",
    "reward",
    "segment_gli",
    "writhe_vectors",
]
