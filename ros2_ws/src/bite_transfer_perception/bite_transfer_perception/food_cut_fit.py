"""The food left after a bite: the last perceived food cut by a plane, fitted to a new cloud.

A bite cuts the food on the fork at the face plane (paper Appendix E, the multi-bite model;
``bite_transfer_core.geometry.cut``), so the rest is the food seen before the bite, on the same
place on the fork, minus a half-space.  A fresh primitive fit (:mod:`food_fit`) cannot show that:
a capped cone fitted to a carrot whose end was bitten off at a slant covers the slant's missing
corner, and in the demo the fresh fits after three bites held 40 % more food than was left
(6.2 against 4.4 cm^3), so that the planner put a food that was not there into the mouth.

:func:`fit_cut` takes the prior (its mesh, posed on the fork) and the new cloud (fork_tip frame):

* each point's signed distance s_i to the prior (open3d ray casting; < 0 inside) is computed
  once: the prior does not move;
* the cut face is seldom in view (the fork turns about its tines; the bitten end points away),
  so the plane is found by what the data no longer show: for each of ``N_DIRECTIONS`` normals n
  (a Fibonacci sphere, plus the normal of the points more than ``INSIDE`` inside the prior when
  at least ``MIN_CUT_POINTS`` of them see the face) the plane is put just past the data,
  c = the ``KEEP_QUANTILE`` of n . p_i + ``CUT_MARGIN``; where the prior reaches past it by more
  than ``CUT_MARGIN`` and the cut takes at least ``MIN_CUT_SHARE`` of it, the cut is a candidate;
* each candidate (and the prior whole) is scored on the residuals max(s_i, n . p_i - c) (the
  signed distance to the prior cut by the half-space n . p <= c) and the unobserved share of its
  surface; the best wins, near ties (``TIE``) going to the larger volume: cutting off a side no
  camera could see (the back) changes no score and is not done;
* with a ``hint`` (the face plane at the bite, which the caller knows from the mouth and the fork
  at that moment), its normal is a candidate twice: at the hinted offset and at the data's; a hint
  candidate within ``HINT_TIE`` of the best score wins (the bite's plane is a measurement, the
  completeness term is not: the fork hides a side of the rest from every view);
* the rest is the exact mesh boolean (manifold3d ``trim_by_plane``), re-framed as a food of its
  own (``foods.food_from_mesh``).

The candidate is scored as :mod:`food_fit` scores its primitives (data RMS + MISSING_WEIGHT x
the unobserved share of its surface), so that the caller keeps whichever explains the cloud
better (:func:`prefer_cut`, with a margin: after a bite a cut is what is expected): a new food
(another item, the food slid on the fork) is the fresh fit's.  On synthetic scans (4 views, 0.5 mm
noise) the cut prior scored 0.37-0.41 mm against the fresh fit's 0.39-1.8 mm; a cantaloupe under a
carrot prior 9.6 against 0.31, a carrot slid 4 mm 2.0 against 0.87.  Units: m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import open3d as o3d
import trimesh
from bite_transfer_core.geometry.foods import FoodModel, food_from_mesh, from_manifold, to_manifold
from scipy.spatial import cKDTree

from bite_transfer_perception import food_fit

INSIDE = 0.0015        # [m] a point this far inside the prior is on a cut face (3 sigma of the depth noise)
MIN_CUT_POINTS = 20    # fewer points on a cut face: its normal is not a candidate
N_DIRECTIONS = 96      # candidate normals of the cut plane
KEEP_QUANTILE = 0.995  # the plane keeps this share of the data ...
CUT_MARGIN = 0.0005    # [m] ... plus this; a prior reaching past the plane by less is not cut
TIE = 2e-4             # [m] scores this close to the best are ties (the larger volume wins); at 5e-5 the
                       # demo's rests came out 15-22 % small (surface the fork hides counts as missing)
MIN_CUT_SHARE = 0.02   # a cut taking less of the prior's volume is none (noise shaves slivers)
MIN_REST = 1e-9        # [m^3] a rest smaller than this is no food (the cloud says otherwise: no candidate)
PRIOR_MARGIN = 0.0005  # [m] the cut prior is kept unless a fresh fit scores better by more than this
HINT_TIE = 3e-4        # [m] a cut at the hinted plane this close to the best score wins
N_POINTS = food_fit.N_FIT


@dataclass(frozen=True)
class CutFit:
    """The prior cut by a plane (``cut`` False: the prior whole). model: the rest in its own food
    frame; T_fork_food (4, 4); plane: (normal (3,), offset) in fork_tip, the kept side n . p <= c
    (None when not cut); extents (3,) [m]; volume [m^3]; mass [kg]; rms [m]; missing: the
    unobserved share of its surface (None without view points); score = rms + MISSING_WEIGHT x
    missing [m]; cut_points: the cloud's points more than INSIDE inside the prior."""

    food_type: str
    model: FoodModel
    T_fork_food: np.ndarray
    plane: tuple[np.ndarray, float] | None
    extents: np.ndarray
    volume: float
    mass: float
    rms: float
    missing: float | None
    score: float
    cut: bool
    cut_points: int


