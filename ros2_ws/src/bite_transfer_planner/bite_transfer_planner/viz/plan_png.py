"""Scene renders of a planned bite transfer (matplotlib; files only: the program picks the
backend, the CLI Agg, so no display is needed).

``render_plan``: one PNG with three panels of a plan in the robot base frame [m]
(ARCHITECTURE.md "Frames and units"; the person faces the robot along base +x):

* side view: the base x-z plane seen from base -y (robot on the left, person on the right);
* front view: the base y-z plane seen from the robot (looking along base +x; the base y axis
  is drawn reversed so the picture is what the robot sees);
* close-up of the side view around the mouth over the comfort field J_C^s (Eq. 12) in the
  vertical section through the mouth centre (the paper's Fig. 4 colours: red high, green low).

Each panel draws the robot links at the final joint angles (shaded triangles in painter's
order, back faces culled) and, as dashed outlines, at the start; the fork and the food at the
start (transparent) and final (solid) poses; a simple person (head with a flat face on the
face plane, neck, torso), the mouth tube and the mouth ellipse; the food origin path and the
fork_tip path over the waypoints (markers coloured by progress) and the alternatives' food
paths (faded).  A text box gives the method and the costs.

``render_bites``: the same panels, one row per bite (multi-bite plans).

The person is decoration: only the mouth (face plane and tube) is part of the planning model.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import trimesh
from bite_transfer_core.transforms import transform_points
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgb
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from scipy.spatial import ConvexHull, QhullError

from bite_transfer_planner.costs.comfort import spatial_cost

# view name -> (horizontal axis, vertical axis, direction toward the viewer), base frame
VIEWS = {
    "side": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0])),
    "front": (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([-1.0, 0.0, 0.0])),
}

COLORS = {
    "link": "#e4e7ec", "joint": "#9aa1ab", "hand": "#c5cad1", "finger": "#5b6069",
    "fork": "#7d8591", "food": "#f28c28", "head": "#f1c9a5", "neck": "#e8b98f",
    "torso": "#b4c4dc", "mouth": "#8b1a1a",
}
PROGRESS_CMAP = "viridis"
FIELD_CMAP = "RdYlGn_r"


# --------------------------------------------------------------------------- geometry
def _person_meshes() -> list[tuple[np.ndarray, np.ndarray, str]]:
    """(vertices, faces, colour key) of a simple person in the MOUTH frame: a head ellipsoid
    whose front is flattened onto the face plane z = 0, a neck and a torso (decoration)."""
    head = trimesh.creation.icosphere(subdivisions=2)
    v = np.asarray(head.vertices) * (0.075, 0.115, 0.12) + (0.0, 0.04, -0.11)
    v[:, 2] = np.minimum(v[:, 2], 0.0)  # the face is the plane z = 0 (the planner's model)
    neck = trimesh.creation.cylinder(radius=0.045, height=0.12, sections=16)
    nv = np.asarray(neck.vertices) @ np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]) \
        + (0.0, -0.12, -0.11)  # cylinder axis (z) -> mouth y
    torso = trimesh.creation.box(extents=(0.38, 0.30, 0.22))
    tv = np.asarray(torso.vertices) + (0.0, -0.32, -0.13)
    return [(v, np.asarray(head.faces), "head"), (nv, np.asarray(neck.faces), "neck"),
            (tv, np.asarray(torso.faces), "torso")]


def _link_color(name: str) -> str:
    if name in ("panda_leftfinger", "panda_rightfinger"):
        return COLORS["finger"]
    if name == "panda_hand":
        return COLORS["hand"]
    return COLORS["joint"] if name in ("panda_link0", "panda_link7") else COLORS["link"]


def _robot_bodies(scene, q, meshes) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """(base-frame vertices, faces, colour) of every link at joint angles q (7,)."""
    poses = scene.robot.fk_links(np.asarray(q, float))
    return [(transform_points(poses[n], v), f, _link_color(n)) for n, (v, f) in meshes.items()]


def _ellipse_points(mouth, n: int = 64) -> np.ndarray:
    """(n + 1, 3) closed mouth ellipse on the face plane, mouth frame."""
    a = np.linspace(0.0, 2 * np.pi, n + 1)
    return np.column_stack([mouth.width / 2 * np.cos(a), mouth.height / 2 * np.sin(a), np.zeros_like(a)])


def _convex_outline(pts2: np.ndarray) -> np.ndarray:
    """Closed convex hull polygon (H + 1, 2) of 2D points (V, 2)."""
    try:
        idx = ConvexHull(pts2).vertices
    except QhullError:  # degenerate (collinear) points: their extreme pair
        idx = [int(np.argmin(pts2[:, 0] + pts2[:, 1])), int(np.argmax(pts2[:, 0] + pts2[:, 1]))]
    return pts2[np.r_[idx, idx[0]]]


# --------------------------------------------------------------------------- drawing
class _Painter:
    """Collects triangles of opaque/transparent bodies for one view; draws them back to front."""

    def __init__(self, view: str):
        self.u, self.v, self.toward = VIEWS[view]
        light = self.toward + 0.6 * self.v + 0.3 * self.u
        self.light = light / np.linalg.norm(light)
        self.polys, self.depths, self.colors = [], [], []

    def add(self, vertices, faces, color, alpha=1.0, cull=True, edge=False):
        tri = np.asarray(vertices, float)[np.asarray(faces)]  # (F, 3, 3)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        facing = n @ self.toward
        if cull:
            keep = facing > 1e-6
            tri, n = tri[keep], n[keep]
        if not len(tri):
            return
        shade = 0.55 + 0.45 * np.abs(n @ self.light)
        rgb = np.clip(np.asarray(to_rgb(color))[None, :] * shade[:, None], 0, 1)
        self.polys.append(np.stack([tri @ self.u, tri @ self.v], axis=-1))
        self.depths.append(tri.mean(axis=1) @ self.toward)
        self.colors.append(np.column_stack([rgb, np.full(len(tri), alpha)]))

    def draw(self, ax, zorder=2):
        if not self.polys:
            return
        polys = np.concatenate(self.polys)
        order = np.argsort(np.concatenate(self.depths), kind="stable")  # far (small) first
        colors = np.concatenate(self.colors)[order]
        ax.add_collection(PolyCollection(polys[order], facecolors=colors, edgecolors=colors,
                                         linewidths=0.15, zorder=zorder))


def _plan_parts(result_or_plan):
    """(plan or None, alternatives, status message)."""
    if result_or_plan is None:
        return None, [], "no plan"
    if hasattr(result_or_plan, "food_poses"):
        return result_or_plan, [], ""
    plan = getattr(result_or_plan, "plan", None)
    alts = list(getattr(result_or_plan, "alternatives", []) or [])
    msg = "" if plan is not None else f"{getattr(result_or_plan, 'status', 'no plan')}: " \
                                      f"{getattr(result_or_plan, 'message', '')}"
    return plan, alts, msg


class _SceneDrawing:
    """Everything of one (scene, plan) in the base frame, ready to project on any view."""

    def __init__(self, scene, plan, alternatives):
        self.scene = scene
        self.plan = plan
        self.alternatives = alternatives
        t_bm = np.asarray(scene.T_base_mouth, float)
        self.T_base_mouth = t_bm
        meshes = {k: (np.asarray(m.vertices), np.asarray(m.faces)) for k, m in scene.robot.link_meshes().items()}
        if plan is not None and len(plan.joints):
            q_start, q_final = plan.joints[0], plan.joints[-1]
            t_food = t_bm @ np.asarray(plan.food_poses, float)  # (L, 4, 4) T_base_food
            t_fork = np.asarray(plan.fork_poses, float)
        else:
            q_start = q_final = scene.robot.home
            t_fork = scene.robot.fk(q_final)[None]
            t_food = t_fork @ scene.T_fork_food
        self.moved = len(t_food) > 1 and not np.allclose(q_start, q_final)
        self.robot_final = _robot_bodies(scene, q_final, meshes)
        self.robot_start = _robot_bodies(scene, q_start, meshes) if self.moved else []
        fv, ff = scene.fork_tri
        food = scene.food
        self.rigid = {}  # "start"/"final" -> [(vertices, faces, colour)]
        for key, k in (("start", 0), ("final", -1)):
            self.rigid[key] = [(transform_points(t_fork[k], fv), ff, COLORS["fork"]),
                               (transform_points(t_food[k], food.vertices), food.faces, COLORS["food"])]
        self.food_path = t_food[:, :3, 3]
        self.fork_path = t_fork[:, :3, 3]
        self.alt_paths = [transform_points(t_bm, np.asarray(a.food_poses, float)[:, :3, 3])
                          for a in alternatives if a is not None and len(a.food_poses)]
        self.person = [(transform_points(t_bm, v), f, COLORS[c]) for v, f, c in _person_meshes()]
        tube = scene.mouth.tube_mesh(48)
        self.tube = (transform_points(t_bm, np.asarray(tube.vertices)), np.asarray(tube.faces))
        self.ellipse = transform_points(t_bm, _ellipse_points(scene.mouth))
        self.mouth_centre = t_bm[:3, 3]

    # ---- one panel
    def draw(self, ax, view: str, robot_alpha: float = 1.0, person_alpha: float = 1.0,
             window=None, field=False):
        u, v, _ = VIEWS[view]
        proj = lambda pts: np.stack([np.asarray(pts) @ u, np.asarray(pts) @ v], axis=-1)  # noqa: E731
        if field:
            self._draw_field(ax, window)
        # layers: the person, the mouth tube (seen through the head), the robot with the fork
        # and the food at the final pose (drawn over the person: the food in the mouth shows),
        # the fork and the food at the start (see-through, on top)
        person = _Painter(view)
        for verts, faces, col in self.person:
            person.add(verts, faces, col, person_alpha)
        person.draw(ax, zorder=2)
        tube = _Painter(view)
        tube.add(*self.tube, COLORS["mouth"], 0.45, cull=False)
        tube.draw(ax, zorder=2.2)
        final = _Painter(view)
        for verts, faces, col in self.robot_final:
            final.add(verts, faces, col, robot_alpha)
        for verts, faces, col in self.rigid["final"]:
            final.add(verts, faces, col, 1.0)
        final.draw(ax, zorder=2.5)
        if self.moved:
            start = _Painter(view)
            for verts, faces, col in self.rigid["start"]:
                start.add(verts, faces, col, 0.35)
            start.draw(ax, zorder=3.2)
        e2 = proj(self.ellipse)
        ax.plot(e2[:, 0], e2[:, 1], color="k", lw=1.3, zorder=3)
        # the robot at the start: dashed link outlines
        for verts, _, _ in self.robot_start:
            hull = _convex_outline(proj(verts))
            ax.plot(hull[:, 0], hull[:, 1], ls="--", lw=0.6, color="0.35", alpha=0.8, zorder=3)
        # paths: alternatives (faded), fork_tip, food origin
        for p in self.alt_paths:
            p2 = proj(p)
            ax.plot(p2[:, 0], p2[:, 1], "-", color="0.45", lw=0.8, alpha=0.45, zorder=4)
            ax.plot(p2[-1, 0], p2[-1, 1], "x", color="0.35", ms=3.5, alpha=0.6, zorder=4)
        if self.plan is None:
            return
        n = len(self.food_path)
        prog = np.linspace(0.0, 1.0, n) if n > 1 else np.ones(1)
        for path, marker, lc in ((self.fork_path, "^", "#1f4e9e"), (self.food_path, "o", "k")):
            p2 = proj(path)
            ax.plot(p2[:, 0], p2[:, 1], "-", color=lc, lw=1.0, alpha=0.8, zorder=5)
            ax.scatter(p2[:, 0], p2[:, 1], c=prog, cmap=PROGRESS_CMAP, vmin=0, vmax=1, marker=marker,
                       s=16, edgecolors=lc, linewidths=0.5, zorder=6)

    def _draw_field(self, ax, window):
        """J_C^s (Eq. 12) in the base x-z section through the mouth centre, for z_mouth > 0."""
        (x0, x1), (z0, z1) = window
        xs, zs = np.linspace(x0, x1, 200), np.linspace(z0, z1, 200)
        gx, gz = np.meshgrid(xs, zs)
        pts = np.stack([gx, np.full_like(gx, self.mouth_centre[1]), gz], axis=-1)
        t_mb = self.scene.T_mouth_base
        pm = pts @ t_mb[:3, :3].T + t_mb[:3, 3]
        cost = spatial_cost(pm, self.scene.params)
        cost = np.where(pm[..., 2] > 0.0, cost, np.nan)
        im = ax.imshow(cost, extent=(x0, x1, z0, z1), origin="lower", cmap=FIELD_CMAP, vmin=0, vmax=1,
                       alpha=0.75, zorder=1, interpolation="bilinear")
        self.field_image = im

    # ---- limits
    def extent(self, view: str, parts=("robot", "person", "rigid")):
        u, v, _ = VIEWS[view]
        pts = []
        if "robot" in parts:
            pts += [b[0] for b in self.robot_final + self.robot_start]
        if "person" in parts:
            pts += [b[0] for b in self.person]
        if "rigid" in parts:
            pts += [b[0] for b in self.rigid["start"] + self.rigid["final"]]
            pts += [self.food_path, self.fork_path, self.mouth_centre[None]]
        p = np.concatenate(pts)
        return np.array([[(p @ u).min(), (p @ u).max()], [(p @ v).min(), (p @ v).max()]])

    def costs_text(self, msg: str) -> str:
        p = self.plan
        if p is None:
            return msg or "no plan"
        lines = [f"method: {p.method}",
                 f"J_C  comfort (Eq. 13): {p.comfort_cost:.3f}",
                 f"J_E  efficiency (Eq. 9): {p.efficiency_cost:.3f}",
                 f"distance: {p.distance_cost:.3f} m",
                 f"total cost: {p.total_cost:.3f}",
                 f"{len(p.food_poses)} waypoints, {len(self.alt_paths)} alternatives"]
        return "\n".join(lines)


def _pad(ext, margin, min_size=0.0, aspect=None):
    lo, hi = ext[:, 0] - margin, ext[:, 1] + margin
    size = np.maximum(hi - lo, min_size)
    if aspect is not None:  # width / height
        size = np.maximum(size, [size[1] * aspect, size[0] / aspect])
    c = 0.5 * (lo + hi)
    return np.column_stack([c - size / 2, c + size / 2])


def _legend_handles(drawing: _SceneDrawing):
    cmap = plt.get_cmap(PROGRESS_CMAP)
    h = [Patch(fc=COLORS["link"], ec="0.4", label="robot (final)"),
         Line2D([], [], ls="--", color="0.35", lw=0.8, label="robot (start)"),
         Patch(fc=COLORS["food"], label="food (final)"),
         Patch(fc=COLORS["food"], alpha=0.3, label="food (start)"),
         Patch(fc=COLORS["fork"], label="fork"),
         Line2D([], [], color="k", marker="o", mfc=cmap(0.5), ms=5, lw=1, label="food origin path"),
         Line2D([], [], color="#1f4e9e", marker="^", mfc=cmap(0.5), ms=5, lw=1, label="fork_tip path"),
         Line2D([], [], ls="none", marker="o", mfc=cmap(0.0), mec="k", ms=5, label="waypoint: start"),
         Line2D([], [], ls="none", marker="o", mfc=cmap(1.0), mec="k", ms=5, label="waypoint: final"),
         Patch(fc=COLORS["mouth"], alpha=0.45, ec="k", label="mouth tube")]
    if drawing.alt_paths:
        h.append(Line2D([], [], color="0.45", alpha=0.6, lw=0.8, marker="x", ms=4, label="alternatives (food)"))
    return h


WIDTH_RATIOS = (1.15, 0.7, 1.0, 0.75)
ROW_SIZE = (20.0, 6.2)  # [in] one panel row


def _window_patch(ax, lim):
    ax.add_patch(plt.Rectangle((lim[0, 0], lim[1, 0]), *(lim[:, 1] - lim[:, 0]), fill=False, ec="k", lw=0.8,
                               ls=":", zorder=7))


def _draw_row(fig, axes, scene, result_or_plan, title="", alternatives=True):
    """The four panels of one plan on ``axes`` (4,): side, front, side close-up, front close-up."""
    plan, alts, msg = _plan_parts(result_or_plan)
    d = _SceneDrawing(scene, plan, alts if alternatives else [])
    ax_side, ax_front, ax_zoom, ax_fzoom = axes
    # close-up windows around the mouth and the moving parts (fork, food, their paths)
    zlim = _pad(d.extent("side", ("rigid",)), 0.03, min_size=0.14, aspect=1.25)
    flim = _pad(d.extent("front", ("rigid",)), 0.03, min_size=0.14, aspect=0.8)

    # side view (whole scene)
    d.draw(ax_side, "side")
    lim = _pad(d.extent("side"), 0.04)
    ax_side.set(xlim=lim[0], ylim=lim[1], aspect="equal", xlabel="base x [m] (toward the person)",
                ylabel="base z [m] (up)")
    ax_side.set_title((f"{title}\n" if title else "") + "side view (base x-z, from -y)", fontsize=10)
    _window_patch(ax_side, zlim)
    ax_side.text(0.02, 0.98, d.costs_text(msg), transform=ax_side.transAxes, va="top", ha="left",
                 fontsize=8, family="monospace", zorder=10,
                 bbox=dict(boxstyle="round", fc="white", ec="0.6", alpha=0.9))

    # front view, seen from the robot (base y reversed): the robot is drawn see-through
    d.draw(ax_front, "front", robot_alpha=0.35)
    lim = _pad(d.extent("front"), 0.04)
    ax_front.set(xlim=lim[0][::-1], ylim=lim[1], aspect="equal",
                 xlabel="base y [m] (reversed: seen from the robot)", ylabel="base z [m] (up)")
    ax_front.set_title("front view (base y-z, from the robot)", fontsize=10)
    _window_patch(ax_front, flim)

    # side close-up over the comfort field
    d.draw(ax_zoom, "side", robot_alpha=0.5, field=True, window=zlim)
    ax_zoom.set(xlim=zlim[0], ylim=zlim[1], aspect="equal", xlabel="base x [m]", ylabel="base z [m]")
    ax_zoom.set_title("side close-up over the comfort field J_C^s (Eq. 12)\n"
                      "(vertical section through the mouth)", fontsize=10)
    fig.colorbar(d.field_image, ax=ax_zoom, shrink=0.8, label="J_C^s (red high, green low)")

    # front close-up: the food and the fork against the mouth opening
    d.draw(ax_fzoom, "front", robot_alpha=0.25)
    ax_fzoom.set(xlim=flim[0][::-1], ylim=flim[1], aspect="equal", xlabel="base y [m] (reversed)",
                 ylabel="base z [m]")
    ax_fzoom.set_title("front close-up: the mouth seen from the robot", fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.25, lw=0.5)
    return d


def render_plan(path: str, scene, result_or_plan, title: str = "", alternatives: bool = True,
                dpi: int = 90) -> None:
    """Write the picture of a plan to the PNG ``path``: side view, front view (from the robot),
    side close-up over the comfort field, front close-up (see the module docstring).

    ``result_or_plan``: a planner.PlanResult (its ``plan`` and ``alternatives``), a Plan or
    None (the scene with the robot at home); ``alternatives``: draw the alternatives' food
    paths.  Size ``ROW_SIZE`` inches at ``dpi`` (1800 x 558 px at the default 90 dpi).
    """
    fig, axes = plt.subplots(1, 4, figsize=ROW_SIZE, gridspec_kw={"width_ratios": WIDTH_RATIOS},
                             layout="constrained")
    d = _draw_row(fig, axes, scene, result_or_plan, alternatives=alternatives)
    fig.legend(handles=_legend_handles(d), loc="outside lower center", ncol=6, fontsize=8, frameon=False)
    fig.suptitle(title or f"bite transfer: {getattr(scene.food, 'food_type', 'food')}", fontsize=12)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def render_bites(path: str, scene_list, plans, titles=None, alternatives: bool = False,
                 dpi: int = 70, title: str = "") -> None:
    """One panel row per bite (the panels of ``render_plan``): ``scene_list`` and ``plans``
    (PlanResult, Plan or None each) pair up; ``titles``: optional per-row labels (default
    "bite k: <food type>"); ``alternatives`` off by default (busy with many rows)."""
    scene_list, plans = list(scene_list), list(plans)
    if len(scene_list) != len(plans):
        raise ValueError(f"render_bites: {len(scene_list)} scenes but {len(plans)} plans")
    if not scene_list:
        raise ValueError("render_bites: nothing to render")
    if titles is not None and len(titles) != len(scene_list):
        raise ValueError(f"render_bites: {len(titles)} titles for {len(scene_list)} bites")
    n = len(scene_list)
    fig, axes = plt.subplots(n, 4, figsize=(ROW_SIZE[0], ROW_SIZE[1] * n), squeeze=False,
                             gridspec_kw={"width_ratios": WIDTH_RATIOS}, layout="constrained")
    alt_any = False
    for k, (scene, res) in enumerate(zip(scene_list, plans)):
        label = titles[k] if titles else f"bite {k + 1}: {getattr(scene.food, 'food_type', 'food')}"
        d = _draw_row(fig, axes[k], scene, res, title=label, alternatives=alternatives)
        alt_any = alt_any or bool(d.alt_paths)
    d.alt_paths = d.alt_paths or ([None] if alt_any else [])
    fig.legend(handles=_legend_handles(d), loc="outside lower center", ncol=6, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=12)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
