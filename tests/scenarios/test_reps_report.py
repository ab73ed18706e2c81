"""The REPS report: one colour per learner whichever learners a run has."""

from scenarios.experiments.reps_report import learner_colours

FULL = ["baseline", "mean", "shrunk(0.5)", "writhe", "writhe-mean", "shrunk(0.652)",
        "tempered(0.5)", "writhe-space", "context-space", "pca-space"]


def test_a_learner_keeps_its_colour_in_a_smaller_run():
    full = learner_colours(FULL)
    small = learner_colours(["baseline", "writhe-space", "context-space", "pca-space"])
    assert all(small[lab] == full[lab] for lab in small)


def test_every_learner_of_the_default_run_gets_its_own_colour():
    assert len(set(learner_colours(FULL).values())) == len(FULL)