def _posed(model: FoodModel, T_fork_food) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(T_fork_food, dtype=float)
    return model.vertices @ t[:3, :3].T + t[:3, 3], np.asarray(model.faces)


def signed_distance(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,) signed distance [m] of points (N, 3) to a watertight mesh (negative inside)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(faces, np.uint32)))
    return scene.compute_signed_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy().astype(float)


def directions(n: int = N_DIRECTIONS) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(1.0 - z**2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _face_normal(p: np.ndarray, on_face: np.ndarray) -> np.ndarray:
    """The normal of the points on a cut face (SVD), pointing away from the data."""
    face = p[on_face]
    m = face.mean(axis=0)
    n = np.linalg.svd(face - m, full_matrices=False)[2][-1]
    return -n if n @ (p.mean(axis=0) - m) > 0.0 else n


def _candidate(model: FoodModel, t_food, plane, residual, p, views, density) -> CutFit:
    missing = None
    if views is not None:
        posed = trimesh.Trimesh(*_posed(model, t_food), process=False)
        missing = food_fit.missing_fraction(posed, cKDTree(p), views)
    rms = float(np.sqrt(np.mean(residual**2)))
    score = rms + (food_fit.MISSING_WEIGHT * missing if missing is not None else 0.0)
    return CutFit(model.food_type, model, np.asarray(t_food, dtype=float), plane, model.extents.copy(),
                  float(model.volume), density * float(model.volume), rms, missing, score, plane is not None, 0)


def fit_cut(points, prior: FoodModel, T_fork_prior, view_points=None, density: float = 1000.0,
            hint: tuple[np.ndarray, float] | None = None) -> CutFit:
    """The prior (a FoodModel posed at T_fork_prior (4, 4) in fork_tip), cut by the plane that best
    explains a cloud (N, 3) [m] in fork_tip, or whole when no cut explains it better; view_points
    (M, 3) [m]: the camera centres (the score's completeness term: without them no cut can be
    told from a hidden side, and the prior stays whole); hint (n (3,), c [m]): the bite's plane in
    fork_tip, the rest on n . p <= c (see the module docstring).  ValueError for bad input."""
    p = food_fit.check_points(points)
    views = None if view_points is None else food_fit.check_points(view_points, "view_points", 1)
    if not (math.isfinite(density) and density > 0):
        raise ValueError(f"density: must be positive and finite, got {density!r}")
    if len(p) > N_POINTS:
        p = p[np.random.default_rng(0).choice(len(p), N_POINTS, replace=False)]
    v, f = _posed(prior, T_fork_prior)
    s = signed_distance(v, f, p)
    on_face = s < -INSIDE
    best = _candidate(prior, T_fork_prior, None, s, p, views, density)
    cands = [best]
    normals = directions()
    if on_face.sum() >= MIN_CUT_POINTS:
        normals = np.vstack([_face_normal(p, on_face), normals])
    whole = to_manifold(v, f)
    planes = [(n, float(np.quantile(p @ n, KEEP_QUANTILE) + CUT_MARGIN), False) for n in normals]
    if hint is not None:
        hn, hc = _check_hint(hint)
        planes += [(hn, hc, True), (hn, float(np.quantile(p @ hn, KEEP_QUANTILE) + CUT_MARGIN), True)]
    hinted = []
    for n, c, from_hint in planes if views is not None else ():
        if (v @ n).max() <= c + CUT_MARGIN:
            continue  # the prior does not reach past the data this way
        rest = whole.trim_by_plane(tuple(-n), -c)  # keeps -n . p >= -c
        if rest.is_empty() or rest.volume() < MIN_REST or rest.volume() > (1.0 - MIN_CUT_SHARE) * prior.volume:
            continue
        rv, rf = from_manifold(rest)
        model = food_from_mesh(rv, rf, prior.food_type)
        cand = _candidate(model, model.T_source_food, (n, c), np.maximum(s, p @ n - c), p, views, density)
        (hinted if from_hint else cands).append(cand)
    top = min(c.score for c in cands + hinted)
    near = [c for c in hinted if c.score <= top + HINT_TIE]
    best = min(near, key=lambda c: c.score) if near else \
        max((c for c in cands + hinted if c.score <= top + TIE), key=lambda c: c.volume)
    return replace(best, cut_points=int(on_face.sum()))


def _check_hint(hint) -> tuple[np.ndarray, float]:
    try:
        n, c = np.asarray(hint[0], dtype=float).reshape(3), float(hint[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"hint: need (normal (3,), offset [m]), got {hint!r}") from exc
    norm = float(np.linalg.norm(n))
    if not (np.all(np.isfinite(n)) and math.isfinite(c) and norm > 1e-9 and abs(c) <= 1.0):
        raise ValueError(f"hint: need a finite non-zero normal and |offset| <= 1 m, got {hint!r}")
    return n / norm, c / norm


def prefer_cut(cut: CutFit | None, fresh_score: float, margin: float = PRIOR_MARGIN) -> bool:
    """Keep the cut prior over a fresh fit of score ``fresh_score`` [m]?"""
    return cut is not None and math.isfinite(cut.score) and cut.score <= fresh_score + margin
