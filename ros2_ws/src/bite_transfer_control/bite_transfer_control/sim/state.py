"""What the fake hardware's physics hands to its camera (node-free, picklable).

The physics thread owns the PyBullet world; the camera renders in a separate process from a
snapshot of the scene: these dataclasses are that snapshot.  Units: m, rad, s; poses are
(4, 4) homogeneous transforms in ``base``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The natural colours of the user study's foods (RGBA in [0, 1]), so that segmenting the food
# from the fork, the hand and the face by colour is a real problem.
FOOD_COLOURS: dict[str, tuple[float, float, float, float]] = {
    "carrot": (0.93, 0.45, 0.08, 1.0),       # orange
    "celery": (0.55, 0.76, 0.33, 1.0),       # green
    "strawberry": (0.80, 0.07, 0.12, 1.0),   # red
    "cantaloupe": (0.99, 0.72, 0.47, 1.0),   # pale orange
    "custom": (0.85, 0.80, 0.55, 1.0),
}


def food_colour(food_type: str) -> tuple[float, float, float, float]:
    return FOOD_COLOURS.get(food_type, FOOD_COLOURS["custom"])


@dataclass(frozen=True)
class FoodSnapshot:
    """The food as it is now: its mesh in the food frame, its type and a version that changes
    whenever the mesh does (a bite, a new food), so a renderer rebuilds only then."""

    food_type: str
    vertices: np.ndarray  # (V, 3) [m], food frame
    faces: np.ndarray     # (F, 3) int
    version: int


@dataclass(frozen=True)
class SceneSnapshot:
    """One instant of the simulation, for rendering.

    stamp: sim time [s]; q: (7,) arm joints [rad]; T_base_food: (4, 4); food: None when all
    of it was eaten; T_base_mouth: (4, 4) the person's mouth frame now (head motion included);
    mouth_width, mouth_height, mouth_depth: the elliptical-tube mouth [m]."""

    stamp: float
    q: np.ndarray
    T_base_food: np.ndarray
    food: FoodSnapshot | None
    T_base_mouth: np.ndarray
    mouth_width: float
    mouth_height: float
    mouth_depth: float
