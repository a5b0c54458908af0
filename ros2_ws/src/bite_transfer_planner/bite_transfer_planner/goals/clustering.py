"""k-medoids clustering of feasible goal poses (Section III-B "Clustering Goal Food Poses",
Algorithm 1 last line, Appendix A).

Medoids are members of the sampled set, so they satisfy the same constraint check as the
samples (the paper's reason for medoid rather than mean clustering). FasterPAM from the
``kmedoids`` package over the pose-metric distance matrix (costs/distance.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import kmedoids
import numpy as np
from bite_transfer_core.metric import pairwise_pose_distance


@dataclass
class ClusteringResult:
    """``medoid_indices`` (K,) into the goals, ``labels`` (N,), ``loss`` (sum of distances
    to the medoids [m]) and ``elapsed`` [s]."""

    medoid_indices: np.ndarray
    labels: np.ndarray
    loss: float
    elapsed: float


def cluster_goals(goals: np.ndarray, k: int, rotation_weight: float, seed: int = 0) -> ClusteringResult:
    """Cluster goal transforms (N, 4, 4) into at most ``k`` medoids (deterministic for a seed).

    With N <= k every goal is its own medoid. Raises ValueError for an empty set or k < 1.
    """
    goals = np.asarray(goals, float)
    if k < 1:
        raise ValueError(f"k: must be at least 1, got {k}")
    start = time.perf_counter()
    n = goals.shape[0]
    if n == 0:
        raise ValueError("goals: no goal poses to cluster")
    if n <= k:
        return ClusteringResult(np.arange(n), np.arange(n), 0.0, time.perf_counter() - start)
    diss = pairwise_pose_distance(goals, rotation_weight)
    res = kmedoids.fasterpam(diss, k, max_iter=100, init="build", random_state=seed, n_cpu=1)
    medoids = np.asarray(res.medoids, dtype=int)
    order = np.argsort(medoids)
    relabel = np.empty_like(order)
    relabel[order] = np.arange(len(order))
    return ClusteringResult(medoids[order], relabel[np.asarray(res.labels, dtype=int)], float(res.loss),
                            time.perf_counter() - start)
