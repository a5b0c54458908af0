"""The feeding demo's pictures (matplotlib, Agg; OpenCV for the camera overlays).

* :func:`bite_png`: one bite in the scene, side (base x-z) and front (base y-z) views: the face
  plane and the mouth ellipse (at plan time), the planned fork_tip path (the plan's waypoints) and
  the executed one (/ee_pose during the transfer and the back-out), the food outline at the plan's
  goal.  The planned path is drawn for the mouth the plan was made for; the executed one follows
  the moving head, so the two differ by the head's motion.
* :func:`force_png`: the compensated force magnitude over the run with the admittance's dead band
  and the hard limit, the stages shaded.
* :func:`frame_png`: a camera frame with the tracked mouth (centre, ellipse, axis) and the
  perceived food (its mesh's vertices at the fork pose) projected into it.
"""

from __future__ import annotations

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from bite_transfer_core.frames import DEFAULT_T_BASE_CAMERA  # noqa: E402
from bite_transfer_core.transforms import invert_transform, pose_to_matrix, transform_points  # noqa: E402

STAGE_COLOURS = {"calibrate": "#dddddd", "perceive": "#cfe3f7", "mouth": "#f7f0cf", "plan": "#f7e0cf",
                 "execute": "#d8f0d2", "bite": "#f7cfd8", "back_out": "#e6d8f7", "done": "#ffffff"}


def matrix(pose) -> np.ndarray:
    p, o = pose.position, pose.orientation
    return pose_to_matrix(np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w]))


def _ellipse(T_base_mouth: np.ndarray, width: float, height: float, n: int = 64) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, n)
    pts = np.stack([width / 2 * np.cos(a), height / 2 * np.sin(a), np.zeros(n)], axis=1)
    return transform_points(T_base_mouth, pts)


