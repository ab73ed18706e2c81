"""The model-only quick start: a ProMP of helical demos and its writhe around the helix axis."""

import json

import pytest

from scenarios.experiments.quickstart import quickstart


def test_quickstart_reports_two_turns_of_writhe(tmp_path):
    report = quickstart(tmp_path, seed=0)
    # Two turns around a segment much longer than the helix: the GLI is close to 2 (finite
    # axis: h / sqrt(h^2 + r^2) per end, ~0.99 each here).
    assert report["mean_trajectory_writhe_vs_axis"] == pytest.approx(2.0, abs=0.05)
    assert report["median_radius_of_curvature_m"] == pytest.approx(0.1, rel=0.05)
    assert report["reconstruction_rms_mm"] < 1.0
    assert json.loads((tmp_path / "report.json").read_text()) == report
    assert (tmp_path / "quickstart.png").stat().st_size > 0


