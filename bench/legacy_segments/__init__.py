"""Segment discovery as it was before the axis-change candidates and the stopping rule.

A frozen copy of ``model/curvature.py``, ``filtration.py``, ``partition.py`` and ``segments.py``
at commit 54bb0d1, kept only so that ``bench/writhe_bench.py`` can time the current segment
discovery against it in the same run and count the segments both find. Not used by the package.
"""

from bench.legacy_segments.curvature import curvature_from_derivatives
from bench.legacy_segments.segments import find_segments

__all__ = ["curvature_from_derivatives", "find_segments"]
