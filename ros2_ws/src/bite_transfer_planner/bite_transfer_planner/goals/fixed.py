"""The fixed-pose baseline's goals (Section V-A, "Fixed Pose")."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.transforms import axis_angle_to_matrix, make_transform

from bite_transfer_planner.goals.sampling import GoalDistribution

FIXED_TILT_DEG = {"carrot": 45.0, "celery": 45.0, "cantaloupe": 45.0, "strawberry": 30.0}


def fixed_food_rotation(food_type: str) -> np.ndarray:
    """The fixed final food orientation of the baseline (Section V-A, "Fixed Pose"), per food
    type and independent of the pose on the fork and the size (hard-coded like the paper's,
    after the tilted-angled transfer of the food manipulation taxonomy): the food's long axis
    (food +z; the strawberry's tip) points into the mouth, tilted FIXED_TILT_DEG from the
    mouth axis toward mouth +x, in the mouth's horizontal plane.

    Straight end-on (0 deg) is not used: with the food skewered across the tines, the fork and
    the Panda hand would then lie in the face plane. The roll about the food's own axis is left
    to the sampler (FixedOrientationDistribution): it does not change how a carrot, a celery
    stick or a strawberry looks."""
    tilt = math.radians(FIXED_TILT_DEG.get(food_type, 45.0))
    s, c = math.sin(tilt), math.cos(tilt)
    z = np.array([s, 0.0, -c])
    x = np.array([0.0, 1.0, 0.0])
    return np.column_stack([x, np.cross(z, x), z])


@dataclass
class FixedOrientationDistribution:
    """Goals of the fixed-pose baseline: the fixed food rotation with a free roll about the
    food's long axis, food centre offsets from D_g."""

    rotation: np.ndarray
    base: GoalDistribution

    def sample(self, n: int, rng: np.random.Generator, T_fork_food) -> np.ndarray:
        offsets = self.base.sample_offsets(n, rng)
        roll = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), rng.uniform(-math.pi, math.pi, n))
        return make_transform(self.rotation @ roll, offsets)


def fixed_distribution(scene) -> FixedOrientationDistribution:
    base = GoalDistribution.from_params(scene.params, scene.food.extents)
    return FixedOrientationDistribution(fixed_food_rotation(scene.food.food_type), base)
