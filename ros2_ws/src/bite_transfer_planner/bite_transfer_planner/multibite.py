"""Multi-bite re-planning (Appendix E, "multi-bite setting").

A greedy loop: plan a bite for the current food, take it — the bite cuts the mesh at the
face plane at the goal pose and keeps the part outside the mouth (the same slicing model as
the efficiency cost, Eq. 9; bite_transfer_core.geometry.cut.bite) — and re-plan on the new geometry, which
stays where it was on the fork, until the remaining volume falls below
``min_remaining_fraction`` of the first, ``max_bites`` were taken, or planning fails.
The robot goes back to its start configuration between bites.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from bite_transfer_core.geometry.cut import bite
from bite_transfer_core.geometry.foods import FoodModel

from bite_transfer_planner.pipeline import BitePlanner, PlanResult, Status, Weights
from bite_transfer_planner.scene import Scene


@dataclass
class BiteRecord:
    """One bite: the plan result, the food and its pose on the fork before the bite, what is
    left afterwards (None when nothing is left or the bite was not planned), volumes [m^3]."""

    index: int
    result: PlanResult
    food_before: FoodModel
    T_fork_food_before: np.ndarray
    food_after: FoodModel | None
    T_fork_food_after: np.ndarray | None
    volume_before: float
    volume_after: float


@dataclass
class MultiBiteResult:
    bites: list[BiteRecord] = field(default_factory=list)
    reason: str = ""
    initial_volume: float = 0.0

    @property
    def remaining_volume(self) -> float:
        return self.bites[-1].volume_after if self.bites else self.initial_volume

    @property
    def ok(self) -> bool:
        """At least one bite was planned."""
        return any(b.result.status == Status.SUCCESS for b in self.bites)


def plan_bites(planner: BitePlanner, scene: Scene, method: str = "ce", weights: Weights | None = None,
               seed: int = 0, max_bites: int | None = None, min_remaining_fraction: float | None = None,
               start_q: np.ndarray | None = None) -> MultiBiteResult:
    """Plan bite after bite for ``scene``'s food (see the module docstring)."""
    params = scene.params
    max_bites = params.max_bites if max_bites is None else int(max_bites)
    frac = params.min_remaining_fraction if min_remaining_fraction is None else float(min_remaining_fraction)
    if max_bites < 1:
        raise ValueError(f"max_bites: must be at least 1, got {max_bites}")
    if not 0.0 <= frac < 1.0:
        raise ValueError(f"min_remaining_fraction: must be in [0, 1), got {frac}")
    out = MultiBiteResult(initial_volume=float(scene.food.volume))
    food, t_ff = scene.food, scene.T_fork_food
    for k in range(max_bites):
        current = Scene(food, t_ff, scene.mouth, scene.T_base_mouth, params)
        try:
            result = planner.plan(current, method, weights, seed + k, start_q=start_q)
        finally:
            current.close()
        vol = float(food.volume)
        if result.status != Status.SUCCESS:
            out.bites.append(BiteRecord(k, result, food, t_ff, None, None, vol, vol))
            out.reason = f"bite {k + 1}: {result.status.name}: {result.message}"
            return out
        left, t_new = bite(food, result.plan.food_poses[-1], return_transform=True)
        after = float(left.volume) if left is not None else 0.0
        t_after = t_ff @ t_new if left is not None else None
        out.bites.append(BiteRecord(k, result, food, t_ff, left, t_after, vol, after))
        if left is None or after < frac * out.initial_volume:
            out.reason = (f"done: {after / out.initial_volume:.1%} of the food left after {k + 1} bite(s) "
                          f"(threshold {frac:.0%})")
            return out
        if after >= vol * (1.0 - 1e-6):
            out.reason = f"bite {k + 1} took no food: stopping"
            return out
        food, t_ff = left, t_after
    out.reason = f"bite limit reached: {max_bites} bites, {out.remaining_volume / out.initial_volume:.1%} left"
    return out
