"""Context components: declared once per task, listed by ``executor run --help``, checked."""

from __future__ import annotations

import numpy as np
import pytest

from executor import cli as executor_cli
from scenarios.cli.executor_run import add_run_parser
from scenarios.errors import ScenarioInputError
from scenarios.pipeline.run import check_context
from scenarios.tasks.contexts import ContextComponent, ContextSpec
from scenarios.tasks.registry import get_scenario, scenario_names

WITH_CONTEXT = [n for n in scenario_names() if get_scenario(n).context_spec() is not None]


def test_feeding_and_table_touch_take_six_positions_shaking_its_centre_in_metres():
    assert WITH_CONTEXT == ["feeding", "table-touch", "shaking"]
    for name in WITH_CONTEXT:
        spec = get_scenario(name).context_spec()
        assert spec.size == (3 if name == "shaking" else 6)
        assert {c.unit for c in spec.components} == {"m"}
    assert get_scenario("shaking").context_spec().names == ("centre_x", "centre_y", "centre_z")


@pytest.mark.parametrize("scenario", [*scenario_names(), "shaking-no-context"])
def test_one_declaration_gives_bounds_samples_and_the_demos_columns(scenario):
    task = (get_scenario("shaking", centre_as_context=False) if scenario == "shaking-no-context"
            else get_scenario(scenario))
    spec = task.context_spec()
    demos = task.demos(6, np.random.default_rng(1))
    if spec is None:
        assert task.context_bounds() is None and demos.contexts is None
        assert task.sample_context(np.random.default_rng(0)) is None
        return
    low, high = task.context_bounds()
    np.testing.assert_array_equal(low, [c.low for c in spec.components])
    np.testing.assert_array_equal(high, [c.high for c in spec.components])
    assert demos.context_names == spec.names
    assert np.all((demos.contexts >= low) & (demos.contexts <= high))
    drawn = np.stack([task.sample_context(np.random.default_rng(s)) for s in range(50)])
    assert np.all((drawn >= low) & (drawn <= high))
    # What the check accepts is exactly the box: its corners pass, a step outside does not.
    spec.check(low, task.name)
    spec.check(high, task.name)
    with pytest.raises(ScenarioInputError, match=spec.names[0]):
        spec.check(np.r_[low[0] - 1e-6, low[1:]], task.name)


def test_every_offending_value_is_named_with_its_range():
    feeding = get_scenario("feeding")
    # The README's context before it was fixed: plate_z 0.12 (< 0.13), plus two more faults.
    bad = [0.55, -0.15, 0.12, 0.45, 0.30, float("nan")]
    with pytest.raises(ScenarioInputError) as caught:
        check_context(feeding, bad)
    message = str(caught.value)
    assert "3 of 6 context values refused" in message
    assert "plate_z = 0.12 m is outside the demonstrated range [0.13, 0.2] m" in message
    assert "mouth_y = 0.3 m is outside the demonstrated range [0.15, 0.27] m" in message
    assert "mouth_z = nan is not a finite number" in message
    for fine in ("plate_x", "plate_y", "mouth_x"):
        assert fine not in message


def test_a_wrong_count_says_how_many_values_and_which():
    with pytest.raises(ScenarioInputError) as caught:
        check_context(get_scenario("table-touch"), [0.5, 0.0])
    assert str(caught.value) == (
        "scenario 'table-touch' takes 6 context values (touch_x, touch_y, touch_z, end_x, "
        "end_y, end_z, in m), got 2")
    with pytest.raises(ScenarioInputError, match="takes no context, got 1 value"):
        check_context(get_scenario("handwriting"), [0.1])


def test_mixed_units_and_own_ranges():
    spec = ContextSpec((ContextComponent("angle", "rad", -1.0, 1.0),
                        ContextComponent("speed", "m/s", 0.1, 0.3)))
    assert spec.summary() == "angle in rad, speed in m/s"
    with pytest.raises(ScenarioInputError, match=r"speed = 0.5 m/s is outside .*\[0.1, 0.3\] m/s"):
        spec.check([0.0, 0.5], "task")
    own = ContextSpec.from_demonstrations(("a", "b"), np.array([[1.0, 5.0], [3.0, 4.0]]))
    assert [(c.low, c.high, c.unit) for c in own.components] == [(1, 3, ""), (4, 5, "")]
    with pytest.raises(ScenarioInputError, match="distinct names"):
        ContextSpec((ContextComponent("a", "m", 0, 1), ContextComponent("a", "m", 0, 1)))
    with pytest.raises(ScenarioInputError, match="low <= high"):
        ContextComponent("a", "m", 1.0, 0.0)


def test_run_help_lists_every_component_with_unit_and_range(capsys):
    with pytest.raises(SystemExit) as stop:
        executor_cli.main(["run", "--help"], extra_commands=[add_run_parser])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    for name in scenario_names():
        spec = get_scenario(name).context_spec()
        if spec is None:
            assert f"{name}: no context" in text
            continue
        assert f"{name} ({spec.size} values):" in text
        for c, line in zip(spec.components, spec.describe(indent="    "), strict=True):
            assert line in text and c.range_text() in line and c.meaning in line
    assert "DIR: the columns of DIR/contexts.csv" in text
