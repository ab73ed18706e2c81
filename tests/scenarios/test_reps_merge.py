"""REPS runs of one setup with different learners, merged (``reps --merge``), against one run
holding them all: the learners draw from their own streams, so the rows must be the same."""

from __future__ import annotations

import json

import numpy as np
import pytest

from scenarios.cli.app import main
from scenarios.errors import ScenarioInputError
from scenarios.experiments.reps_learning import reps_experiment
from scenarios.experiments.reps_merge import merge_files
from scenarios.experiments.reps_report import to_markdown

SMALL = {"updates": 2, "samples": 6, "progress": False}


def part(tmp_path, name, modes, repetitions=2, **kw):
    out = tmp_path / name
    reps_experiment("feeding", modes, repetitions=repetitions, out=out, **{**SMALL, **kw})
    return out / "reps.json"


@pytest.fixture(scope="module")
def joint(tmp_path_factory):
    out = tmp_path_factory.mktemp("joint")
    reps_experiment("feeding", ["baseline", "writhe-space", "pca-space"], repetitions=2,
                    out=out, **SMALL)
    return json.loads((out / "reps.json").read_text())


def test_merged_parts_are_the_joint_run(tmp_path, joint):
    a = part(tmp_path, "a", ["baseline"])
    b = part(tmp_path, "b", ["writhe-space", "pca-space"])
    merged = merge_files([a, b], tmp_path / "merged")
    assert list(merged["curves"]) == list(joint["curves"])
    for label, curve in joint["curves"].items():
        np.testing.assert_array_equal(merged["curves"][label]["runs"], curve["runs"])
    assert json.loads(json.dumps(merged["rows"])) == [
        {**row, "runs": 2} for row in joint["rows"]]
    assert (tmp_path / "merged" / "reps_curves.png").is_file()
    assert (tmp_path / "merged" / "reps.md").read_text() == to_markdown(merged)


def test_a_learner_with_more_repetitions_keeps_the_joint_runs_first(tmp_path, joint):
    a = part(tmp_path, "a", ["baseline"])
    b = part(tmp_path, "b", ["writhe-space"], repetitions=3)
    merged = merge_files([a, b])
    runs = np.asarray(merged["curves"]["writhe-space"]["runs"])
    np.testing.assert_array_equal(runs[:2], joint["curves"]["writhe-space"]["runs"])
    assert merged["repetitions_per_mode"] == {"baseline": 2, "writhe-space": 3}
    text = to_markdown(merged)
    assert "2–3 repetitions" in text
    row = next(r for r in merged["rows"] if r["mode"] == "writhe-space")
    line = next(ln for ln in text.splitlines() if ln.startswith("| writhe-space |"))
    assert row["runs"] == 3 and f"| {row['improved_in_runs']}/3 |" in line


def test_parts_of_different_setups_or_the_same_learner_do_not_merge(tmp_path):
    a = part(tmp_path, "a", ["baseline"])
    with pytest.raises(ScenarioInputError, match="epsilon"):
        merge_files([a, part(tmp_path, "b", ["pca-space"], epsilon=0.4)])
    with pytest.raises(ScenarioInputError, match="two of the runs"):
        merge_files([a, part(tmp_path, "c", ["baseline"], repetitions=1)])
    with pytest.raises(ScenarioInputError, match="at least two"):
        merge_files([a])
    with pytest.raises(ScenarioInputError, match="cannot read"):
        merge_files([a, tmp_path / "missing.json"])


def test_the_command_merges_and_refuses_bad_parts_with_exit_status_2(tmp_path, capsys):
    a = part(tmp_path, "a", ["baseline"])
    b = part(tmp_path, "b", ["context-space"])
    out = tmp_path / "merged"
    assert main(["reps", "--merge", str(a), str(b), "--out", str(out)]) == 0
    assert "context-space" in capsys.readouterr().out
    assert {p.name for p in out.iterdir()} == {"reps.json", "reps.md", "reps_curves.png"}
    assert main(["reps", "--merge", str(a), str(a), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "two of the runs" in err and "Traceback" not in err and err.count("\n") == 1
