"""The scene of the fake hardware's RGB-D camera: PyBullet's TinyRenderer, in this process.

``SceneRenderer`` keeps a private pybullet DIRECT client with a copy of the scene: the Panda
(``bite_transfer_core.geometry.robot.PandaFork`` on this client for the kinematics, drawn with
its low-poly link shells posed by ``fk_links_poses``), the fork
(``fork_mesh()`` at ``fk(q)``), the food (the snapshot's mesh at T_base_food in its natural
colour, ``state.food_colour``; rebuilt only when ``food.version`` changes, absent when the food
is gone), the person (``face.add_head``: a real photograph on the face plane of the mouth
frame).  ``render(snapshot)`` poses them from a ``SceneSnapshot`` and returns the
colour image (H, W, 3) uint8 RGB and the registered depth image (H, W) float32 [m] along the
optical axis (``CameraModel.depth_from_buffer``; nothing seen reads ``far``).  The light is
white, fixed in ``base``, above and behind the camera; no specular term, no shadows, ambient +
diffuse <= 1 so that no colour channel saturates (a food's hue survives the shading).  The
snapshot's mouth opening (mouth_width, mouth_height, mouth_depth) is not drawn: the photo's
mouth is closed.  ``render_labelled`` adds a ground-truth segmentation (LABEL_*).

TinyRenderer runs in C++ but holds the GIL for the whole frame (about 6 ms at 320x240 and
23-30 ms at 640x480 on this machine, this scene): ``render.RenderProcess`` (and the fake
hardware's camera child, ``ros/camera_publisher.py``) run it in a process of their own.

Units: m, px, s.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH, HOME_Q
from bite_transfer_core.geometry.foods import make_food
from bite_transfer_core.geometry.fork import fork_mesh
from bite_transfer_core.geometry.robot import PandaFork
from bite_transfer_core.transforms import matrix_to_quat

from bite_transfer_control.sim.camera import DEFAULT_CAMERA, CameraModel
from bite_transfer_control.sim.face import add_head, move_head
from bite_transfer_control.sim.state import FoodSnapshot, SceneSnapshot, food_colour

# labels of ``SceneRenderer.render_labelled`` (H, W) uint8
LABEL_BACKGROUND = 0
LABEL_ROBOT = 1
LABEL_FORK = 2
LABEL_FOOD = 3
LABEL_PERSON = 4

FORK_RGBA = (0.72, 0.73, 0.76, 1.0)   # brushed steel
PANDA_RGBA = (0.93, 0.93, 0.92, 1.0)  # the Panda's white links
PANDA_DARK_RGBA = (0.22, 0.22, 0.24, 1.0)
_DARK_LINKS = ("panda_link7", "panda_leftfinger", "panda_rightfinger")
LIGHT_DIRECTION = (-0.45, -0.35, 0.82)  # [base] toward the light: above and behind the camera
LIGHT_AMBIENT = 0.5
LIGHT_DIFFUSE = 0.5
LIGHT_SPECULAR = 0.0

# The default scene's food sits on the tines: food x = fork x, food y = fork -z, food z = fork y
# (the long axis across the fork), the food's centre ext[1] / 2 - 3 mm behind the tips.
T_FORK_FOOD_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def default_t_fork_food(extents) -> np.ndarray:
    """T_fork_food (4, 4) of the default scene for a food of ``extents`` (3,) [m] (food frame)."""
    t = np.eye(4)
    t[:3, :3] = T_FORK_FOOD_ROTATION
    t[:3, 3] = (0.0, 0.0, -float(extents[1]) / 2.0 + 0.003)
    return t


def default_snapshot(food_type: str | None = "carrot", q=None, T_base_mouth=None,
                     robot: PandaFork | None = None, version: int = 0) -> SceneSnapshot:
    """The default scene: the Panda at ``q`` (default HOME_Q), ``food_type`` from ``make_food``
    on the fork (None: no food), the person at ``T_base_mouth`` (default DEFAULT_T_BASE_MOUTH).
    ``robot``: a PandaFork for the forward kinematics (default: a temporary one)."""
    q = np.array(HOME_Q if q is None else q, dtype=float)
    t_base_mouth = np.array(DEFAULT_T_BASE_MOUTH if T_base_mouth is None else T_base_mouth, dtype=float)
    food = None
    t_base_food = np.eye(4)
    if food_type is not None:
        model = make_food(food_type)
        own = robot is None
        robot = PandaFork() if own else robot
        try:
            t_base_food = robot.fk(q) @ default_t_fork_food(model.extents)
        finally:
            if own:
                robot.close()
        food = FoodSnapshot(food_type=food_type, vertices=model.vertices.copy(), faces=model.faces.copy(),
                            version=version)
    return SceneSnapshot(stamp=0.0, q=q, T_base_food=t_base_food, food=food, T_base_mouth=t_base_mouth,
                         mouth_width=0.05, mouth_height=0.04, mouth_depth=0.03)


def _pose(t: np.ndarray) -> tuple[list[float], list[float]]:
    return t[:3, 3].tolist(), matrix_to_quat(t[:3, :3]).tolist()


def _mesh_visual(client: int, vertices: np.ndarray, faces: np.ndarray, rgba) -> int:
    """A visual shape of a triangle mesh (V, 3) [m] / (F, 3), smooth-shaded within 30 deg creases."""
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64), process=False).smooth_shaded
    return p.createVisualShape(
        p.GEOM_MESH, vertices=np.asarray(mesh.vertices, float).tolist(),
        indices=np.asarray(mesh.faces, np.int32).reshape(-1).tolist(),
        normals=np.asarray(mesh.vertex_normals, float).tolist(),
        rgbaColor=list(rgba), specularColor=[0.0, 0.0, 0.0], physicsClientId=client)


class SceneRenderer:
    """The camera's copy of the scene on a private pybullet DIRECT client (see the module docstring).

    Not thread-safe.  Use as a context manager or call ``close()``.
    """

    def __init__(self, camera: CameraModel = DEFAULT_CAMERA):
        if not isinstance(camera, CameraModel):
            raise TypeError(f"SceneRenderer: camera must be a CameraModel, got {type(camera).__name__}")
        self.camera = camera
        self._view = camera.view_matrix()
        self._proj = camera.projection_matrix()
        self.client = p.connect(p.DIRECT)
        cid = self.client
        try:
            # PandaFork's URDF body gives the kinematics; its visual meshes (100k triangles, 17 ms a
            # frame at 640x480) are hidden and the links drawn as its low-poly collision shells
            # (3.5k triangles, the same bounds within 1 mm)
            self.robot = PandaFork(client=cid)
            for j in range(-1, p.getNumJoints(self.robot.body, physicsClientId=cid)):
                p.changeVisualShape(self.robot.body, j, rgbaColor=[1.0, 1.0, 1.0, 0.0], physicsClientId=cid)
            self.link_bodies = []
            for name, mesh in self.robot.link_meshes().items():
                rgba = PANDA_DARK_RGBA if name in _DARK_LINKS else PANDA_RGBA
                vis = _mesh_visual(cid, mesh.vertices, mesh.faces, rgba)
                self.link_bodies.append(p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis, physicsClientId=cid))
            fork = fork_mesh()
            self.fork_body = p.createMultiBody(
                baseMass=0.0, baseVisualShapeIndex=_mesh_visual(cid, fork.vertices, fork.faces, FORK_RGBA),
                physicsClientId=cid)
            self.head_bodies = add_head(cid, DEFAULT_T_BASE_MOUTH)
            self._t_base_mouth = np.array(DEFAULT_T_BASE_MOUTH, dtype=float)
        except BaseException:
            p.disconnect(physicsClientId=cid)
            raise
        self.food_body: int | None = None
        self._food_key: tuple | None = None
        self._q: np.ndarray | None = None

    # --- lifecycle ----------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the client. Idempotent."""
        if self.client is not None:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- the scene ----------------------------------------------------------------------
    def _set_food(self, food: FoodSnapshot | None) -> None:
        key = None if food is None else (food.food_type, int(food.version), len(food.vertices), len(food.faces))
        if key == self._food_key:
            return
        if self.food_body is not None:
            p.removeBody(self.food_body, physicsClientId=self.client)
            self.food_body = None
        if food is not None:
            vis = _mesh_visual(self.client, food.vertices, food.faces, food_colour(food.food_type))
            self.food_body = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis, physicsClientId=self.client)
        self._food_key = key

    def update(self, snapshot: SceneSnapshot) -> None:
        """Pose the scene's bodies from ``snapshot`` (the food is rebuilt only on a new version)."""
        cid = self.client
        if cid is None:
            raise RuntimeError("SceneRenderer: closed")
        q = np.asarray(snapshot.q, dtype=float)
        if self._q is None or not np.array_equal(q, self._q):
            pos, quat = _pose(self.robot.fk(q))  # fk sets the robot's joints
            p.resetBasePositionAndOrientation(self.fork_body, pos, quat, physicsClientId=cid)
            link_pos, link_quat = self.robot.fk_links_poses(q)
            for body, lp, lq in zip(self.link_bodies, link_pos.tolist(), link_quat.tolist()):
                p.resetBasePositionAndOrientation(body, lp, lq, physicsClientId=cid)
            self._q = q.copy()
        self._set_food(snapshot.food)
        if self.food_body is not None:
            pos, quat = _pose(np.asarray(snapshot.T_base_food, dtype=float))
            p.resetBasePositionAndOrientation(self.food_body, pos, quat, physicsClientId=cid)
        t_base_mouth = np.asarray(snapshot.T_base_mouth, dtype=float)
        if not np.array_equal(t_base_mouth, self._t_base_mouth):
            move_head(cid, self.head_bodies, t_base_mouth)
            self._t_base_mouth = t_base_mouth.copy()

    def _camera_image(self, segmentation: bool):
        cam = self.camera
        flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, zbuf, seg = p.getCameraImage(
            cam.width, cam.height, self._view, self._proj, renderer=p.ER_TINY_RENDERER, flags=flags, shadow=0,
            lightDirection=list(LIGHT_DIRECTION), lightColor=[1.0, 1.0, 1.0], lightAmbientCoeff=LIGHT_AMBIENT,
            lightDiffuseCoeff=LIGHT_DIFFUSE, lightSpecularCoeff=LIGHT_SPECULAR, physicsClientId=self.client)
        rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)[..., :3])
        depth = cam.depth_from_buffer(zbuf)
        return rgb, depth, seg

    def render(self, snapshot: SceneSnapshot) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 [m]) of the scene in ``snapshot``."""
        self.update(snapshot)
        rgb, depth, _ = self._camera_image(False)
        return rgb, depth

    def render_labelled(self, snapshot: SceneSnapshot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb, depth, labels (H, W) uint8 with the LABEL_* values): a ground-truth segmentation."""
        self.update(snapshot)
        rgb, depth, seg = self._camera_image(True)
        seg = np.asarray(seg, dtype=np.int64).reshape(depth.shape)
        ids = {b: LABEL_ROBOT for b in self.link_bodies}
        ids[self.fork_body] = LABEL_FORK
        ids.update({b: LABEL_PERSON for b in self.head_bodies})
        if self.food_body is not None:
            ids[self.food_body] = LABEL_FOOD
        lut = np.zeros(max(max(ids), int(seg.max())) + 2, dtype=np.uint8)  # seg: body id, -1 = nothing
        for body, label in ids.items():
            lut[body + 1] = label
        return rgb, depth, lut[seg + 1]


def depth_colour_map(depth: np.ndarray, far: float) -> np.ndarray:
    """A depth image (H, W) [m] as colours (H, W, 3) uint8 RGB (turbo from the nearest pixel, red,
    to the farthest, blue); pixels at the far plane ``far`` [m] (nothing seen) are black."""
    import matplotlib

    d = np.asarray(depth, dtype=float)
    seen = d < far * (1.0 - 1e-6)
    lo, hi = (float(d[seen].min()), float(d[seen].max())) if seen.any() else (0.0, far)
    t = np.clip((d - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
    rgb = (matplotlib.colormaps["turbo_r"](t)[..., :3] * 255).astype(np.uint8)
    rgb[~seen] = 0
    return rgb
