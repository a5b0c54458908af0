"""The fixed-pose baseline against comfort+efficiency on the user study's carrot presets,
both scored with the ce cost model at Table II weights (fixed_vs_ce.json).
"""

from __future__ import annotations

import numpy as np

from bite_transfer_planner.evaluation.trials import TABLE_II


def fixed_vs_ce(presets=("vertical", "yaw"), seeds=(0, 1, 2), food_type: str = "carrot", planner=None,
                params=None, timeout: float | None = None) -> dict:
    """{method: {preset: mean total cost}} for methods "ce" and "fixed", both evaluated with the
    comfort+efficiency cost model at Table II weights (pipeline.evaluate_plan); NaN where no seed
    succeeded.  Runs in this process (one BitePlanner, created here unless given)."""
    from bite_transfer_planner.costs.comfort import ComfortCache
    from bite_transfer_planner.costs.model import CostModel, Weights
    from bite_transfer_planner.pipeline import BitePlanner, Status, evaluate_plan
    from bite_transfer_planner.scene import Scene

    own = planner is None
    planner = planner or BitePlanner()
    out: dict[str, dict[str, float]] = {"ce": {}, "fixed": {}}
    try:
        for preset in presets:
            costs: dict[str, list[float]] = {"ce": [], "fixed": []}
            for seed in seeds:
                scene = Scene.build(food_type, preset, params=params)
                try:
                    scene.use_robot(planner.robot)
                    model = CostModel.for_method("ce", scene.params, Weights(*TABLE_II))
                    for method in ("ce", "fixed"):
                        res = planner.plan(scene, method, weights=Weights(*TABLE_II), seed=int(seed),
                                           timeout=timeout)
                        if res.status != Status.SUCCESS or res.plan is None:
                            continue
                        cache = ComfortCache(scene)
                        try:
                            costs[method].append(float(evaluate_plan(res.plan, model, cache)))
                        finally:
                            cache.close()
                finally:
                    scene.close()
            for method, vals in costs.items():
                out[method][preset] = float(np.mean(vals)) if vals else float("nan")
    finally:
        if own:
            planner.close()
    return out

