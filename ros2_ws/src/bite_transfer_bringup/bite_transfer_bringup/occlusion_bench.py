"""How well the mouth is tracked while the arm brings the food: the fake camera rendered along planned
bites, FaceMesh and ``mouth_estimation`` on every frame, against the true mouth (no ROS graph).

    python -m bite_transfer_bringup.occlusion_bench [--seeds 12] [--method ce] [--param NAME=VALUE ...]

For each seed: the carrot (vertical preset) planned from the home pose (``BitePlanner``, the planner's
defaults with ``--param`` overrides), the fork's path densified to 1 cm and resolved into joints from
the start as the fake arm's damped least squares does (local IK from the previous joints), five frames
at the goal (the bite), and the path back; the feeding graph's camera (320x240, the default pose)
renders each configuration and FaceMesh runs in tracking mode.  Per frame the estimate is "good"
(within 10 mm of the true mouth), "bad" (beyond 15 mm: a wrong mouth reported) or missing (no face, or
the estimate refused, e.g. "mouth hidden").  Printed per seed and in total: good and bad frames, the
longest run of frames without a good estimate (what the tracker's occlusion bridge must span), the
estimate's median error, the plan's joint travel.  The figures a person compares: the share of good
frames, the bad frames (want 0) and the long runs.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def run(seeds: int, method: str, params_items: list[str]) -> dict:
    from bite_transfer_control.sim.camera import DEFAULT_CAMERA
    from bite_transfer_control.sim.scene_render import SceneRenderer, default_snapshot
    from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
    from bite_transfer_core.transforms import interpolate_poses
    from bite_transfer_perception.face_landmarks import FaceLandmarker
    from bite_transfer_perception.mouth_estimation import estimate_mouth, to_base
    from bite_transfer_planner.cli.evaluate import parse_params
    from bite_transfer_planner.pipeline import BitePlanner
    from bite_transfer_planner.scene import Scene

    cam = DEFAULT_CAMERA.scaled(320, 240)
    params = parse_params(params_items)
    total = {"frames": 0, "good": 0, "bad": 0, "missing": 0, "errors_mm": [], "longest": [], "travel": []}
    with SceneRenderer(cam) as renderer, BitePlanner() as planner:
        for seed in range(seeds):
            res = planner.plan(Scene.build("carrot", "vertical", params=params), method, seed=seed)
            if res.plan is None:
                print(f"seed {seed}: no plan ({res.status.name}: {res.message})", flush=True)
                continue
            poses, q = res.plan.fork_poses, [res.plan.joints[0]]
            for a, b in zip(poses[:-1], poses[1:]):
                n = max(1, int(np.ceil(np.linalg.norm(b[:3, 3] - a[:3, 3]) / 0.01)))
                for t in interpolate_poses(a, b, np.arange(1, n + 1) / n):
                    q.append(planner.robot.ik(t, q[-1], max_iters=6, n_restarts=-1, n_null=0).q)
            q = q + [q[-1]] * 5 + q[::-1]
            travel = float(np.abs(np.diff(np.array(q), axis=0)).sum())
            good = bad = missing = run_len = longest = 0
            with FaceLandmarker(max_faces=3, static_image_mode=False) as landmarker:
                for qk in q:
                    rgb, depth = renderer.render(default_snapshot("carrot", q=qk, robot=renderer.robot))
                    faces = landmarker.detect(rgb)
                    est = estimate_mouth(faces[0], depth, cam.K, mouth_width=0.05, mouth_height=0.04) \
                        if faces else None
                    if est is None or not est.ok:
                        missing += 1
                        err = None
                    else:
                        err = float(np.linalg.norm(to_base(est, cam.T_base_camera)[:3, 3]
                                                   - DEFAULT_T_BASE_MOUTH[:3, 3]))
                        total["errors_mm"].append(1e3 * err)
                        good += err < 0.01
                        bad += err > 0.015
                    run_len = 0 if (err is not None and err < 0.01) else run_len + 1
                    longest = max(longest, run_len)
            for k, v in (("frames", len(q)), ("good", good), ("bad", bad), ("missing", missing)):
                total[k] += v
            total["longest"].append(longest)
            total["travel"].append(travel)
            print(f"seed {seed}: {len(q)} frames, good {good}, bad {bad}, missing {missing}, longest run without a "
                  f"good estimate {longest}; joint travel {travel:.1f} rad", flush=True)
    return total


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=12, help="plans (seeds 0..N-1)")
    ap.add_argument("--method", default="ce", help="planner method")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="a planner parameter")
    args = ap.parse_args(argv)
    if not 1 <= args.seeds <= 500:
        print("occlusion_bench: --seeds must be in [1, 500]", file=sys.stderr)
        return 2
    try:
        t = run(args.seeds, args.method, args.param)
    except ValueError as exc:
        print(f"occlusion_bench: invalid input: {exc}", file=sys.stderr)
        return 2
    if not t["frames"]:
        return 1
    err = np.array(t["errors_mm"]) if t["errors_mm"] else np.array([np.nan])
    print(f"total: {t['frames']} frames, good {t['good'] / t['frames']:.1%}, bad {t['bad']}, missing "
          f"{t['missing']}; error median {np.median(err):.1f} mm (p90 {np.percentile(err, 90):.1f}); longest runs "
          f"{t['longest']} (median {np.median(t['longest']):.0f}); joint travel median "
          f"{np.median(t['travel']):.1f} rad")
    return 0


if __name__ == "__main__":
    sys.exit(main())
