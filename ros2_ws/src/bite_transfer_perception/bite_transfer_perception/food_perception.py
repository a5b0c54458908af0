"""Food perception (paper Appendix C): the food's geometry on the fork from RGB-D views, node-free.

One /perceive_food request is one :class:`FoodPerception`: each view (a colour + depth frame,
its intrinsics and the fork's pose at the frame's stamp) is segmented (``food_segmentation``, a
replaceable :data:`~bite_transfer_perception.food_segmentation.Segmenter`), back-projected into
``fork_tip`` and cropped to the food's reach from the tips (``point_cloud``); :meth:`result`
stitches the views, removes outliers and fits the planner's four food models (``food_fit``),
giving a watertight mesh, extents, volume, ``pose_on_fork`` and mass, or a named status with a
message (no food in view, too few points, a fit that is not physical).

The active views (:func:`view_poses`): the fork turned about its own axis (the tines, fork_tip
+z) through ``n`` angles spread evenly over ``span``, the tips kept in place; the food, across the
tines, shows the camera its sides in turn.

Units: m, rad, s, px, kg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from bite_transfer_core.transforms import axis_angle_to_matrix, validate_transforms
from threadpoolctl import threadpool_limits

from bite_transfer_perception import food_cut_fit, food_fit
from bite_transfer_perception.food_segmentation import (
    HsvRange,
    SegmentationWindow,
    Segmenter,
    check_images,
    segment_food_hsv,
)
from bite_transfer_perception.intrinsics import check_intrinsics
from bite_transfer_perception.point_cloud import (
    camera_in_fork,
    crop_near_tips,
    fuse_views,
    view_cloud,
)

MAX_VIEWS = 12


class PerceiveStatus(IntEnum):
    """Equal to bite_transfer_msgs/srv/PerceiveFood Response constants."""

    SUCCESS = 0
    INVALID_REQUEST = 1
    NO_FOOD_DETECTED = 2
    SENSOR_TIMEOUT = 3
    FAILED = 4

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class PerceptionConfig:
    """T_base_camera (4, 4): the camera's extrinsics; colours: HSV ranges per food type;
    depth_before / depth_after [m]: the depth window around the fork tip; reach [m]: the food lies
    within this distance of the tips; min_points: fewer (after cleaning) is NO_FOOD_DETECTED;
    voxel [m]: the fused cloud's grid; density [kg/m^3]; threads: of the numerical libraries during the
    fit (a perception node shares the robot's computer with the control loops: on two cores, a fit
    on every core starved the rest); segmenter: None = HSV with ``colours``."""

    T_base_camera: np.ndarray
    colours: dict[str, tuple[HsvRange, ...]]
    depth_before: float = 0.06
    depth_after: float = 0.06
    reach: float = 0.07
    min_points: int = 150
    voxel: float = 0.0008
    density: float = 1000.0
    threads: int = 1
    segmenter: Segmenter | None = field(default=None, compare=False)

    def __post_init__(self):
        validate_transforms(np.asarray(self.T_base_camera, dtype=float), "T_base_camera")
        for name in ("depth_before", "depth_after", "reach", "voxel", "density"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {v!r}")
        if self.reach <= 0 or self.density <= 0 or self.depth_after <= 0:
            raise ValueError("reach, density and depth_after must be > 0")
        if self.min_points < 50:
            raise ValueError(f"min_points: a fit needs at least 50 points, got {self.min_points}")


@dataclass(frozen=True)
class View:
    """One view's outcome: the food's points (N, 3) [m] in fork_tip, its colour class and pixel
    count, the camera centre in fork_tip (3,) and why it gave nothing ("" when it gave points)."""

    points: np.ndarray
    food_type: str
    pixels: int
    camera: np.ndarray
    reason: str = ""


@dataclass(frozen=True)
class Outcome:
    """status, message, the fit (None unless SUCCESS) and the fused cloud's size."""

    status: PerceiveStatus
    message: str
    fit: food_fit.FoodFit | food_cut_fit.CutFit | None = None
    points: int = 0
    views: int = 0


