"""Benchmark: Algorithm 1 (projection sampling of N = 150 goals), Eq. 9 (efficiency), k-medoids.

Run:  python -m bite_transfer_planner.bench.sampling [--repeats 50]
Prints median / p95 wall times.  Targets: sampling <= 100 ms median, one efficiency
evaluation <= 0.3 ms, k-medoids of 150 into 15 <= 5 ms.

"sampling, preset ..." is what the planner runs: the four carrot presets of scene.py, the
projection check of the food with the fork and the Panda hand (C0 + C1) and C2, through the
scene's cascade (scene.goal_batch_check).  The lines after it time the parts on their own.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bite_transfer_core.geometry.foods import make_food
from bite_transfer_core.geometry.mouth import MouthModel

from bite_transfer_planner.constraints import exact_check_batch, projection_check
from bite_transfer_planner.costs.efficiency import efficiency_cost
from bite_transfer_planner.goals.clustering import cluster_goals
from bite_transfer_planner.goals.sampling import GoalDistribution, sample_feasible_goals
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.scene import PRESETS, Scene


def _stats(samples: list[float]) -> str:
    a = np.asarray(samples) * 1e3
    return f"median {np.median(a):8.3f} ms   p95 {np.percentile(a, 95):8.3f} ms   (n={len(a)})"


def _time(fn, repeats: int, inner: int = 1) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        out.append((time.perf_counter() - t0) / inner)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    args = ap.parse_args(argv)
    params = PlannerParams()
    mouth = MouthModel.from_params(params)
    carrot = make_food("carrot")
    vertical = np.eye(4)
    vertical[2, 3] = 0.02  # long axis along fork +z, centroid 2 cm beyond the tines
    horizontal = np.eye(4)
    horizontal[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # long axis along fork x
    horizontal[2, 3] = -0.01
    print(f"carrot: {len(carrot.vertices)} vertices, {len(carrot.faces)} faces, {len(carrot.edges)} edges;"
          f" batch {params.batch_size}, N = {params.n_samples}")
    for preset in PRESETS:
        scene = Scene.build("carrot", preset, params=params)
        info = []

        def run_scene(scene=scene, info=info):
            res = sample_feasible_goals(scene.mouth, scene.food, scene.T_fork_food, params,
                                        np.random.default_rng(len(info)), check=scene.goal_batch_check)
            assert res.reason == "ok" and res.n_goals == params.n_samples
            info.append(res.n_candidates)

        run_scene()
        ts = _time(run_scene, args.repeats)
        print(f"sampling 150 goals, preset {preset:10s} (food + fork + hand, C0-C2): {_stats(ts)}; "
              f"mean {np.mean(info):.0f} candidates")
    print("parts, with the food alone (no fork/hand, no C2):")
    for name, t_ff in (("vertical", vertical), ("horizontal", horizontal)):
        rng = np.random.default_rng(0)
        info = []

        def run(t_ff=t_ff, rng=rng, info=info):
            res = sample_feasible_goals(mouth, carrot, t_ff, params, rng)
            assert res.reason == "ok" and res.n_goals == params.n_samples
            info.append((res.n_candidates, res.accepted_fraction))

        run()  # warm-up
        ts = _time(run, args.repeats)
        cand = np.mean([c for c, _ in info])
        acc = np.mean([a for _, a in info])
        print(f"sampling 150 goals, {name:10s}: {_stats(ts)}; mean {cand:.0f} candidates, "
              f"acceptance {acc:.2f}")
    goals = sample_feasible_goals(mouth, carrot, vertical, params, np.random.default_rng(1)).goals
    one = goals[0]
    efficiency_cost(carrot, one)
    t_one = _time(lambda: efficiency_cost(carrot, one), args.repeats, 100)
    print(f"efficiency, single pose        : {_stats(t_one)}")
    t_batch = _time(lambda: efficiency_cost(carrot, goals), args.repeats, 10)
    print(f"efficiency, batch of 150 poses : {_stats(t_batch)}")
    dist = GoalDistribution.from_params(params, carrot.extents)
    cand = dist.sample(params.batch_size, np.random.default_rng(2), vertical)
    t_proj = _time(lambda: projection_check(mouth, carrot.vertices, carrot.edges, cand), args.repeats)
    print(f"projection check, 512 poses    : {_stats(t_proj)}")
    t_km = _time(lambda: cluster_goals(goals, params.n_clusters, params.rotation_weight), args.repeats)
    print(f"k-medoids, 150 goals into 15   : {_stats(t_km)}")
    exact_check_batch(mouth, carrot.vertices, carrot.faces, cand)
    print(f"exact fcl check, 512 poses     : "
          f"{_stats(_time(lambda: exact_check_batch(mouth, carrot.vertices, carrot.faces, cand), 10))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
