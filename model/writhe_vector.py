"""Writhe vectors of trajectories against writhe segments (Sect. 3.3, Algorithm 3).

Each trajectory is split into ``n_chunks`` contiguous chunks of its edges (M_sub >= 2 N_W in the
paper, a separate parameter from the #C of Eq. (20)). Component (chunk i, segment j) is the GLI of
chunk i against segment j, summed over the chunk's fine edges: the GLI is additive over a chain,
so the components of one segment add up to the GLI of the whole trajectory against it, and the
fine edges keep each term small and well conditioned.

Chunks are cut by edge index, i.e. by the fraction of the samples: trajectories whose vectors
are compared (demos, samples, executed motions) should be sampled on a common phase grid.

Layout: ``w[i * n_segments + j]`` is chunk i against segment j, i.e. ``w.reshape(n_chunks,
n_segments)``. All trajectories are evaluated in one call: they are joined into a single
polyline for :func:`model.writhe.gli_matrix` and the joining edges are dropped.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_positive_int
from .errors import InvalidInputError
from .writhe import gli_matrix

__all__ = ["chunk_bounds", "chunk_writhe", "writhe_vectors"]


def chunk_bounds(n_edges: int, n_chunks: int) -> np.ndarray:
    """Edge indices splitting ``n_edges`` edges into ``n_chunks`` near-equal chunks.

    Returns
    -------
    ndarray of int, shape (n_chunks + 1,)
        Chunk i holds edges ``bounds[i]:bounds[i + 1]`` (edge k joins points k and k + 1).
    """
    n_edges = as_positive_int(n_edges, "n_edges")
    n_chunks = as_positive_int(n_chunks, "n_chunks")
    if n_chunks > n_edges:
        raise InvalidInputError(
            f"n_chunks ({n_chunks}) exceeds the number of edges ({n_edges}); use fewer chunks "
            "or a finer time grid"
        )
    return np.rint(np.linspace(0, n_edges, n_chunks + 1)).astype(int)


def _as_trajectories(trajectories) -> tuple[np.ndarray, bool]:
    x = as_finite_array(trajectories, "trajectories", ndim=(2, 3), last=(2, 3))
    single = x.ndim == 2
    if single:
        x = x[None]
    if x.shape[-1] == 2:  # planar data lives in z = 0
        x = np.concatenate([x, np.zeros(x.shape[:-1] + (1,))], axis=-1)
    if x.shape[1] < 2:
        raise InvalidInputError(f"trajectories need at least 2 points, got {x.shape[1]}")
    return x, single


def chunk_writhe(trajectories: ArrayLike, segments: ArrayLike, n_chunks: int) -> np.ndarray:
    """GLI of every chunk of every trajectory against every segment (Algorithm 3, Eq. (10)).

    Parameters
    ----------
    trajectories : array_like, shape (n_traj, n_steps, 3) or (n_steps, 3)
        Positions (m); a last axis of 2 is padded with z = 0.
    segments : array_like, shape (n_segments, 2, 3)
        Writhe segments (m).
    n_chunks : int
        Number of chunks M_sub per trajectory (<= n_steps - 1).

    Returns
    -------
    ndarray, shape (n_traj, n_chunks, n_segments) or (n_chunks, n_segments)
        Summed over chunks it gives the GLI of each whole trajectory against each segment.
    """
    x, single = _as_trajectories(trajectories)
    seg = as_finite_array(segments, "segments", ndim=3)
    if seg.shape[1:] != (2, 3):
        raise InvalidInputError(f"segments must have shape (n_segments, 2, 3), got {seg.shape}")
    n_traj, n_steps, _ = x.shape
    bounds = chunk_bounds(n_steps - 1, n_chunks)
    edges = gli_matrix(x.reshape(-1, 3), seg)  # includes the n_traj - 1 joining edges
    edges = np.concatenate([edges, np.zeros((1, len(seg)))]).reshape(n_traj, n_steps, len(seg))
    out = np.add.reduceat(edges[:, : n_steps - 1], bounds[:-1], axis=1)
    return out[0] if single else out


def writhe_vectors(trajectories: ArrayLike, segments: ArrayLike, n_chunks: int) -> np.ndarray:
    """Writhe vectors w in R^{n_chunks * n_segments} (Sect. 3.3, Algorithm 3).

    Parameters
    ----------
    trajectories : array_like, shape (n_traj, n_steps, 3) or (n_steps, 3)
        Positions (m); a last axis of 2 is padded with z = 0.
    segments : array_like, shape (n_segments, 2, 3)
        Writhe segments (m).
    n_chunks : int
        Number of chunks M_sub per trajectory.

    Returns
    -------
    ndarray, shape (n_traj, n_chunks * n_segments) or (n_chunks * n_segments,)
        ``w[..., i * n_segments + j]``: GLI of chunk i against segment j.
    """
    cw = chunk_writhe(trajectories, segments, n_chunks)
    return cw.reshape(cw.shape[:-2] + (-1,))
