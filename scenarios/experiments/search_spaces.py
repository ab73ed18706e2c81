"""REPS search distributions: what a learner searches over, and how a draw becomes weights.

Every search distribution (:class:`SearchDistribution`) is a Gaussian over some parameters x,
with a map from x to ProMP weights omega; one REPS update (:func:`model.reps.reps_update`) reweights
the rollouts by their rewards within the KL bound and refits the Gaussian to the x that produced
them. They all start from the demonstrations, so the first batch of every one except ``mean``,
``shrunk`` and the writhe-scaled ones has the law of the demos' p(omega):

weights (:class:`WeightSearch`), the paper's setup
    x = omega ~ N(mu, Sigma) (``baseline``), N(mu, beta Sigma) at the start (``shrunk(beta)``,
    a no-writhe control: plain variance reduction, then plain REPS), or omega = mu without
    exploration (``mean``: the demos' mean trajectory, a reference line).
weights with a writhe (:class:`JointWritheSearch`)
    x = [w; omega] ~ N, sampled as w from its marginal with the covariance scaled by 1
    (``writhe``), 0 (``writhe-mean``) or beta (``tempered``), then omega ~ p(omega | w); refitted
    to the rollouts' weights and the writhe recomputed from their trajectories.
a low-dimensional space mapped through a fitted model (:class:`LatentSearch`)
    x = [z; s], omega ~ p(omega | z, s) from a joint Gaussian over [z; s; omega]: z the writhe
    (``writhe-space``, the model's own ``conditioned`` mapping), z empty (``context-space``: the
    context alone, its no-writhe control) or z the same number of principal coordinates of the
    positions given the context (``pca-space``: the no-writhe control of equal dimension,
    :func:`pca_joint`). ``mapping="mean"`` uses E[omega | z, s] instead of a draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.decomposition import PCA

from model import WritheProMP
from model.gaussian import Gaussian
from model.reps import reps_update
from model.writhe_joint import WritheJoint

#: Relative jitter of a refitted search covariance (in units of the start's variances).
SEARCH_REGULARIZATION = 1e-6


@dataclass(frozen=True)
class Draw:
    """One batch of a search distribution.

    Attributes
    ----------
    params : ndarray, shape (n, dim)
        The searched parameters x of each rollout (what REPS refits).
    weights : ndarray, shape (n, n_w)
        The ProMP weights they map to.
    """

    params: np.ndarray
    weights: np.ndarray


class SearchDistribution:
    """A Gaussian search distribution over parameters x and the map from x to ProMP weights.

    Subclasses implement :meth:`draw` and :meth:`refit`; :meth:`update` is one REPS step.

    Attributes
    ----------
    model : WritheProMP
        The model whose ProMP turns weights into trajectories.
    """

    model: WritheProMP

    @property
    def dim(self) -> int:
        """Dimension of the searched parameters x."""
        raise NotImplementedError

    def draw(self, n: int, rng: np.random.Generator) -> Draw:
        """``n`` rollouts' parameters and weights."""
        raise NotImplementedError

    def refit(self, draw: Draw, positions: np.ndarray, rewards: np.ndarray,
              epsilon: float) -> float:
        """Reweight and refit to one batch; returns KL(d || uniform) of the REPS weights."""
        raise NotImplementedError

    def update(self, draw: Draw, positions: np.ndarray, rewards: np.ndarray,
               epsilon: float) -> float:
        """One episodic REPS update (KL bound ``epsilon``, nats); returns the KL it used.

        ``positions`` (n, n_steps, d) are the rollouts' trajectories (planned or executed),
        ``rewards`` (n,) their returns.
        """
        return self.refit(draw, positions, np.asarray(rewards, float), epsilon)


class WeightSearch(SearchDistribution):
    """omega ~ N(mu, Sigma), refitted by REPS on the weights (``baseline``, ``shrunk``, ``mean``).

    ``explore=False`` always rolls out mu (``mean``): nothing moves it, since a batch of equal
    parameters refits to the same mean whatever its rewards.
    """

    def __init__(self, model: WritheProMP, scale: float = 1.0, explore: bool = True):
        self.model, self.explore = model, explore
        w = model.promp_.weights_
        self.reg = model.cov_regularization
        self.mean = w.mean(axis=0)
        self.cov = scale * (np.cov(w, rowvar=False, bias=True) + self.reg * np.eye(w.shape[1]))

    @property
    def dim(self) -> int:
        return len(self.mean)

    def draw(self, n: int, rng: np.random.Generator) -> Draw:
        if not self.explore:
            omega = np.tile(self.mean, (n, 1))
        else:
            omega = Gaussian(self.mean, self.cov, regularization=0.0).sample(n, rng)
        return Draw(omega, omega)

    def refit(self, draw, positions, rewards, epsilon) -> float:
        upd = reps_update(draw.params, rewards, epsilon, self.reg)
        if self.explore:
            self.mean, self.cov = upd.mean, upd.cov
        return upd.kl


