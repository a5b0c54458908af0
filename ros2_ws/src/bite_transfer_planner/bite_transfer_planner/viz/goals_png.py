"""PNG renders of planner results (matplotlib; files only: the program picks the backend, the
CLI Agg, so no display is needed).

``render_goals``: the ``bite-transfer sample`` picture. Front view of the face plane (as the
robot sees the person) with the Eq. 12 comfort field at a reference depth, the mouth
ellipse and the food silhouettes at the medoid goals; side view (mouth z vs y: the face
plane, the tube) with the same silhouettes; and the medoids' comfort vs efficiency costs.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from bite_transfer_core.transforms import transform_points
from matplotlib.collections import PolyCollection
from matplotlib.patches import Ellipse, Rectangle

from bite_transfer_planner.costs.comfort import spatial_cost


def _silhouette(ax, vertices, faces, T, dims, color, alpha=0.35):
    """Draw the mesh (V, 3)/(F, 3) at T (4, 4) projected on the plane of mouth axes ``dims``."""
    pts = transform_points(T, vertices)[:, dims]
    ax.add_collection(PolyCollection(pts[faces], facecolors=color, edgecolors="none", alpha=alpha))


def render_goals(path: str, scene, goalset, title: str = "", z_ref: float = 0.05) -> None:
    """Write the goal-sampling picture for ``goalset`` (goals.GoalSet) of ``scene`` to ``path``."""
    params = scene.params
    mouth = scene.mouth
    food = scene.food
    medoids = goalset.medoids
    checks = goalset.checks
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2), layout="constrained")

    # Front view: comfort field at z_ref, mouth ellipse, food silhouettes at the medoids.
    ax = axes[0]
    half = 0.06
    u = np.linspace(-half, half, 181)
    gx, gy = np.meshgrid(u, u)
    field = spatial_cost(np.stack([gx, gy, np.full_like(gx, z_ref)], axis=-1), params)
    im = ax.imshow(field, extent=(-half, half, -half, half), origin="lower", cmap="RdYlGn_r",
                   vmin=0, vmax=1, alpha=0.8)
    fig.colorbar(im, ax=ax, shrink=0.8, label=f"comfort J_C^s at z = {z_ref * 100:.0f} cm (Eq. 12)")
    ax.add_patch(Ellipse((0, 0), mouth.width, mouth.height, fill=False, ec="k", lw=2))
    cmap = plt.get_cmap("tab20")
    for k, (t, c) in enumerate(zip(medoids, checks)):
        _silhouette(ax, food.vertices, food.faces, t, [0, 1], cmap(k % 20) if c.ok else "0.5", 0.25)
    if len(goalset.sampling.goals):
        g = goalset.sampling.goals[:, :3, 3]
        ax.plot(g[:, 0], g[:, 1], ".", ms=2, color="k", alpha=0.4, label="accepted goals (centre)")
    ax.plot(medoids[:, 0, 3], medoids[:, 1, 3], "x", color="b", ms=7, label="medoids (centre)")
    ax.set(xlim=(-half, half), ylim=(-half, half), aspect="equal", xlabel="mouth x [m]",
           ylabel="mouth y [m] (up)", title="front view: face plane")
    ax.legend(loc="lower right", fontsize=7)

    # Side view: mouth z (out of the mouth) vs y (up); the face plane and the tube.
    ax = axes[1]
    ax.axvline(0.0, color="k", lw=2)
    ax.add_patch(Rectangle((-mouth.depth, -mouth.height / 2), mouth.depth, mouth.height,
                           fc="mistyrose", ec="k", lw=1, label="mouth tube"))
    for k, (t, c) in enumerate(zip(medoids, checks)):
        _silhouette(ax, food.vertices, food.faces, t, [2, 1], cmap(k % 20) if c.ok else "0.5", 0.25)
    ax.set(xlim=(-0.09, 0.09), ylim=(-0.06, 0.06), aspect="equal", xlabel="mouth z [m] (toward the robot)",
           ylabel="mouth y [m] (up)", title="side view")
    ax.legend(loc="lower right", fontsize=7)

    # Costs of the checked medoids.
    ax = axes[2]
    goals = goalset.goals
    if goals:
        cc = [g.comfort for g in goals]
        ee = [g.efficiency for g in goals]
        ax.scatter(ee, cc, c=[cmap(int(np.flatnonzero(goalset.clustering.medoid_indices == g.sample_index)[0])
                                   % 20) for g in goals], s=40, edgecolors="k")
    ax.set(xlabel="efficiency cost J_E (Eq. 9)", ylabel="comfort cost J_C (Eq. 13)",
           title=f"{len(goals)} checked medoid goals", xlim=(0, 1.05))
    ax.grid(alpha=0.3)
    fig.suptitle(title or f"{food.food_type}: {goalset.sampling.n_goals} goals from "
                 f"{goalset.sampling.n_candidates} candidates")
    fig.savefig(path, dpi=110)
    plt.close(fig)
