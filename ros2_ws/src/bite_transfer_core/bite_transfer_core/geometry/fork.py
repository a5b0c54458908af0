"""Fork geometry and its rigid mounting on the Panda hand.

Frames (see ARCHITECTURE.md "Frames and units"):

* ``fork_tip``: origin at the tine tips, +z along the tines pointing away from the handle
  (the whole fork lies at z <= 0), +x across the tines (the tine row), +y = z cross x
  (the fork's thin direction).
* ``panda_hand``: the URDF's hand frame; +z is the approach axis, the fingers close along
  +/- y.

The fork is held by the two fingers at a fixed grasp width (``GRASP_FINGER_OPENING`` per
finger, i.e. the handle thickness along hand y) and points along hand +z; its tips are
``FORK_TIP_OFFSET`` beyond the hand flange.  The hand, the two fingers and the fork form one
rigid body, so the comfort cost (Eq. 12-13: the ray cast hits "the entire simulated robot
mesh and fork") and the C1 collision check by sampling see them as fixed w.r.t. ``fork_tip``.

All lengths in m.
"""

from __future__ import annotations

import functools
import os

import numpy as np
import pybullet_data
import trimesh

# --- fork dimensions [m] ---------------------------------------------------------------
TINE_LENGTH = 0.030        # along z
TINE_WIDTH = 0.0022        # along x
TINE_THICKNESS = 0.0022    # along y
TINE_PITCH = 0.0085        # centre-to-centre spacing of the 4 tines along x
BRIDGE_LENGTH = 0.008      # the cross piece joining the tines
NECK_LENGTH = 0.045
NECK_WIDTH = 0.007
NECK_THICKNESS = 0.003
HANDLE_LENGTH = 0.090
HANDLE_WIDTH = 0.016       # along x
HANDLE_THICKNESS = 0.008   # along y: squeezed by the fingers
FORK_LENGTH = TINE_LENGTH + BRIDGE_LENGTH + NECK_LENGTH + HANDLE_LENGTH - 0.003  # overlaps

# --- mounting ----------------------------------------------------------------------
FORK_TIP_OFFSET = 0.235    # [m] tine tips beyond the hand flange (panda_hand origin), along hand +z
GRASP_FINGER_OPENING = HANDLE_THICKNESS / 2.0  # [m] each prismatic finger joint (URDF: 0..0.04)
FINGER_JOINT_Z = 0.0584    # [m] finger joint origin in panda_hand (panda.urdf)

T_HAND_FORKTIP = np.array([
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, FORK_TIP_OFFSET],
    [0.0, 0.0, 0.0, 1.0],
])
"""(4, 4) fork_tip frame expressed in panda_hand: same axes, shifted along the approach axis."""

PANDA_MESH_DIR = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes")


def _box(extents, centre) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=extents)
    m.apply_translation(centre)
    return m


@functools.lru_cache(maxsize=1)
def _fork_mesh_cached() -> trimesh.Trimesh:
    parts = []
    # 4 tines, tips exactly at z = 0
    xs = (np.arange(4) - 1.5) * TINE_PITCH
    for x in xs:
        parts.append(_box((TINE_WIDTH, TINE_THICKNESS, TINE_LENGTH), (x, 0.0, -TINE_LENGTH / 2)))
    z = -TINE_LENGTH + 0.001  # overlap the bridge with the tines
    bridge_w = 3 * TINE_PITCH + TINE_WIDTH
    parts.append(_box((bridge_w, TINE_THICKNESS, BRIDGE_LENGTH), (0.0, 0.0, z - BRIDGE_LENGTH / 2)))
    z -= BRIDGE_LENGTH - 0.001
    parts.append(_box((NECK_WIDTH, NECK_THICKNESS, NECK_LENGTH), (0.0, 0.0, z - NECK_LENGTH / 2)))
    z -= NECK_LENGTH - 0.001
    parts.append(_box((HANDLE_WIDTH, HANDLE_THICKNESS, HANDLE_LENGTH), (0.0, 0.0, z - HANDLE_LENGTH / 2)))
    mesh = trimesh.boolean.union(parts, engine="manifold")  # manifold3d is a pinned dependency
    if not mesh.is_watertight:
        raise RuntimeError("fork mesh: the boolean union of the fork's parts is not watertight")
    mesh.metadata["name"] = "fork"
    return mesh


def fork_mesh() -> trimesh.Trimesh:
    """The fork (handle + neck + bridge + 4 tines) in the fork_tip frame.

    Watertight (the union of the parts by manifold3d).  Bounds: z in [-FORK_LENGTH, 0].
    A fresh copy each call (the cached original is never handed out).
    """
    return _fork_mesh_cached().copy()


def load_panda_mesh(name: str, kind: str = "collision") -> trimesh.Trimesh:
    """One pybullet_data Panda OBJ (``name`` e.g. 'hand', 'finger', 'link3') in its link frame."""
    path = os.path.join(PANDA_MESH_DIR, kind, name + ".obj")
    mesh = trimesh.load(path, force="mesh", process=True)
    if not isinstance(mesh, trimesh.Trimesh):  # pragma: no cover - defensive
        raise ValueError(f"{path}: not a triangle mesh")
    return trimesh.Trimesh(vertices=np.asarray(mesh.vertices, float), faces=np.asarray(mesh.faces),
                           process=True)


def hand_finger_transforms(opening: float = GRASP_FINGER_OPENING) -> dict[str, np.ndarray]:
    """Mesh frames of panda_hand, panda_leftfinger, panda_rightfinger in panda_hand, (4, 4) each.

    ``opening`` is each finger joint's value [m] (panda.urdf: left along +y, right along -y;
    the right finger's mesh is turned by pi about z).
    """
    t_left = np.eye(4)
    t_left[:3, 3] = (0.0, opening, FINGER_JOINT_Z)
    t_right = np.diag([-1.0, -1.0, 1.0, 1.0])
    t_right[:3, 3] = (0.0, -opening, FINGER_JOINT_Z)
    return {"panda_hand": np.eye(4), "panda_leftfinger": t_left, "panda_rightfinger": t_right}


@functools.lru_cache(maxsize=2)
def _hand_mesh_cached(kind: str) -> trimesh.Trimesh:
    t_forktip_hand = np.linalg.inv(T_HAND_FORKTIP)
    parts = []
    for name, t in hand_finger_transforms().items():
        m = load_panda_mesh("hand" if name == "panda_hand" else "finger", kind)
        m.apply_transform(t_forktip_hand @ t)
        parts.append(m)
    mesh = trimesh.util.concatenate(parts)
    mesh.metadata["name"] = "panda_hand_and_fingers"
    return mesh


def hand_mesh_in_forktip(kind: str = "collision") -> trimesh.Trimesh:
    """Panda hand + both fingers (at the grasp width) in the fork_tip frame.

    ``kind``: 'collision' (pybullet_data's low-poly OBJs, ~260 triangles) or 'visual'
    (~8300 triangles).  Rigid w.r.t. the fork; used for the C1 check by sampling.
    A fresh copy each call.
    """
    return _hand_mesh_cached(kind).copy()