class JointWritheSearch(SearchDistribution):
    """x = [w; omega], w drawn with its covariance scaled by ``scale``, omega ~ p(omega | w).

    The refit uses the writhe recomputed from the rollouts' trajectories, so the Gaussian keeps
    describing how the motion curls (``model`` must be fitted without context).
    """

    def __init__(self, model: WritheProMP, scale: float):
        self.model, self.scale = model, float(scale)
        self.n_w = model.writhe_dim_
        x = np.hstack([model.writhe_, model.promp_.weights_])
        self.reg = model.cov_regularization
        self._set(x.mean(axis=0), np.cov(x, rowvar=False, bias=True)
                  + self.reg * np.eye(x.shape[1]))

    @property
    def dim(self) -> int:
        return self.joint.gaussian.dim

    def _set(self, mean: np.ndarray, cov: np.ndarray) -> None:
        blocks = {"w": slice(0, self.n_w), "omega": slice(self.n_w, None)}
        self.joint = WritheJoint(Gaussian(mean, cov, blocks, 0.0), np.zeros(self.n_w),
                                 np.ones(self.n_w))

    def draw(self, n: int, rng: np.random.Generator) -> Draw:
        p_w = self.joint.writhe_distribution()
        w = p_w.mean + np.sqrt(self.scale) * (p_w.sample(n, rng) - p_w.mean)
        omega = self.joint.sample_weights_given_writhe(w, None, rng=rng)
        return Draw(np.hstack([w, omega]), omega)

    def refit(self, draw, positions, rewards, epsilon) -> float:
        x = np.hstack([self.model.writhe_vectors(positions), draw.weights])
        upd = reps_update(x, rewards, epsilon, self.reg)
        self._set(upd.mean, upd.cov)
        return upd.kl


class LatentSearch(SearchDistribution):
    """x = [z; s] ~ N, omega ~ p(omega | z, s) (or E[omega | z, s]) from ``joint``.

    Parameters
    ----------
    model : WritheProMP
        Its ProMP turns weights into trajectories.
    joint : WritheJoint
        Gaussian over [z; s; omega]; ``n_latent = 0`` conditions on the context alone.
    latent : ndarray, shape (n_demos, n_latent)
        The demos' z, in the joint's units (the start of the search with ``contexts``).
    contexts : ndarray, shape (n_demos, d_s), or None
    mapping : {"sample", "mean"}
    """

    def __init__(self, model: WritheProMP, joint: WritheJoint, latent: np.ndarray,
                 contexts: np.ndarray | None, mapping: str = "sample"):
        if mapping not in ("sample", "mean"):
            raise ValueError(f"mapping must be 'sample' or 'mean', got {mapping!r}")
        self.model, self.joint, self.mapping = model, joint, mapping
        self.n_z = latent.shape[1]
        parts = [latent] + ([] if contexts is None else [contexts])
        x = np.hstack(parts)
        if x.shape[1] == 0:
            raise ValueError("a latent search needs a latent part, a context or both")
        # REPS in coordinates standardized by the demos' spread: one jitter suits writhe and m.
        self.centre, self.scale = x.mean(axis=0), x.std(axis=0)
        self.scale[self.scale == 0] = 1.0
        z = (x - self.centre) / self.scale
        self.mean = z.mean(axis=0)
        self.cov = np.cov(z, rowvar=False, bias=True).reshape(x.shape[1], x.shape[1]) \
            + SEARCH_REGULARIZATION * np.eye(x.shape[1])

    @property
    def dim(self) -> int:
        return len(self.mean)

    def draw(self, n: int, rng: np.random.Generator) -> Draw:
        z = Gaussian(self.mean, self.cov, regularization=0.0).sample(n, rng)
        x = self.centre + self.scale * z
        latent, s = x[:, :self.n_z], (x[:, self.n_z:] if x.shape[1] > self.n_z else None)
        if self.mapping == "mean":
            omega = np.stack([self.joint.weights_distribution(
                None if s is None else s[i], latent[i] if self.n_z else None).mean
                for i in range(n)])
        elif self.n_z:
            omega = self.joint.sample(n, s, "conditioned", 1.0, latent, rng=rng)[0]
        else:
            omega = self.joint.sample(n, s, "baseline", rng=rng)[0]
        return Draw(z, omega)

    def refit(self, draw, positions, rewards, epsilon) -> float:
        upd = reps_update(draw.params, rewards, epsilon, SEARCH_REGULARIZATION)
        self.mean, self.cov = upd.mean, upd.cov
        return upd.kl


def pca_joint(model: WritheProMP, dim: int) -> tuple[WritheJoint, np.ndarray]:
    """A joint Gaussian over [v; s; omega], v the ``dim`` leading principal coordinates of the
    demos' positions left unexplained by their context.

    The no-writhe twin of the model's writhe: the same construction (directions of the residual
    given the context, :mod:`model.writhe_basis`) on the positions Psi omega instead of the chunk
    writhe, so p(omega | v, s) is a search space of the writhe's dimension with nothing of the
    writhe in it.

    Returns
    -------
    joint : WritheJoint
    v : ndarray, shape (n_demos, dim)
        The demos' principal coordinates (m).
    """
    w = model.promp_.weights_
    s = model.contexts_
    res = w - w.mean(axis=0)
    if s is not None:
        sc = s - s.mean(axis=0)
        res = res - sc @ np.linalg.lstsq(sc, res, rcond=None)[0]
    positions = res @ model.promp_.design(None).T  # (n_demos, n_steps * n_dofs)
    dim = int(min(dim, len(w) - 1, positions.shape[1]))
    v = PCA(n_components=dim, svd_solver="full").fit_transform(positions)
    joint = WritheJoint.fit(v, s, w, model.regularization, model.cov_regularization,
                            model.promp_.weight_projector())
    return joint, v