def view_poses(T_base_fork, n: int, span: float) -> np.ndarray:
    """The fork turned about its own +z (the tines) through ``n`` angles evenly over ``span`` [rad]
    (centred on the pose now; n = 1: the pose now), tips in place: (n, 4, 4) in base."""
    t = validate_transforms(np.asarray(T_base_fork, dtype=float), "T_base_fork")
    if not (isinstance(n, int) and 1 <= n <= MAX_VIEWS):
        raise ValueError(f"num_views: must be in [1, {MAX_VIEWS}], got {n!r}")
    if not (math.isfinite(span) and 0.0 <= span <= 2.0 * math.pi):
        raise ValueError(f"view_span: must be in [0, 2 pi] rad, got {span!r}")
    angles = [0.0] if n == 1 else np.linspace(-span / 2.0, span / 2.0, n)
    out = np.repeat(t[None], len(angles), axis=0)
    for k, a in enumerate(angles):
        out[k, :3, :3] = t[:3, :3] @ axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), float(a))
    return out


def face_plane(T_fork_mouth) -> tuple[np.ndarray, float]:
    """(n (3,), c [m]) of the mouth's face plane (z = 0 of T_fork_mouth (4, 4), fork_tip): the food
    outside the mouth (mouth +z) is n . p <= c.  ValueError for a non-finite or non-rigid pose."""
    t = np.asarray(T_fork_mouth, dtype=float)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)) or not np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3),
                                                                           atol=1e-6):
        raise ValueError("bite_mouth: need a finite rigid pose")
    if np.linalg.norm(t[:3, 3]) > MAX_BITE_MOUTH_DISTANCE:
        raise ValueError(f"bite_mouth: {np.linalg.norm(t[:3, 3]):.2f} m from the fork tip (at most "
                         f"{MAX_BITE_MOUTH_DISTANCE:g} m at a bite)")
    z = t[:3, 2]
    return -z, float(-z @ t[:3, 3])


MAX_BITE_MOUTH_DISTANCE = 0.2  # [m] at a bite the mouth is at the fork tip (the food is a few cm)


