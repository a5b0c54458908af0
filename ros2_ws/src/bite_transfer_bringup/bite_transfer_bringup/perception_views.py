"""A picture of what the perception pipelines see, on the fake hardware's renders (no ROS):

    python -m bite_transfer_bringup.perception_views --out docs/results/perception_views.png [--food celery]

Left: one of the four views of food_perception (the fork turned about its tines, reached by IK),
the food's mask in green and the fitted model's vertices projected in magenta.  Middle: the fused
cloud of the four views in fork_tip (x-z, the tines along +z) with the fitted model's outline.
Right: the mouth tracker on the face: the FaceMesh landmarks, and the mouth frame it estimates
(x red, y green, z blue, 3 cm) next to the true one (thin, white).  Prints the figures it draws.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="PNG path")
    ap.add_argument("--food", default="celery", help="food type (default celery)")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from bite_transfer_control.sim.camera import DEFAULT_CAMERA as cam
    from bite_transfer_control.sim.scene_render import SceneRenderer, default_snapshot, default_t_fork_food
    from bite_transfer_control.sim.state import FoodSnapshot
    from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH, HOME_Q
    from bite_transfer_core.geometry.foods import make_food
    from bite_transfer_perception.food_perception import FoodPerception, PerceptionConfig, view_poses
    from bite_transfer_perception.food_segmentation import DEFAULT_FOOD_COLOURS, segment_food_hsv
    from bite_transfer_perception.mouth_tracking import MouthTracker, TrackerConfig

    food = make_food(args.food)
    t_fork_food = default_t_fork_food(food.extents)
    perception = FoodPerception(PerceptionConfig(T_base_camera=cam.T_base_camera, colours=DEFAULT_FOOD_COLOURS))
    frames = []
    with SceneRenderer(cam) as r:
        q = np.array(HOME_Q)
        for target in view_poses(r.robot.fk(q), 4, math.radians(120.0)):
            q = r.robot.ik(target, q_seed=q).q
            t_bf = r.robot.fk(q)
            snap = replace(default_snapshot(None, q=q, robot=r.robot),
                           food=FoodSnapshot(args.food, food.vertices, food.faces, 1), T_base_food=t_bf @ t_fork_food)
            rgb, depth = r.render(snap)
            perception.add_view(rgb, depth, cam.K, t_bf)
            frames.append((rgb, depth, t_bf))
    out = perception.result()
    if out.fit is None:
        print(f"no fit: {out.message}", file=sys.stderr)
        return 1
    fit = out.fit
    tracker = MouthTracker(TrackerConfig(T_base_camera=cam.T_base_camera), )
    rgb0, depth0, t_bf0 = frames[1]
    report = tracker.process(0.0, rgb0, depth0, cam.K, 0.0)
    faces = tracker.landmarker.detect(rgb0)
    tracker.close()

    fig, axes = plt.subplots(1, 3, figsize=(17, 5.6))
    # (1) the view: mask and fitted model
    seg = segment_food_hsv(rgb0, depth0, perception.window(cam.K, t_bf0), DEFAULT_FOOD_COLOURS)
    shown = rgb0.copy()
    shown[seg.mask] = (0.4 * shown[seg.mask] + 0.6 * np.array([0, 255, 0])).astype(np.uint8)
    model_base = (t_bf0 @ fit.T_fork_food)[:3, :3] @ fit.model.vertices.T + (t_bf0 @ fit.T_fork_food)[:3, 3:4]
    uv = cam.project(model_base.T)
    axes[0].imshow(shown)
    axes[0].plot(uv[:, 0], uv[:, 1], ".", color="magenta", ms=2)
    u0, v0 = perception.window(cam.K, t_bf0).tip_px
    axes[0].set_xlim(u0 - 90, u0 + 90)
    axes[0].set_ylim(v0 + 70, v0 - 70)
    axes[0].set_title(f"view 2 of 4: {seg.pixels} food pixels ({seg.food_type}); fitted {fit.food_type} (magenta)")
    # (2) the fused cloud in fork_tip and the model
    pts = np.concatenate([v.points for v in perception.views])
    model = fit.T_fork_food[:3, :3] @ fit.model.vertices.T + fit.T_fork_food[:3, 3:4]
    axes[1].plot(pts[:, 0] * 1e3, pts[:, 2] * 1e3, ".", ms=1, color="tab:blue", label=f"{len(pts)} points, 4 views")
    axes[1].plot(model[0] * 1e3, model[2] * 1e3, ".", ms=3, color="magenta", label="fitted model's vertices")
    axes[1].set_aspect("equal")
    axes[1].set_xlabel("fork_tip x [mm]")
    axes[1].set_ylabel("fork_tip z [mm] (tines)")
    ext = ", ".join(f"{e * 1e3:.1f}" for e in fit.extents)
    axes[1].set_title(f"fused cloud; {fit.food_type} extents ({ext}) mm, RMS {fit.rms * 1e3:.2f} mm")
    axes[1].legend(fontsize=8, loc="lower left")
    # (3) the face: landmarks and the mouth frame
    axes[2].imshow(rgb0)
    for f in faces:
        axes[2].plot(f.points[:, 0], f.points[:, 1], ".", ms=1.5, color="cyan")

    def draw(t_base_mouth, width, style):
        o = cam.project(t_base_mouth[:3, 3])
        for k, colour in enumerate(("red", "lime", "blue")):
            tip = cam.project(t_base_mouth[:3, 3] + 0.03 * t_base_mouth[:3, k])
            axes[2].plot([o[0], tip[0]], [o[1], tip[1]], style, color=colour if width > 1 else "white", lw=width)

    draw(DEFAULT_T_BASE_MOUTH, 1.0, "-")
    err = math.nan
    if report.detected:
        draw(report.T_base_mouth, 2.5, "-")
        err = float(np.linalg.norm(report.T_base_mouth[:3, 3] - DEFAULT_T_BASE_MOUTH[:3, 3]) * 1e3)
    m = cam.project(DEFAULT_T_BASE_MOUTH[:3, 3])
    axes[2].set_xlim(m[0] - 110, m[0] + 110)
    axes[2].set_ylim(m[1] + 90, m[1] - 150)
    axes[2].set_title(f"mouth_tracker: {len(faces)} face, mouth {err:.1f} mm from the truth")
    for ax in axes:
        ax.tick_params(labelsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    plt.close(fig)
    print(f"{args.food}: {out.message}; mouth {err:.1f} mm from the truth; written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
