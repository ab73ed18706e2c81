"""The reliability suite's injected faults fire in the loop as it runs today.

bench/reliability_bench.py patches what the loop calls; when the loop changes which method it
calls (the controller's ``command`` replaced ``step`` on the loop's ticks), a patch of the old
one silently stops injecting and the suite's fault counts mean nothing. Each injection, on a
2 s circle that lasts past every tick the suite draws (300-1200), must end the run with its
fault.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.reliability_bench import injected
from executor.execution import execute
from executor.plan import circle_plan
from tests.executor_helpers import FAST


@pytest.mark.parametrize(("kind", "plant", "expected"), [
    ("qp_failure", "ideal", {"qp_error", "qp_infeasible"}),
    ("qp_failure", "panda", {"qp_error", "qp_infeasible"}),
    ("nan_state", "ideal", {"nan"}),
    ("nan_state", "panda", {"nan"}),
])
def test_an_injected_fault_ends_the_run_with_its_kind(robot, tmp_path, kind, plant, expected):
    plan = circle_plan(frequency_hz=0.5, turns=1.0, ease_s=0.25)
    assert plan.t[-1] > 1.5  # longer than the latest tick the suite draws
    settings = replace(FAST, plant=plant)
    with injected(kind, np.random.default_rng(0)):
        result = execute(plan, settings, tmp_path / "run", robot=robot)
    assert result.summary["status"] in expected, result.summary["status"]
