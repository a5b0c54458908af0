"""Benchmark: one 16x16 comfort evaluation (Eq. 12-13) with the Panda, fork and a carrot, plus FK/IK.

Run:  python -m bite_transfer_planner.bench.comfort [--png out.png]

The carrot is a cylinder (radius 9 mm, length 6 cm) along fork +z, centred 2 cm beyond the
tines; the goal puts the food centre 1 cm inside the mouth with the fork pointing into it
(fork +z = -z_mouth = base +x, tines horizontal).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import trimesh
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.geometry.robot import PandaFork
from bite_transfer_core.transforms import axis_angle_to_matrix

from bite_transfer_planner.costs.comfort import ComfortEvaluator
from bite_transfer_planner.params import PlannerParams


def carrot_mesh() -> trimesh.Trimesh:
    """Carrot-like cylinder in its food frame (long axis z), radius 0.009 m, length 0.06 m."""
    return trimesh.creation.cylinder(radius=0.009, height=0.06, sections=24)


def carrot_on_fork() -> np.ndarray:
    """p_f (4, 4): food frame in fork_tip, long axis along fork +z, centre 2 cm beyond the tips."""
    t = np.eye(4)
    t[2, 3] = 0.02
    return t


def goal_food_pose(tilt_deg: float = 0.0, depth: float = 0.01) -> np.ndarray:
    """T_mouth_food (4, 4): food axis = -z_mouth tilted upward by tilt_deg, centre at z = -depth."""
    # food z = -z_mouth; food x = x_mouth; food y = z cross x
    r = np.column_stack([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    r = axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), np.radians(tilt_deg)) @ r
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = (0.0, 0.0, -depth)
    return t


def _stats(ts) -> str:
    a = np.asarray(ts) * 1e3
    return f"median {np.median(a):.3f} ms, p95 {np.percentile(a, 95):.3f} ms (n={a.size})"


def _time_each(fn, args) -> list[float]:
    """Wall time [s] of fn(a) for each a in args."""
    out = []
    for a in args:
        t0 = time.perf_counter()
        fn(a)
        out.append(time.perf_counter() - t0)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="comfort evaluations to time")
    ap.add_argument("--png", default="", help="also write the Fig. 4-style heat map with the hits")
    args = ap.parse_args(argv)

    params = PlannerParams()
    food = carrot_mesh()
    p_f = carrot_on_fork()
    t_mf = goal_food_pose()
    with PandaFork() as robot:
        t_bf = DEFAULT_T_BASE_MOUTH @ t_mf @ np.linalg.inv(p_f)
        ik = robot.ik(t_bf)
        if not ik.success:
            raise SystemExit(f"goal not reachable: {ik}")
        q = ik.q
        ev = ComfortEvaluator(robot, food.vertices, food.faces, DEFAULT_T_BASE_MOUTH, params)
        print(f"ray grid {params.ray_grid_n}x{params.ray_grid_m}, {len(ev.body_names)} concave bodies, "
              f"{sum(len(m.faces) for m in robot.link_meshes().values())} link triangles")
        print(f"goal q = {np.round(q, 3).tolist()}  J_C = {ev.cost(t_mf, q):.4f}")
        pts, ids = ev.hits(t_mf, q)
        names = sorted({ev.body_names[i] for i in ids})
        print(f"hits: {len(pts)} of {params.ray_grid_n * params.ray_grid_m + params.ray_centre_n ** 2} rays on {names}")

        # comfort, the robot moving every call (two alternating configurations: no caching)
        q2 = q + 0.01
        ts = []
        for k in range(args.n):
            qk = q if k % 2 == 0 else q2
            t0 = time.perf_counter()
            ev.cost(t_mf, qk)
            ts.append(time.perf_counter() - t0)
        print("comfort (robot moves each call):  " + _stats(ts))
        ts = []
        for _ in range(args.n):
            t0 = time.perf_counter()
            ev.cost(t_mf, q)
            ts.append(time.perf_counter() - t0)
        print("comfort (same q, food moves only): " + _stats(ts))

        rng = np.random.default_rng(0)
        qs = [q + rng.normal(0, 0.05, 7) for _ in range(500)]
        print("fk:       " + _stats(_time_each(robot.fk, qs)))
        print("fk_links: " + _stats(_time_each(robot.fk_links_array, qs)))
        targets = [robot.fk(qk) for qk in qs[:200]]
        ts, ok = [], 0
        for tk in targets:
            t0 = time.perf_counter()
            ok += robot.ik(tk, q_seed=q).success
            ts.append(time.perf_counter() - t0)
        print(f"ik (reachable, seeded near): {_stats(ts)}, success {ok}/{len(targets)}")
        ts, ok = [], 0
        for tk in targets[:40]:
            t0 = time.perf_counter()
            ok += robot.ik(tk).success
            ts.append(time.perf_counter() - t0)
        print(f"ik (reachable, seed = home): {_stats(ts)}, success {ok}/40")
        far = np.eye(4)  # fork +x at 1.1 m: inside the quick reach bound, but out of reach
        far[:3, :3] = np.column_stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
        far[:3, 3] = (1.1, 0.0, 0.333)
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            r = robot.ik(far)
            ts.append(time.perf_counter() - t0)
        print(f"ik (unreachable, all restarts): {_stats(ts)}, success {r.success}")
        if args.png:
            import matplotlib

            matplotlib.use("Agg")  # a file, no display
            from bite_transfer_planner.viz.comfort_png import heatmap_png

            heatmap_png(args.png, params, hits=pts, title="carrot at the mouth: comfort ray hits")
            print(f"wrote {args.png}")
        ev.remove()


if __name__ == "__main__":
    main()
