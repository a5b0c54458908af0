"""The bite: cut a food item at the face plane and keep what stays outside the mouth.

The multi-bite model of the paper (Appendix E, "multi-bite setting"; the slicing model of the
efficiency cost, Eq. 9): at the goal pose T_mouth_food the person bites off everything on the
mouth side of the face plane (z < 0 in the mouth frame) and the part at z >= 0 stays on the
fork.  One cut serves the planner's multi-bite loop (``bite_transfer_planner.multibite``) and
the fake hardware's person (``bite_transfer_control.sim``), which is why it lives here.

The cut is an exact mesh boolean (manifold3d ``trim_by_plane``); the rest is re-framed as a
food of its own (centroid, principal axes: geometry/foods.py).  Units: m, m^3.
"""

from __future__ import annotations

import numpy as np

from bite_transfer_core.geometry.foods import FoodModel, food_from_mesh, from_manifold, to_manifold

MIN_VOLUME = 1e-12  # [m^3] a rest smaller than this counts as nothing left


def bite(food: FoodModel, T_mouth_food, return_transform: bool = False, min_volume: float = MIN_VOLUME):
    """Cut the food at the face plane (z = 0 at pose T_mouth_food (4,4)) and keep the part
    outside the mouth (z >= 0), re-expressed in its own food frame.

    Returns a FoodModel (same food_type), or None if less than ``min_volume`` [m^3] is left.
    With ``return_transform``: (FoodModel | None, T_food_newfood (4,4)), the new food frame
    in the old one, so that the new pose on the fork is T_fork_food @ T_food_newfood.
    """
    t = np.asarray(T_mouth_food, dtype=float)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"T_mouth_food: need a finite (4, 4) transform, got shape {t.shape}")
    man = to_manifold(food.vertices, food.faces)
    # the food in the mouth frame, trimmed to the half-space z >= 0
    man_m = man.transform(t[:3, :4]).trim_by_plane((0.0, 0.0, 1.0), 0.0)
    if man_m.is_empty() or man_m.volume() < min_volume:
        return (None, np.eye(4)) if return_transform else None
    # back into the old food frame, then re-framed
    t_inv = np.linalg.inv(t)
    v, f = from_manifold(man_m.transform(t_inv[:3, :4]))
    new = food_from_mesh(v, f, food.food_type)
    return (new, new.T_source_food) if return_transform else new


def volume_inside(food: FoodModel, T_mouth_food) -> float:
    """[m^3] the volume a bite at T_mouth_food (4,4) takes: the food's volume minus the rest."""
    rest = bite(food, T_mouth_food)
    return float(food.volume) - (float(rest.volume) if rest is not None else 0.0)
