"""Goal generation: sample D_g with the projection check, cluster, check the medoids exactly,
and score them (Section III-B, Algorithm 1, Appendix A; costs Eq. 9 and Eq. 13).

    samples  = Algorithm 1 (projection check incl. the fork and hand, C0 + C1)   sampling.py
    medoids  = k-medoids of the samples in the pose metric                         clustering.py
    goals    = medoids that pass the exact check: IK reachable, C0/C1 with fcl      scene.py
    costs    = J_E (exact clipped volume) and J_C (16 x 16 rays) at each goal       costs/

The result feeds the h-BiRRT (one goal tree per goal) and the ``bite-transfer sample`` CLI.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.efficiency import efficiency_cost
from bite_transfer_planner.goals.clustering import ClusteringResult, cluster_goals
from bite_transfer_planner.goals.sampling import GoalDistribution, SamplingResult, sample_feasible_goals
from bite_transfer_planner.scene import GoalCheck, Scene


@dataclass
class Goal:
    """A checked goal: T_mouth_food (4, 4), IK solution q (7,) [rad], J_C and J_E at it,
    and its index in the samples."""

    T_mouth_food: np.ndarray
    q: np.ndarray
    comfort: float
    efficiency: float
    sample_index: int


@dataclass
class GoalSet:
    """Everything goal generation produced, with timings [s]."""

    sampling: SamplingResult
    clustering: ClusteringResult | None
    checks: list[GoalCheck]
    goals: list[Goal]
    timings: dict = field(default_factory=dict)
    reason: str = "ok"

    @property
    def medoids(self) -> np.ndarray:
        """(K, 4, 4) medoid poses (before the exact check)."""
        if self.clustering is None:
            return np.zeros((0, 4, 4))
        return self.sampling.goals[self.clustering.medoid_indices]


def _check_goal(scene: Scene, T_mouth_food: np.ndarray, q_seed, relabel: bool) -> GoalCheck:
    """The exact goal check; with ``relabel``, the scene's C0-C2 batch check first (for goals
    sampled with an approximate check)."""
    if relabel and not scene.goal_batch_check(scene.mouth, scene.food.vertices, scene.food.edges,
                                              T_mouth_food[None])[0]:
        return GoalCheck(False, np.zeros(7), "sampler false positive (fails the projection/C2 check)")
    return scene.exact_goal_check(T_mouth_food, q_seed)


def cluster_representatives(scene: Scene, samples: np.ndarray, clusters: ClusteringResult) -> np.ndarray:
    """Per cluster, the member with the lowest efficiency cost J_E (Eq. 9) instead of the medoid.

    Our refinement of Appendix A's medoid goals for methods that weigh efficiency: the members
    of a cluster are close in the pose metric (similar comfort), so the cheapest-to-evaluate
    term picks among them — one vectorised J_E over all N samples. The result is
    still a member of the sampled, projection-checked set, and passes the same exact check."""
    eff = efficiency_cost(scene.food, samples, scene.params.efficiency_root)
    out = clusters.medoid_indices.copy()
    for k in range(len(out)):
        members = np.flatnonzero(clusters.labels == k)
        if members.size:
            out[k] = members[np.argmin(eff[members])]
    return out


def find_goals(scene: Scene, seed: int = 0, comfort: ComfortCache | None = None,
               q_seed: np.ndarray | None = None, distribution=None, prefer_efficient: bool = False,
               check=None) -> GoalSet:
    """Sample, cluster and check goals for ``scene`` (deterministic for a seed).

    ``comfort``: reuse an evaluator across calls (created and closed here if None);
    ``q_seed``: IK seed for the goals (the start joints); ``distribution``: replaces D_g
    (an object with ``sample(n, rng, T_fork_food)``, e.g. the fixed-pose baseline's);
    ``prefer_efficient``: cluster representatives by J_E (cluster_representatives) instead of
    the medoids themselves; ``check``: the sampler's batch check (default the scene's
    projection cascade, C0-C2). Another check (e.g. learned.LearnedCheck) may accept
    infeasible goals, so the representatives then get the scene's C0-C2 check first (App. A).
    Returns a GoalSet whose ``reason`` says why there are no goals when there are none.
    """
    params = scene.params
    rng = np.random.default_rng(seed)
    if distribution is None and q_seed is not None and params.roll_limit < math.pi:
        reference = (scene.T_mouth_base @ scene.robot.fk(q_seed))[:3, :3]   # the start's fork in the mouth frame
        distribution = GoalDistribution.from_params(params, scene.food.extents, reference)
    t0 = time.perf_counter()
    samples = sample_feasible_goals(scene.mouth, scene.food, scene.T_fork_food, params, rng,
                                    check=check or scene.goal_batch_check, distribution=distribution)
    t1 = time.perf_counter()
    timings = {"sampling": t1 - t0}
    if samples.n_goals == 0:
        timings.update(clustering=0.0, checking=0.0, costs=0.0)
        return GoalSet(samples, None, [], [], timings,
                       f"no feasible goal among {samples.n_candidates} candidates ({samples.reason})")
    clusters = cluster_goals(samples.goals, params.n_clusters, params.rotation_weight, seed)
    t2 = time.perf_counter()
    timings["clustering"] = t2 - t1
    if prefer_efficient:
        clusters.medoid_indices = cluster_representatives(scene, samples.goals, clusters)
    checks = [_check_goal(scene, samples.goals[i], q_seed, check is not None) for i in clusters.medoid_indices]
    t3 = time.perf_counter()
    timings["checking"] = t3 - t2
    passed = [(i, c) for i, c in zip(clusters.medoid_indices, checks) if c.ok]
    own = comfort is None
    comfort = comfort or ComfortCache(scene)
    try:
        goals = []
        if passed:
            poses = samples.goals[[i for i, _ in passed]]
            eff = efficiency_cost(scene.food, poses, params.efficiency_root)
            for (i, c), t, e in zip(passed, poses, np.atleast_1d(eff)):
                goals.append(Goal(t, c.q, comfort.cost(t, c.q), float(e), int(i)))
    finally:
        if own:
            comfort.close()
    timings["costs"] = time.perf_counter() - t3
    reason = "ok"
    if not goals:
        reasons = sorted({c.reason for c in checks})
        reason = f"no medoid passed the exact check: {'; '.join(reasons)}"
    return GoalSet(samples, clusters, checks, goals, timings, reason)
