"""REPS learning of a new goal (Eq. (23), Fig. 16): weight space, writhe modulation, writhe
space and its no-writhe controls; planned and executed rollouts.
"""

import json

import numpy as np
import pytest

from model.metrics import mean_positional_variance
from model.reps import reps_update
from scenarios.errors import ScenarioInputError
from scenarios.experiments.reps_learning import (
    REPS_MODES,
    build_task,
    learn,
    learner_specs,
    make_search,
    reps_experiment,
)
from scenarios.experiments.search_spaces import pca_joint


@pytest.fixture(scope="module")
def task():
    return build_task("feeding", seed=0)


def test_reps_improves_the_planned_reward(tmp_path):
    res = reps_experiment("feeding", modes=("baseline", "writhe-mean"), updates=6, samples=20,
                          repetitions=2, seed=0, out=tmp_path, progress=False)
    labels = [r["mode"] for r in res["rows"]]
    # writhe-mean brings its equal-variance no-writhe control along.
    assert labels[:2] == ["baseline", "writhe-mean"] and labels[2].startswith("shrunk(")
    for row in res["rows"]:
        assert row["last_mean"] > row["first_mean"], row
    saved = json.loads((tmp_path / "reps.json").read_text())
    assert set(saved["curves"]) == set(labels)
    assert len(saved["curves"]["baseline"]["mean"]) == 7
    assert np.asarray(saved["curves"]["baseline"]["runs"]).shape == (2, 7)
    assert (tmp_path / "reps_curves.png").stat().st_size > 10_000
    assert "searched dims" in (tmp_path / "reps.md").read_text()


@pytest.mark.parametrize("mapping", ["sample", "mean"])
def test_writhe_space_reps_improves_and_honours_its_kl_bound(task, mapping):
    eps = 0.5
    res = reps_experiment("feeding", modes=("writhe-space",), updates=5, samples=20,
                          repetitions=2, epsilon=eps, seed=1, progress=False, mapping=mapping)
    (row,) = res["rows"]
    assert row["search_dim"] == task.with_context.writhe_dim_ + 6  # [w; plate, mouth]
    assert row["improved_in_runs"] == 2 and row["last_mean"] > row["first_mean"] + 0.01
    assert 0 < row["kl_max"] <= eps * (1 + 1e-3)


def test_every_search_space_starts_at_the_demos_law(task):
    """writhe-space, context-space and pca-space draw omega ~ p(omega) at the start: the
    positional variance of the baseline's first batch."""
    psi = task.model.promp_.design(None)
    base = make_search(task, "baseline", 1.0).draw(4000, np.random.default_rng(0)).weights
    v_base = mean_positional_variance((base @ psi.T).reshape(len(base), -1, 3))
    for mode in ("writhe-space", "context-space", "pca-space"):
        omega = make_search(task, mode, 1.0).draw(4000, np.random.default_rng(1)).weights
        v = mean_positional_variance((omega @ psi.T).reshape(len(omega), -1, 3))
        assert v == pytest.approx(v_base, rel=0.1), mode
        np.testing.assert_allclose(omega.mean(axis=0) @ psi.T, base.mean(axis=0) @ psi.T,
                                   atol=0.01)


def test_the_writhe_learner_is_the_baseline_learner_in_law(task):
    """The omega-marginal of a weighted ML refit of [w; omega] is the weighted ML refit of
    omega alone: given the same rollouts and rewards, writhe and baseline REPS agree."""
    rng = np.random.default_rng(2)
    writhe = make_search(task, "writhe", 1.0)
    draw = writhe.draw(20, rng)
    pos = task.model.trajectory(draw.weights)[0]
    rewards = -np.linalg.norm(pos - task.goal, axis=-1).min(axis=-1)
    writhe.update(draw, pos, rewards, 0.5)
    alone = reps_update(draw.weights, rewards, 0.5, task.model.cov_regularization)
    marg = writhe.joint.gaussian.marginal("omega")
    np.testing.assert_allclose(marg.mean, alone.mean, atol=1e-12)
    np.testing.assert_allclose(marg.cov, alone.cov, atol=1e-12)


def test_principal_coordinates_explain_at_least_what_the_writhe_does(task):
    """Eckart-Young: no d-dimensional linear feature explains more positional variance than
    the d leading principal coordinates, so pca-space is the strongest no-writhe space of the
    writhe's dimension."""
    m = task.with_context
    joint, v = pca_joint(m, m.writhe_dim_)
    assert v.shape == (len(m.contexts_), m.writhe_dim_)
    explained = joint.writhe_explained(m.promp_.design(None))
    assert explained >= m.writhe_explained_ - 1e-6
    assert explained < 1.0


def test_the_mean_learner_does_not_move(task):
    curve = learn(task, "mean", 1.0, 3, 5, 0.5, np.random.default_rng(0))
    assert np.ptp(curve) == 0.0


def test_learner_specs_and_bad_modes(task):
    specs = learner_specs(["baseline", "writhe-mean", "tempered"], 0.5, 0.3)
    assert [s[0] for s in specs] == ["baseline", "writhe-mean", "shrunk(0.7)", "tempered(0.5)"]
    assert set(REPS_MODES) >= {"baseline", "mean", "shrunk", "writhe-space", "pca-space"}
    with pytest.raises(ScenarioInputError, match="context"):
        reps_experiment("handwriting", modes=("context-space",), updates=1, samples=4,
                        repetitions=1, progress=False)
    with pytest.raises(ScenarioInputError, match="mapping"):
        reps_experiment("feeding", mapping="median", progress=False)


def test_context_free_tasks_search_the_writhe_alone():
    res = reps_experiment("handwriting", updates=2, samples=8, repetitions=1, progress=False)
    dims = res["search_dims"]
    assert "context-space" not in dims
    assert dims["writhe-space"] == dims["pca-space"] == res["writhe_dim"]["without_context"]


@pytest.mark.slow
def test_executed_reps_does_not_depend_on_the_number_of_jobs():
    kwargs = dict(modes=("baseline", "writhe-space"), updates=1, samples=3, repetitions=1,
                  seed=0, execute=True, progress=False)
    one = reps_experiment("feeding", jobs=1, **kwargs)
    two = reps_experiment("feeding", jobs=2, **kwargs)
    assert one["executed"] is True and "simulated Franka Panda" in one["execution"]["label"]
    for lab in one["curves"]:
        a, b = (np.asarray(r["curves"][lab]["runs"]) for r in (one, two))
        assert np.all(np.isfinite(a)) and np.array_equal(a, b)
    assert one["faulted_rollouts"] == two["faulted_rollouts"]
    # Executed rewards are the arm's: close to the planned ones, not equal.
    planned = reps_experiment("feeding", **(kwargs | {"execute": False}))
    a = np.asarray(planned["curves"]["baseline"]["runs"])
    b = np.asarray(one["curves"]["baseline"]["runs"])
    assert not np.array_equal(a, b) and np.allclose(a, b, atol=0.02)
