"""The comfort field of Eq. 12 as a picture (the paper's Fig. 4 style)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

from bite_transfer_planner.costs.comfort import spatial_cost_xyz
from bite_transfer_planner.params import PlannerParams


def heatmap_png(path, params: PlannerParams, hits: np.ndarray | None = None, title: str = "",
                z_ref: float = 0.10) -> None:
    """Write a PNG of Eq. 12 in the style of the paper's Fig. 4 (red high, green low).

    Left: the face-plane cross section at z = z_ref [m] over the ray grid's square, with the
    mouth ellipse (mouth_width x mouth_height) and the ray hits projected onto the face plane.
    Right: the vertical section x = 0 (z along the mouth axis, y up) showing the cone skewed
    downward, with the hits' (z, y).  ``hits``: (H, 3) points in the mouth frame or None.
    """
    e = params.ray_grid_extent
    u = np.linspace(-e / 2, e / 2, 241)
    gx, gy = np.meshgrid(u, u)
    front = spatial_cost_xyz(gx, gy, np.full_like(gx, z_ref), params)
    zs = np.linspace(0.0, params.ray_z_max, 241)
    sz, sy = np.meshgrid(zs, u)
    side = spatial_cost_xyz(np.zeros_like(sz), sy, sz, params)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), gridspec_kw={"width_ratios": [1, 1.9]},
                             layout="constrained")
    kw = dict(cmap="RdYlGn_r", vmin=0.0, vmax=1.0, origin="lower", aspect="equal")
    im = axes[0].imshow(front, extent=(-e / 2, e / 2, -e / 2, e / 2), **kw)
    axes[0].add_patch(Ellipse((0, 0), params.mouth_width, params.mouth_height, fill=False,
                              ec="k", lw=1.5, label="mouth"))
    axes[0].set_xlabel("x_mouth [m]")
    axes[0].set_ylabel("y_mouth (up) [m]")
    axes[0].set_title(f"face-plane section at z = {z_ref:.2f} m")
    axes[1].imshow(side, extent=(0.0, params.ray_z_max, -e / 2, e / 2), **kw)
    axes[1].plot([0, 0], [-params.mouth_height / 2, params.mouth_height / 2], "k", lw=3)
    axes[1].set_xlabel("z_mouth (out of the mouth) [m]")
    axes[1].set_ylabel("y_mouth (up) [m]")
    axes[1].set_title("vertical section x = 0")
    if hits is not None and len(hits):
        h = np.asarray(hits, float).reshape(-1, 3)
        axes[0].scatter(h[:, 0], h[:, 1], s=10, c="k", marker="x", lw=0.8, label="ray hits")
        axes[1].scatter(h[:, 2], h[:, 1], s=10, c="k", marker="x", lw=0.8)  # all x projected
        axes[0].legend(loc="upper right", fontsize=8)
    fig.colorbar(im, ax=axes, shrink=0.85, label="J_C^s (Eq. 12)")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