def bite_png(path: str, record, mouth, executed: np.ndarray, food=None, title: str = "") -> None:
    """``record``: a BiteRecord message; ``mouth``: the MouthState the plan was made for (base);
    ``executed``: (N, 3) fork_tip positions [m, base]; ``food``: the FoodGeometry perceived before."""
    planned = np.array([[p.position.x, p.position.y, p.position.z] for p in record.plan.fork_poses])
    T_m = matrix(mouth.pose)
    ell = _ellipse(T_m, mouth.width, mouth.height)
    face = transform_points(T_m, np.array([[0, -0.09, 0], [0, 0.11, 0]], float))  # the face plane, chin to brow
    side = transform_points(T_m, np.array([[-0.08, 0, 0], [0.08, 0, 0]], float))
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, (i, j, name) in zip(axes, ((0, 2, "side (base x-z)"), (1, 2, "front (base y-z, seen from the robot)"))):
        plane = face if j == 2 and i == 0 else side
        ax.plot(plane[:, i], plane[:, j], color="#b08060", lw=3, label="face plane")
        ax.plot(ell[:, i], ell[:, j], color="#8b1a1a", lw=1.5, label="mouth ellipse")
        if food is not None and len(food.mesh.vertices) and len(planned):
            v = np.array([[p.x, p.y, p.z] for p in food.mesh.vertices])
            goal = matrix(record.plan.fork_poses[-1]) @ matrix(food.pose_on_fork)
            vb = transform_points(goal, v)
            ax.scatter(vb[:, i], vb[:, j], s=2, color="#f28c28", alpha=0.4, label="food at the goal")
        if len(planned):
            ax.plot(planned[:, i], planned[:, j], "o--", color="#1f77b4", ms=4, label="planned fork_tip")
        if len(executed):
            ax.plot(executed[:, i], executed[:, j], "-", color="#2ca02c", lw=1.5, label="executed fork_tip")
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(["x", "y", "z"][i] + " [m]")
        ax.set_ylabel(["x", "y", "z"][j] + " [m]")
        if i == 1:
            ax.invert_xaxis()
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=7)
    p = record.plan
    fig.suptitle(title or f"bite {record.index}: {p.method}, J_C {p.comfort_cost:.3f}, J_E {p.efficiency_cost:.3f}, "
                 f"peak force {record.peak_force:.2f} N, volume {record.volume_before * 1e6:.2f} -> "
                 f"{record.volume_after * 1e6:.2f} cm^3")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def force_png(path: str, forces: np.ndarray, windows, t0: float, dead_band: float, hard_limit: float) -> None:
    """``forces``: (N, 4) rows of (monotonic time, fx, fy, fz); ``windows``: (bite, stage, start, end)."""
    fig, ax = plt.subplots(figsize=(12, 4))
    for _, stage, a, b in windows:
        ax.axvspan(a - t0, b - t0, color=STAGE_COLOURS.get(stage, "#ffffff"), alpha=0.8, lw=0)
    seen = set()
    for _, stage, a, b in windows:
        if stage not in seen and b - a > 1.0:
            ax.text((a + b) / 2 - t0, hard_limit * 1.08, stage, ha="center", fontsize=7)
            seen.add(stage)
    if len(forces):
        mag = np.linalg.norm(forces[:, 1:4], axis=1)
        ax.plot(forces[:, 0] - t0, mag, lw=0.6, color="k", label="|F| compensated")
    ax.axhline(dead_band, color="#2ca02c", ls="--", label=f"dead band F_th {dead_band:g} N")
    ax.axhline(hard_limit, color="#d62728", ls="-", label=f"hard limit {hard_limit:g} N")
    ax.set_ylim(0.0, hard_limit * 1.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [N]")
    ax.set_title("contact force at the fork over the feeding run (stages shaded)")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _project(points_base: np.ndarray, K: np.ndarray, T_base_camera: np.ndarray) -> np.ndarray:
    pc = transform_points(invert_transform(T_base_camera), points_base)
    pc = pc[pc[:, 2] > 1e-3]
    uv = (K @ pc.T).T
    return uv[:, :2] / uv[:, 2:3]


def frame_png(path: str, frame: dict, caption: str, T_base_camera: np.ndarray = DEFAULT_T_BASE_CAMERA) -> None:
    """A frame of DemoWatcher.grab_frame with the mouth and the food drawn on it."""
    img = cv2.cvtColor(frame["rgb"], cv2.COLOR_RGB2BGR)
    K = frame["K"]
    mouth = frame["mouth"]
    if mouth is not None and mouth.detected:
        T_m = matrix(mouth.pose)
        ell = _project(_ellipse(T_m, mouth.width, mouth.height), K, T_base_camera).astype(np.int32)
        cv2.polylines(img, [ell], True, (0, 0, 255), 2)
        axis = _project(transform_points(T_m, np.array([[0, 0, 0], [0, 0, 0.05]], float)), K, T_base_camera)
        if len(axis) == 2:
            a, b = (tuple(int(v) for v in p) for p in axis)
            cv2.arrowedLine(img, a, b, (255, 0, 0), 2, tipLength=0.3)
    if frame["food"] is not None and frame["fork"] is not None and len(frame["food"].mesh.vertices):
        f = frame["fork"]
        T_fork = pose_to_matrix(np.array(f[:3]), np.array(f[3:]))
        v = np.array([[p.x, p.y, p.z] for p in frame["food"].mesh.vertices])
        uv = _project(transform_points(T_fork @ matrix(frame["food"].pose_on_fork), v), K, T_base_camera)
        for u, w in uv.astype(int):
            if 0 <= u < img.shape[1] and 0 <= w < img.shape[0]:
                cv2.circle(img, (int(u), int(w)), 1, (0, 200, 255), -1)
    cv2.rectangle(img, (0, 0), (img.shape[1], 22), (0, 0, 0), -1)
    cv2.putText(img, caption, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    cv2.imwrite(path, img)
