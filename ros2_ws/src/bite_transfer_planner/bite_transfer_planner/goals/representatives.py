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
from bite_transfer_core.metric import pairwise_pose_distance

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


def recheck_order(scene: Scene, samples: np.ndarray, clusters: ClusteringResult,
                  by_efficiency: bool) -> list[np.ndarray]:
    """Per cluster, its members in the order a representative is taken: by J_E (Eq. 9) with
    ``by_efficiency``, else the medoid first and then by pose distance from it."""
    eff = efficiency_cost(scene.food, samples, scene.params.efficiency_root) if by_efficiency else None
    out = []
    for k, medoid in enumerate(clusters.medoid_indices):
        members = np.flatnonzero(clusters.labels == k)
        if eff is not None:
            members = members[np.argsort(eff[members], kind="stable")]
        else:
            d = pairwise_pose_distance(samples[np.concatenate([[medoid], members])],
                                       scene.params.rotation_weight)[0, 1:]
            members = members[np.argsort(d, kind="stable")]
        out.append(np.concatenate([[medoid], members[members != medoid]]) if eff is None else members)
    return out


def recheck_representatives(scene: Scene, samples: np.ndarray, orders: list[np.ndarray],
                            tries: int) -> tuple[np.ndarray, np.ndarray]:
    """For a sampler whose check may accept infeasible goals (the learned one): per cluster, the
    first of its ordered members (:func:`recheck_order`) that passes the scene's C0-C2 check,
    trying at most ``tries`` each, one batch per round; (indices (K,), passed (K,) bool).  A
    cluster none of whose tried members passes keeps its first member, marked failed."""
    idx = np.array([o[0] for o in orders], dtype=int)
    passed = np.zeros(len(orders), dtype=bool)
    for r in range(int(tries)):
        todo = [k for k in range(len(orders)) if not passed[k] and r < len(orders[k])]
        if not todo:
            break
        cand = np.array([orders[k][r] for k in todo], dtype=int)
        ok = scene.goal_batch_check(scene.mouth, scene.food.vertices, scene.food.edges, samples[cand])
        for k, i, good in zip(todo, cand, ok):
            if good:
                idx[k], passed[k] = i, True
    return idx, passed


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


def goal_distribution(scene: Scene, q_seed: np.ndarray | None = None) -> GoalDistribution:
    """The D_g that :func:`find_goals` samples for ``scene`` and start joints ``q_seed``: the
    roll limited about the start fork's (``params.roll_limit``) when a start is given."""
    params = scene.params
    reference = None
    if q_seed is not None and params.roll_limit < math.pi:
        reference = (scene.T_mouth_base @ scene.robot.fk(q_seed))[:3, :3]   # the start's fork in the mouth frame
    return GoalDistribution.from_params(params, scene.food.extents, reference)


def find_goals(scene: Scene, seed: int = 0, comfort: ComfortCache | None = None,
               q_seed: np.ndarray | None = None, distribution=None, prefer_efficient: bool = False,
               check=None, pull: bool = False) -> GoalSet:
    """Sample, cluster and check goals for ``scene`` (deterministic for a seed).

    ``comfort``: reuse an evaluator across calls (created and closed here if None);
    ``q_seed``: IK seed for the goals (the start joints); ``distribution``: replaces D_g
    (an object with ``sample(n, rng, T_fork_food)``, e.g. the fixed-pose baseline's);
    ``prefer_efficient``: cluster representatives by J_E (cluster_representatives) instead of
    the medoids themselves; ``check``: the sampler's batch check (default the scene's
    projection cascade, C0-C2). Another check (e.g. learned.LearnedCheck) may accept
    infeasible goals, so the representatives then get the scene's C0-C2 check first (App. A).
    ``pull``: the goals' IK solutions are pulled toward ``q_seed`` (Scene.exact_goal_check).
    Returns a GoalSet whose ``reason`` says why there are no goals when there are none.
    """
    params = scene.params
    rng = np.random.default_rng(seed)
    if distribution is None:
        distribution = goal_distribution(scene, q_seed)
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
    if check is not None:   # an approximate sampler: recheck the representatives, falling back on members
        orders = recheck_order(scene, samples.goals, clusters, prefer_efficient)
        reps, relabelled = recheck_representatives(scene, samples.goals, orders, params.learned_recheck)
        clusters.medoid_indices = reps
        checks = [scene.exact_goal_check(samples.goals[i], q_seed, pull) if ok else
                  GoalCheck(False, np.zeros(7), "sampler false positive (fails the projection/C2 check)")
                  for i, ok in zip(reps, relabelled)]
    else:
        if prefer_efficient:
            clusters.medoid_indices = cluster_representatives(scene, samples.goals, clusters)
        checks = [scene.exact_goal_check(samples.goals[i], q_seed, pull) for i in clusters.medoid_indices]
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
