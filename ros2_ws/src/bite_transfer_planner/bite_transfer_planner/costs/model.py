"""The method cost model (Section IV, Eqs. 5-15) and its weights.

=============  ====================================  ======================================
method         g (cost so far, start tree)           h (heuristic to goal p_G)
=============  ====================================  ======================================
distance       sum d (Eq. 5)                         d(p, p_G) (Eq. 6)
efficiency     sum d (Eq. 10)                        d + beta_E J_E(p_G) (Eq. 11)
comfort        sum d (1 + gamma_C J_C(mid)) (12/14)  d + beta_C J_C(p_G) (Eq. 13)
ce             sum d (1 + gamma_C J_C(mid)) (Eq. 14)  d + beta_C J_C + beta_E J_E (Eq. 15)
=============  ====================================  ======================================

d is the pose metric of ``bite_transfer_core.metric``; J_C the comfort cost (comfort.py,
Eq. 12), J_E the efficiency cost (efficiency.py, Eq. 9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.metric import pose_distance

COMFORT_METHODS = ("comfort", "ce")
EFFICIENCY_METHODS = ("efficiency", "ce")
WEIGHTED_METHODS = COMFORT_METHODS + EFFICIENCY_METHODS  # the calmer-arm options apply to these only
WEIGHT_NAMES = ("beta_e", "beta_c", "gamma_c")


@dataclass
class Weights:
    """Cost weights beta_E, beta_C, gamma_C (Eqs. 11-15); None takes the PlannerParams value.

    All three None or zero (a default-constructed CostWeights message) means the Table II
    defaults: the one place that rule lives is :meth:`resolve`.
    """

    beta_e: float | None = None
    beta_c: float | None = None
    gamma_c: float | None = None

    def is_default(self) -> bool:
        """True when every weight is None or zero: use the PlannerParams (Table II) values."""
        return all(v is None or v == 0 for v in (self.beta_e, self.beta_c, self.gamma_c))

    def resolve(self, params) -> tuple[float, float, float]:
        """(beta_e, beta_c, gamma_c) with defaults filled from ``params``; ValueError naming
        ``weights.<name>`` for a negative or non-finite weight."""
        if self.is_default():
            return params.beta_e, params.beta_c, params.gamma_c
        out = []
        for name in WEIGHT_NAMES:
            v = getattr(self, name)
            if v is not None and (not math.isfinite(v) or v < 0):
                raise ValueError(f"weights.{name}: must be finite and non-negative, got {v}")
            out.append(getattr(params, name) if v is None else float(v))
        return tuple(out)


@dataclass
class CostModel:
    """The method's weights: g = sum d (1 + gamma_c J_C(mid)), goal terms beta_c J_C + beta_e J_E."""

    method: str
    beta_e: float
    beta_c: float
    gamma_c: float
    rotation_weight: float
    joint_weight: float = 0.0   # [1/rad] params.joint_travel_weight for the weighted methods
    range_limit: float = 0.0    # [rad] params.joint_range_limit for the weighted methods (0: none)

    @classmethod
    def for_method(cls, method: str, params, weights: Weights | None = None) -> CostModel:
        be, bc, gc = (weights or Weights()).resolve(params)
        weighted = method in WEIGHTED_METHODS  # (the baselines keep the paper's search)
        return cls(method,
                   be if method in EFFICIENCY_METHODS else 0.0,
                   bc if method in COMFORT_METHODS else 0.0,
                   gc if method in COMFORT_METHODS else 0.0,
                   params.rotation_weight,
                   params.joint_travel_weight if weighted else 0.0,
                   params.joint_range_limit if weighted else 0.0)

    @property
    def weighted(self) -> bool:
        """A method with comfort or efficiency terms; the calmer-arm options (joint_travel_weight,
        joint_range_limit, goal_ik_pull, joint_shortcut_iterations) apply to these only: the baselines
        (distance, fixed) plan as in the paper."""
        return self.method in WEIGHTED_METHODS

    @property
    def uses_edge_comfort(self) -> bool:
        return self.gamma_c > 0

    def goal_terms(self, goal) -> float:
        """beta_C J_C(p_G) + beta_E J_E(p_G) of a goal (Eqs. 11, 13, 15)."""
        return self.beta_c * goal.comfort + self.beta_e * goal.efficiency

    def joint_bound(self, q_a, q_b):
        """joint_weight * |q_b - q_a|_1: the least joint term of any path between the two
        configurations (q_a may be (N, 7): one bound per row); 0 without ``joint_weight``."""
        if self.joint_weight <= 0:
            return 0.0
        return self.joint_weight * np.abs(np.asarray(q_b, float) - np.asarray(q_a, float)).sum(axis=-1)

    def distance(self, t_a, t_b) -> float:
        return float(pose_distance(t_a, t_b, self.rotation_weight))

    def edge_terms(self, comfort, t_a, q_a, t_b, q_b) -> tuple[float, float, float]:
        """(d, J_C at the edge midpoint (0 where the method or the edge has none), the joint term) of
        :meth:`edge`, which is d (1 + gamma_C J_C) + the joint term."""
        d = self.distance(t_a, t_b)
        extra = 0.0
        if self.joint_weight > 0 and q_a is not None and q_b is not None:
            extra = self.joint_weight * float(np.abs(np.asarray(q_b, float) - np.asarray(q_a, float)).sum())
        if not self.uses_edge_comfort or comfort is None or d == 0.0:
            return d, 0.0, extra
        return d, comfort.evaluator.edge_cost(t_a, q_a, t_b, q_b), extra

    def edge(self, comfort, t_a, q_a, t_b, q_b) -> float:
        """Eq. 5 / Eq. 14: d (1 + gamma_C J_C at the edge midpoint); with ``joint_weight`` (our
        departure, off by default) plus joint_weight * sum |q_b - q_a|."""
        d, j, extra = self.edge_terms(comfort, t_a, q_a, t_b, q_b)
        return d * (1.0 + self.gamma_c * j) + extra
