"""``python -m executor compare``: the runs read back, the table, the overlay figures."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from executor.cli import main
from executor.compare import COMPARE_FILES, ROWS, comparison_table, read_runs
from executor.execution import execute
from executor.runread import RunReadError, read_run
from executor.settings import ExecutorSettings
from tests.executor_helpers import QUICK, tiny_plan
from tests.figure_checks import figure_problems


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """A tiny circle run twice: ideal sensing, and with encoder noise."""
    root = tmp_path_factory.mktemp("compare")
    execute(tiny_plan(), QUICK, out_dir=root / "ideal")
    noisy = ExecutorSettings(**{**QUICK.as_dict(), "measurement_noise_std": 1e-3})
    execute(tiny_plan(), noisy, out_dir=root / "noisy")
    return root / "ideal", root / "noisy"


def test_read_run_gives_back_the_logged_arrays(two_runs):
    run = read_run(two_runs[0])
    frame = pd.read_parquet(two_runs[0] / "log.parquet")
    assert len(run.log) == len(frame)
    np.testing.assert_array_equal(run.log["q"][:, 2], frame["q_3"].to_numpy())
    np.testing.assert_array_equal(run.log["tcp_pos"][:, 0], frame["tcp_pos_x"].to_numpy())
    assert np.array_equal(run.log.phase_mask("track"), (frame["phase"] == "track").to_numpy())
    assert run.summary == json.loads((two_runs[0] / "summary.json").read_text())


def test_the_table_holds_each_run_s_summary_figures(two_runs):
    runs = read_runs(two_runs)
    table = comparison_table(runs).splitlines()
    assert table[0].split()[-2:] == ["ideal", "noisy"]
    by_label = {label: line for (_, label, _), line in zip(ROWS, table[1:], strict=True)}
    for run, column in zip(runs, (-2, -1), strict=True):
        rms = by_label["tracking RMS"].split()
        assert rms[-3] == "mm"
        assert float(rms[column]) == pytest.approx(run.summary["tracking_rms_mm"], rel=1e-3)
        assert by_label["status"].split()[column] == run.summary["status"]
        assert int(by_label["limit violations"].split()[column]) == run.summary[
            "n_limit_violations"]
    # Noise makes the two runs differ, so their columns cannot be one copied value.
    assert runs[0].summary["tracking_rms_mm"] != runs[1].summary["tracking_rms_mm"]


def test_compare_prints_the_table_and_writes_readable_figures(two_runs, tmp_path, capsys,
                                                              monkeypatch):
    from matplotlib.figure import Figure

    saved = []
    savefig = Figure.savefig
    monkeypatch.setattr(Figure, "savefig",
                        lambda self, *a, **k: (saved.append(self), savefig(self, *a, **k))[1])
    assert main(["compare", *map(str, two_runs), "--out", str(tmp_path / "cmp")]) == 0
    out = capsys.readouterr().out
    assert "tracking RMS" in out and "ideal" in out and "noisy" in out
    for name in COMPARE_FILES:
        assert (tmp_path / "cmp" / name).stat().st_size > 10_000
    assert len(saved) == len(COMPARE_FILES)
    for fig in saved:
        assert not figure_problems(fig)
        legends = " ".join(t.get_text() for ax in fig.axes if ax.get_legend()
                           for t in ax.get_legend().get_texts())
        assert "ideal" in legends and "noisy" in legends


def test_bad_input_is_one_line_and_exit_2(two_runs, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    staged = tmp_path / "killed.incomplete"
    staged.mkdir()
    (staged / "summary.json").write_text('{"complete": false}')
    for folders in ([two_runs[0]], [two_runs[0], tmp_path / "empty"],
                    [two_runs[0], tmp_path / "missing"], [two_runs[0], staged]):
        assert main(["compare", *map(str, folders)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1, err
    with pytest.raises(RunReadError, match="incomplete"):
        read_run(staged)