class FoodPerception:
    """The views of one request and their fusion (see the module docstring).  ``prior``: (FoodModel,
    T_fork_food (4, 4)) of the food perceived before (a bite since then cut it): the prior cut by a
    plane (:mod:`food_cut_fit`) competes with the fresh fit; ``bite_plane`` (n (3,), c [m]): the face
    plane at that bite in fork_tip, the rest on n . p <= c (food_cut_fit's hint), or None."""

    def __init__(self, config: PerceptionConfig, prior: tuple | None = None, bite_plane: tuple | None = None):
        self.config = config
        self.views: list[View] = []
        self.prior = prior
        self.bite_plane = bite_plane

    def window(self, K, T_base_fork) -> SegmentationWindow:
        """Where the food can be in the image: around the fork tips' pixel and depth."""
        k = check_intrinsics(K, "camera_info.k")
        t_cb = np.linalg.inv(np.asarray(self.config.T_base_camera, dtype=float))
        tip = t_cb[:3, :3] @ np.asarray(T_base_fork, dtype=float)[:3, 3] + t_cb[:3, 3]
        if tip[2] <= 0.05:
            raise ValueError(f"the fork tips are {tip[2]:.2f} m along the optical axis: behind or at the camera")
        u, v = k[0, 0] * tip[0] / tip[2] + k[0, 2], k[1, 1] * tip[1] / tip[2] + k[1, 2]
        c = self.config
        return SegmentationWindow((float(u), float(v)), float(tip[2]), c.depth_before, c.depth_after,
                                  float(k[0, 0] * c.reach / tip[2]))

    def add_view(self, rgb, depth, K, T_base_fork) -> View:
        """Segment one frame and add its points (ValueError for malformed images or intrinsics)."""
        rgb, depth = check_images(rgb, depth)
        t_bf = validate_transforms(np.asarray(T_base_fork, dtype=float), "T_base_fork")
        win = self.window(K, t_bf)
        c = self.config
        seg = (c.segmenter or (lambda r, d, w: segment_food_hsv(r, d, w, c.colours)))(rgb, depth, win)
        cam = camera_in_fork(c.T_base_camera, t_bf)
        if seg.pixels == 0:
            view = View(np.zeros((0, 3)), seg.food_type, 0, cam, seg.reason or "no food pixels")
        else:
            pts = crop_near_tips(view_cloud(seg.mask, depth, K, c.T_base_camera, t_bf), c.reach)
            view = View(pts, seg.food_type, seg.pixels, cam, "" if len(pts) else "no food pixel within reach")
        self.views.append(view)
        return view

    def colour_vote(self) -> str:
        """The food type the colours say (most pixels over the views), "" when none."""
        votes: dict[str, int] = {}
        for v in self.views:
            if v.food_type:
                votes[v.food_type] = votes.get(v.food_type, 0) + v.pixels
        return max(votes, key=votes.get) if votes else ""

    def result(self) -> Outcome:
        """Fuse the views and fit the food models."""
        c = self.config
        if not self.views:
            return Outcome(PerceiveStatus.FAILED, "no view was taken")
        with_food = [v for v in self.views if len(v.points)]
        if not with_food:
            reasons = "; ".join(sorted({v.reason for v in self.views}))
            return Outcome(PerceiveStatus.NO_FOOD_DETECTED, f"no food in {len(self.views)} view(s): {reasons}",
                           views=len(self.views))
        with threadpool_limits(limits=c.threads):  # (OpenMP in open3d, BLAS in scipy)
            return self._fit(with_food)

    def _fit(self, with_food: list[View]) -> Outcome:
        c = self.config
        fused = fuse_views([v.points for v in with_food], voxel=c.voxel)
        n = len(fused.points)
        if n < c.min_points:
            return Outcome(PerceiveStatus.NO_FOOD_DETECTED, f"{n} food points after cleaning (need {c.min_points}): "
                           "too little of the food is in view", points=n, views=len(self.views))
        colour = self.colour_vote()
        views = np.array([v.camera for v in with_food])
        try:
            fit = food_fit.fit_food(fused.points, view_points=views, density=c.density)
        except ValueError as exc:
            return Outcome(PerceiveStatus.FAILED, f"no food model fits the {n} points: {exc}", points=n,
                           views=len(self.views))
        try:
            cut = None if self.prior is None else food_cut_fit.fit_cut(fused.points, *self.prior, view_points=views,
                                                                          density=c.density, hint=self.bite_plane)
        except ValueError:  # a prior that cannot be cut (not watertight): the fresh fit alone
            cut = None
        how = ""
        if food_cut_fit.prefer_cut(cut, min(fit.scores.values())):
            how = (f", the last food {'cut by a plane (a bite)' if cut.cut else 'whole'} (score "
                   f"{cut.score * 1e3:.2f} mm against a fresh fit's {min(fit.scores.values()) * 1e3:.2f} mm)")
            fit = cut
        ext = ", ".join(f"{1e3 * e:.1f}" for e in fit.extents)
        agree = "" if fit.food_type == colour else f" (its colour says {colour})"
        msg = (f"{fit.food_type}{agree}{how}: extents ({ext}) mm, {fit.volume * 1e6:.2f} cm^3, fit RMS "
               f"{fit.rms * 1e3:.2f} mm, {n} points from {len(with_food)}/{len(self.views)} views "
               f"({', '.join(str(len(v.points)) for v in self.views)} points each)")
        return Outcome(PerceiveStatus.SUCCESS, msg, fit, n, len(self.views))
