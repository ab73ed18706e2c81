"""The shaper computed a batch ahead gives the plain shaper's ticks, counters and errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import executor.execution as execution_module
from executor import ExecutorSettings, execute, load_plan
from executor.errors import ShapingError
from executor.limits import CartesianLimits
from executor.plan import circle_plan
from executor.shaping import CartesianShaper
from executor.shaping_batched import BatchedShaper

PANDA = CartesianLimits(1.7, 13.0, 6500.0)
RATE = 1000.0
PLANS = Path(__file__).resolve().parents[1] / "plans"
TIMING = ("tick_us", "qp_solve_us")


@pytest.mark.parametrize("batch", [1, 7, 256])
def test_batched_ticks_and_counters_are_the_plain_shapers(batch):
    """A plan starting in motion (a junction, limited ticks) through its end and to rest: every
    tick's state and the counters after it, as the plain shaper has them at that tick."""
    ref = circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.0, rate_hz=RATE).sample(RATE)
    plain = CartesianShaper(ref, PANDA)
    batched = BatchedShaper(CartesianShaper(ref, PANDA), batch)
    rested = None
    for k in range(1, ref.n_steps + 300):
        expected, got = plain.advance(k), batched.advance(k)
        assert got == expected, k
        assert (batched.n_limited, batched.n_junctions, batched.at_rest) == \
            (plain.n_limited, plain.n_junctions, plain.at_rest), k
        if rested is None and plain.at_rest:
            rested = k
    assert plain.n_junctions == 1 and plain.n_limited > 0 and rested is not None
    # Reset starts over from a new state, nothing computed ahead kept.
    start = ref.position[10]
    plain.reset(start)
    batched.reset(start)
    for k in range(1, 50):
        assert batched.advance(k) == plain.advance(k)
        assert batched.n_limited == plain.n_limited


class _FailingShaper(CartesianShaper):
    """The plain shaper, but ruckig 'rejects' tick ``fail_at`` (then goes on, as it would)."""

    def __init__(self, *args, fail_at: int, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.fail_at, self.calls = fail_at, []

    def advance(self, k):
        self.calls.append(k)
        result = super().advance(k)
        if k == self.fail_at:
            raise ShapingError(f"rejected at tick {k}")
        return result


def test_an_error_is_raised_at_its_tick_and_ticks_must_be_consecutive():
    ref = circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2).sample(RATE)
    inner = _FailingShaper(ref, PANDA, fail_at=12)
    batched = BatchedShaper(inner, batch=10)
    plain = CartesianShaper(ref, PANDA)
    for k in range(1, 12):
        assert batched.advance(k) == plain.advance(k)
    # The batch stopped at the error: computed ahead up to it, not beyond.
    assert inner.calls == list(range(1, 13))
    plain.advance(12)
    with pytest.raises(ShapingError, match="tick 12"):
        batched.advance(12)
    assert batched.advance(13) == plain.advance(13)
    with pytest.raises(ShapingError, match="consecutive"):
        batched.advance(15)
    with pytest.raises(ValueError):
        BatchedShaper(CartesianShaper(ref, PANDA), batch=0)


@pytest.mark.parametrize(("plant", "plan"), [("ideal", "circle"), ("panda", "table_touch")])
def test_runs_are_the_plain_shapers(monkeypatch, plant, plan):
    """Whole runs with the batched shaper and with the plain one: the same summary counts and
    every log array equal but the timing columns."""
    settings = ExecutorSettings(plant=plant, plots=False)
    loaded = load_plan(PLANS / f"{plan}.csv")
    batched = execute(loaded, settings)
    monkeypatch.setattr(execution_module, "BatchedShaper", lambda shaper: shaper)
    plain = execute(loaded, settings)
    for key in ("status", "n_ticks", "shaper_limited_ticks", "shaper_junctions"):
        assert batched.summary.get(key) == plain.summary.get(key), key
    arrays = plain.log.arrays
    assert set(batched.log.arrays) == set(arrays)
    for name, array in arrays.items():
        if name not in TIMING:
            assert np.array_equal(batched.log.arrays[name], array, equal_nan=True), name
