"""A PlanBite request as a planning problem, and the freshness policy of the /mouth_state
fallback.

Empty parts of a request: a food without mesh vertices or a mouth with width == height == 0
(a default-constructed message) mean "use the latest /food_geometry or /mouth_state"
(``latest_food``/``latest_mouth`` arguments); an empty ``start`` is the planner's home
configuration; ``method == ""`` and ``timeout == 0`` are the node's defaults; all-zero
weights are the PlannerParams (Table II) values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from bite_transfer_core.geometry.foods import FoodModel
from bite_transfer_core.ros.time import to_nanoseconds
from bite_transfer_msgs.msg import FoodGeometry, MouthState
from bite_transfer_msgs.srv import PlanBite

from bite_transfer_planner.costs.model import Weights
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.ros import validation
from bite_transfer_planner.ros.conversions import (
    food_from_msg,
    food_is_empty,
    food_to_msg,
    mouth_from_msg,
    mouth_is_empty,
    mouth_to_msg,
    start_from_msg,
    start_to_msg,
    weights_from_msg,
    weights_to_msg,
)
from bite_transfer_planner.scene import Scene


@dataclass
class PlanProblem:
    """Everything BitePlanner.plan needs, from one PlanBite request.

    scene: Scene (food in its canonical frame, p_f, mouth, T_base_mouth, params);
    T_source_food (4, 4): the request food message's frame -> the canonical food frame
    (for expressing the output food poses in the message's frame); start_q (7,) or None;
    timeout [s] > 0 (the total budget) or None (the planner's budgets); food_source and
    mouth_source: "request" or the topic the part came from.
    """

    scene: Scene
    method: str
    weights: Weights
    seed: int
    timeout: float | None
    start_q: np.ndarray | None
    T_source_food: np.ndarray
    food_source: str = "request"
    mouth_source: str = "request"


@dataclass
class LatestFood:
    """A converted /food_geometry message (or the reason it could not be converted)."""

    food: FoodModel | None
    T_fork_food: np.ndarray | None
    error: str = ""

    @classmethod
    def from_msg(cls, msg: FoodGeometry) -> LatestFood:
        try:
            food, t = food_from_msg(msg)
        except ValueError as exc:
            return cls(None, None, str(exc))
        return cls(food, t)


def request_to_problem(req: PlanBite.Request, params: PlannerParams, default_method: str = "ce",
                       default_timeout: float = 0.0, latest_food: LatestFood | None = None,
                       latest_mouth: MouthState | None = None) -> PlanProblem:
    """Validate and convert a PlanBite request; ValueError naming the field when it is bad."""
    method = validation.check_method(req.method, default_method)
    timeout = validation.check_timeout(req.timeout) or float(default_timeout) or None
    weights = weights_from_msg(req.weights)
    start_q = start_from_msg(req.start)

    food_empty, mouth_empty = food_is_empty(req.food), mouth_is_empty(req.mouth)
    missing = []
    if food_empty and latest_food is None:
        missing.append("food: the request has no mesh and no /food_geometry has been received")
    if mouth_empty and latest_mouth is None:
        missing.append("mouth: the request has width = height = 0 and no /mouth_state has been received")
    if missing:
        raise ValueError("; ".join(missing))
    if food_empty:
        if latest_food.food is None:
            raise ValueError(f"food (latest /food_geometry): {latest_food.error}")
        food, t_fork_food = latest_food.food, latest_food.T_fork_food
    else:
        food, t_fork_food = food_from_msg(req.food)
    if mouth_empty:
        try:
            mouth, t_base_mouth = mouth_from_msg(latest_mouth, params.mouth_depth, require_detected=True)
        except ValueError as exc:
            raise ValueError(f"mouth (latest /mouth_state): {exc}") from None
    else:
        mouth, t_base_mouth = mouth_from_msg(req.mouth, params.mouth_depth)
    scene = Scene(food, t_fork_food, mouth, t_base_mouth, params)
    return PlanProblem(scene, method, weights, int(req.seed), timeout, start_q, food.T_source_food.copy(),
                       "/food_geometry" if food_empty else "request",
                       "/mouth_state" if mouth_empty else "request")


def request_from_scene(scene: Scene, method: str = "", seed: int = 0, timeout: float = 0.0,
                       weights: Weights | None = None, start_q: np.ndarray | None = None) -> PlanBite.Request:
    """A PlanBite request for ``scene`` (its food mesh, p_f, mouth and mouth pose)."""
    req = PlanBite.Request()
    req.food = food_to_msg(scene.food, scene.T_fork_food)
    req.mouth = mouth_to_msg(scene.mouth, scene.T_base_mouth)
    req.start = start_to_msg(start_q)
    req.method = method
    req.weights = weights_to_msg(weights, scene.params)
    req.seed = int(seed)
    req.timeout = float(timeout)
    return req


def message_age(stamp, now_ns: int, received: float, now: float) -> tuple[float, str]:
    """(age [s], what it is measured by) of a received message: by its header ``stamp``
    (builtin_interfaces/Time) against ``now_ns`` [ns] of the same clock when the stamp is set,
    else by ``now - received`` [s, monotonic].  Negative: stamped in the future."""
    if stamp.sec or stamp.nanosec:
        return (int(now_ns) - to_nanoseconds(stamp)) * 1e-9, "header.stamp"
    return float(now) - float(received), "time since it was received"


def mouth_age_error(stamp, now_ns: int, received: float, now: float, max_age: float) -> str | None:
    """Why the latest /mouth_state is too old (or stamped too far in the future) to plan
    with, or None; ``max_age`` [s], 0 = no limit."""
    if max_age <= 0:
        return None
    age, basis = message_age(stamp, now_ns, received, now)
    if age > max_age:
        return (f"mouth (latest /mouth_state): {age:.2f} s old by its {basis}, more than mouth_max_age "
                f"{max_age:g} s (is the mouth tracker running?)")
    if -age > max_age:
        return (f"mouth (latest /mouth_state): header.stamp {-age:.2f} s in the future, more than "
                f"mouth_max_age {max_age:g} s (clocks out of step?)")
    return None
