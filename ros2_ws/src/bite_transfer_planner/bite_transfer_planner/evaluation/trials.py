"""The random trials of the simulation evaluation and the planner regimes compared on them
(Appendix D "Simulation Experiments"; the overview is in evaluation/__init__.py).

Trials (:func:`make_trials`, a seeded numpy Generator): food type uniform over ``FOOD_TYPES``;
per-axis scale uniform in ``SCALE_RANGE``; a preset pose on the fork composed with an extra
rotation about the tine tips, then moved along the tines so the tips are inside the food
(:func:`skewer`).  Regimes (:data:`REGIMES`): a method and its weights (beta_E, beta_C,
gamma_C) of Eqs. 11-15.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.geometry.foods import FOOD_TYPES

from bite_transfer_planner.skewering import SKEWER_MARGIN, extra_rotation, line_mesh_hits, skewer  # noqa: F401

SCALE_RANGE = (0.7, 1.3)  # per-axis scale of the food, uniform
MAX_EXTRA_DEG = 20.0      # [deg] extra rotation on the fork: yaw +-20 about the tines, tilts +-10
TABLE_II = (1.0, 10.0, 10.0)  # (beta_E, beta_C, gamma_C), Table II


@dataclass(frozen=True)
class Regime:
    """A planner configuration: ``method`` and weights (beta_E, beta_C, gamma_C) or None."""

    name: str
    method: str
    weights: tuple | None
    label: str

    def to_dict(self) -> dict:
        return {"name": self.name, "method": self.method, "label": self.label,
                "weights": None if self.weights is None else dict(zip(("beta_e", "beta_c", "gamma_c"),
                                                                       self.weights))}


REGIMES = {
    "ce": Regime("ce", "ce", TABLE_II, "comfort+efficiency (Table II)"),
    "high-comfort": Regime("high-comfort", "ce", (0.1, 50.0, 50.0), "high comfort"),
    "high-efficiency": Regime("high-efficiency", "ce", (10.0, 1.0, 1.0), "high efficiency"),
    "distance": Regime("distance", "distance", None, "distance only"),
    "fixed": Regime("fixed", "fixed", None, "fixed pose"),
}
DEFAULT_REGIMES = ("ce", "high-comfort", "high-efficiency", "distance")


@dataclass(frozen=True)
class Trial:
    """One random scene: food type, per-axis scale, preset, extra rotation about the tine tips
    as Euler angles (yaw about fork z, tilts about fork x and y) [deg], planner seed."""

    index: int
    food_type: str
    scale: tuple
    preset: str
    extra_deg: tuple  # (about fork x, about fork y, about fork z) [deg]
    seed: int

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def make_trials(n: int, seed: int = 0, scale_range=SCALE_RANGE, max_extra_deg: float = MAX_EXTRA_DEG) -> list[Trial]:
    """``n`` random trials, reproducible from ``seed`` (the first k trials do not depend on n)."""
    from bite_transfer_planner.scene import PRESETS

    if n < 0:
        raise ValueError(f"trials: must be non-negative, got {n}")
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(n):
        food = FOOD_TYPES[int(rng.integers(len(FOOD_TYPES)))]
        scale = tuple(float(s) for s in rng.uniform(*scale_range, size=3))
        preset = PRESETS[int(rng.integers(len(PRESETS)))]
        tilt = rng.uniform(-0.5, 0.5, size=2) * max_extra_deg
        yaw = rng.uniform(-1.0, 1.0) * max_extra_deg
        extra = (float(tilt[0]), float(tilt[1]), float(yaw))
        trials.append(Trial(i, food, scale, preset, extra, int(rng.integers(2**31 - 1))))
    return trials


def build_trial_scene(trial: Trial, params=None):
    """The trial's Scene: the preset pose on the fork rotated about the tine tips (the fork_tip
    origin) by the trial's extra rotation, then moved along the tines (:func:`skewer`) so the
    tips are inside the food."""
    from bite_transfer_planner.scene import Scene

    base = Scene.build(trial.food_type, trial.preset, scale=tuple(trial.scale), params=params)
    t = np.eye(4)
    t[:3, :3] = extra_rotation(trial.extra_deg)
    return dataclasses.replace(base, T_fork_food=skewer(base.food, t @ base.T_fork_food))
