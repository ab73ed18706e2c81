"""Every figure the project writes can be read without its code (tests/figure_checks.py).

The figures are caught where every writer saves them, ``matplotlib.figure.Figure.savefig``
(hooked for the module), after driving each writer once on small data; each caught figure
remembers the project function that created it. The writers themselves are found in the
source (every function that calls ``Figure(...)``), one test per writer, so a figure added
without a driver here fails instead of going unchecked. GIF frames (scenarios.render) are
drawn by PyBullet and Pillow, not matplotlib, and are not figures in this sense.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import optuna
import pytest
from matplotlib.figure import Figure

from executor.compare import read_runs, write_comparison_plots
from executor.execution import execute
from executor.plan import Plan
from executor.plant_study import plot_sensitivity
from executor.settings import ExecutorSettings
from model import WritheProMP
from scenarios.experiments.msa_table import msa_table
from scenarios.experiments.quickstart import quickstart
from scenarios.experiments.reps_learning import reps_experiment
from scenarios.experiments.targeting import targeting
from scenarios.experiments.tuning.report import report
from scenarios.experiments.tuning.study import tell_summary
from scenarios.figures.model_figures import plot_model
from scenarios.pipeline.fit import fit_scenario_model
from scenarios.tasks.registry import get_scenario
from scenarios.tasks.two_curl import two_curl_demos
from tests.figure_checks import PACKAGES, figure_problems, find_figure_writers

WRITERS = find_figure_writers()


def _creator() -> tuple[str, str] | None:
    """The innermost project function on the stack (the one calling ``Figure(...)``)."""
    frame = sys._getframe(2)
    while frame is not None:
        module = frame.f_globals.get("__name__", "")
        if module.split(".")[0] in PACKAGES:
            return module, frame.f_code.co_name
        frame = frame.f_back
    return None


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[tuple[str, str], list[tuple[Figure, Path]]]:
    """Drive every writer on small data; the figures saved, by the function that made them."""
    patch = pytest.MonkeyPatch()
    created: dict[int, tuple[str, str] | None] = {}
    saved: dict[tuple[str, str], list[tuple[Figure, Path]]] = {}
    init, savefig = Figure.__init__, Figure.savefig

    def recording_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        created[id(self)] = _creator()

    def recording_savefig(self, fname, *args, **kwargs):
        saved.setdefault(created.get(id(self)), []).append((self, Path(str(fname))))
        return savefig(self, fname, *args, **kwargs)

    patch.setattr(Figure, "__init__", recording_init)
    patch.setattr(Figure, "savefig", recording_savefig)
    out = tmp_path_factory.mktemp("figures")
    try:
        _drive_every_writer(out)
    finally:
        patch.undo()
    return saved


def _drive_every_writer(out: Path) -> None:
    rng = np.random.default_rng(0)
    # Model figures: a 3-D set with contexts, and the planar handwriting board.
    demos, contexts = two_curl_demos(12, rng=rng)
    plot_model(WritheProMP(random_state=0).fit(demos, contexts), demos, out / "two_curl")
    model, board = fit_scenario_model(get_scenario("handwriting"), np.random.default_rng(0))
    plot_model(model, board, out / "handwriting")
    # Run figures: a plan that leaves the workspace, so every phase band is drawn.
    t = np.linspace(0.0, 0.6, 7)
    s = t / t[-1]
    plan = Plan(t, np.array([0.45, 0.05, 0.45]) + np.outer(s * s * (3 - 2 * s), [2.0, 0, 0]))
    execute(plan, ExecutorSettings(settle_s=0.05), out / "run")
    write_comparison_plots(out / "compare", read_runs([out / "run", out / "run"]))
    # Experiment figures on small sizes.
    msa_table("shaking", samples=20, betas=(), out=out / "msa")
    reps_experiment("feeding", modes=("baseline", "writhe-mean"), updates=2, samples=4,
                    repetitions=2, out=out / "reps", progress=False)
    quickstart(out / "quickstart")
    targeting(cases=("handwriting",), samples=20, directions=1, perturb_contexts=2,
              out=out / "targeting", calibrate=True)
    report(_small_study(), out / "tune")
    plot_sensitivity([{"mismatch": m, "tracking_rms_mm": 0.3 + m + 0.01 * k,
                       "msa_ratio": 1.4 + 0.1 * m} for m in (0.0, 0.1) for k in range(3)],
                     out / "mismatch_sensitivity.png")


def _small_study() -> optuna.Study:
    """A tuning study of three told summaries (the defaults, a dominated one, a fault)."""
    study = optuna.create_study(directions=["minimize", "minimize"])
    summaries = [("ok", 0.05, 0.2), ("ok", 0.5, 0.4), ("unreachable", 3.0, 0.1)]
    for k, (status, rms, msa) in enumerate(summaries):
        trial = study.ask()
        if k == 0:
            trial.set_user_attr("defaults", True)
        tell_summary(study, trial, {"status": status, "tracking_rms_mm": rms,
                                    "executed_msa": msa, "n_limit_violations": 0})
    return study


def test_figure_writers_are_found():
    modules = {module for module, _ in WRITERS}
    assert {"executor.plots", "scenarios.figures.model_figures"} <= modules, WRITERS


@pytest.mark.parametrize("writer", WRITERS, ids=[".".join(w) for w in WRITERS])
def test_every_figure_of_the_writer_can_be_read(saved, writer):
    figures = saved.get(writer)
    assert figures, (f"{'.'.join(writer)} creates a Figure but no driver in this module made "
                     "it save one: add a call to _drive_every_writer")
    problems = [f"{path.name}: {p}" for fig, path in figures for p in figure_problems(fig)]
    assert not problems, "\n".join(problems)


def test_the_checks_catch_what_misleads():
    """A figure with every fault the checks look for is refused for each of them."""
    fig = Figure()
    ax = fig.add_subplot(1, 2, 1)
    ax.plot([0, 1], [0, 1])
    ax.plot([0, 1], [1, 0], color="tab:red")
    ax.axvspan(0.2, 0.4, color="0.9")
    ax.set(xlabel="time", ylabel="")
    path = fig.add_subplot(1, 2, 2, projection="3d")
    curl = np.linspace(0, 2 * np.pi, 50)
    path.plot(0.05 * np.cos(curl), 0.05 * np.sin(curl), np.zeros(50))
    path.plot([0, 0], [0, 0], [-1.0, 1.0], "k")  # a helper line that sets the z range
    path.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    problems = " | ".join(figure_problems(fig))
    for expected in ("no unit", "no y label", "no legend", "shaded band", "unequal scales",
                     "stretched"):
        assert expected in problems, (expected, problems)
