"""The fake hardware's RGB-D camera images: PyBullet's TinyRenderer, in a child process.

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
23-30 ms at 640x480 on this machine, this scene), which would stall the fake hardware's physics and
executor threads.  ``RenderProcess`` therefore runs a ``SceneRenderer`` in a child process,
started with the multiprocessing "spawn" context (the parent is an rclpy process: it is never
forked).  Requests go over a pipe and stay small: the joints, two poses and the food's key; the
food mesh only when its version changes.  The images come back through shared memory (one
block, allocated at start), so a 640x480 frame costs the parent about 1 ms beyond the render
(pickling the two images through the pipe instead took about 6 ms here).  A dead child is
reported at once (RuntimeError), a slow one after ``timeout`` (TimeoutError; its late reply is
discarded at the next call); ``restart()`` starts a fresh one.

CLI (renders the default scene, prints timings):

    python -m bite_transfer_control.sim.render --out scene.png [--width 640 --height 480]

Units: m, px, s.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import signal
import statistics
import sys
import time
import traceback
from multiprocessing import connection, shared_memory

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


# --- the child process --------------------------------------------------------------------
def _child_main(conn, camera: CameraModel, shm_name: str) -> None:
    """The render process: build a SceneRenderer, then serve ("render", ...) requests until
    ("close",) or the parent's end of the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; the pipe ends us
    shm = shared_memory.SharedMemory(name=shm_name)
    try:
        depth_out, rgb_out = _image_views(shm.buf, camera)
        try:
            renderer = SceneRenderer(camera)
        except Exception:
            conn.send(("error", -1, traceback.format_exc()))
            return
        conn.send(("ready", os.getpid()))
        food: FoodSnapshot | None = None
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break  # the parent is gone
            if msg[0] == "close":
                break
            _, seq, stamp, q, t_base_food, t_base_mouth, food_key, food_mesh, mouth = msg
            try:
                if food_key is None:
                    food = None
                elif food_mesh is not None:
                    food = FoodSnapshot(food_type=food_key[0], vertices=food_mesh[0], faces=food_mesh[1],
                                        version=food_key[1])
                elif food is None or (food.food_type, food.version) != tuple(food_key[:2]):
                    raise RuntimeError(f"render process: no mesh for food {food_key}")
                snap = SceneSnapshot(stamp=stamp, q=q, T_base_food=t_base_food, food=food, T_base_mouth=t_base_mouth,
                                     mouth_width=mouth[0], mouth_height=mouth[1], mouth_depth=mouth[2])
                t0 = time.perf_counter()
                rgb, depth = renderer.render(snap)
                dt = time.perf_counter() - t0
                depth_out[...] = depth
                rgb_out[...] = rgb
                conn.send(("ok", seq, dt))
            except Exception:
                conn.send(("error", seq, traceback.format_exc()))
        renderer.close()
    finally:
        del depth_out, rgb_out  # release the views before closing the block
        shm.close()


def _image_views(buf, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """(depth (H, W) float32, rgb (H, W, 3) uint8) views of the shared block."""
    h, w = camera.height, camera.width
    depth = np.ndarray((h, w), dtype=np.float32, buffer=buf, offset=0)
    rgb = np.ndarray((h, w, 3), dtype=np.uint8, buffer=buf, offset=4 * h * w)
    return depth, rgb


class RenderProcess:
    """A SceneRenderer in a child process ("spawn"), images through shared memory.

    ``render(snapshot, timeout)`` -> (rgb (H, W, 3) uint8, depth (H, W) float32 [m]), the same
    images as ``SceneRenderer.render``.  Raises TimeoutError when no image came within ``timeout``
    [s] (the child keeps going; its late reply is dropped by the next call), RuntimeError when the
    child died or failed (call ``restart()``) or when closed.  ``last_render_s``: the child's own
    render time of the last image [s].  Use as a context manager or call ``close()``.

    "spawn" starts a fresh interpreter that imports the parent's main module (as ``__mp_main__``):
    a script that creates a RenderProcess needs the ``if __name__ == "__main__":`` guard (console
    scripts and ``python -m`` have it), and a script fed on stdin cannot start one.
    """

    def __init__(self, camera: CameraModel = DEFAULT_CAMERA, start: bool = True, startup_timeout: float = 60.0):
        if not isinstance(camera, CameraModel):
            raise TypeError(f"RenderProcess: camera must be a CameraModel, got {type(camera).__name__}")
        self.camera = camera
        self.startup_timeout = float(startup_timeout)
        self._proc = None
        self._conn = None
        self._shm: shared_memory.SharedMemory | None = None
        self._views = None
        self._seq = 0
        self._pending: int | None = None
        self._sent_food: tuple | None = None
        self.last_render_s = float("nan")
        if start:
            self.start()

    @property
    def pid(self) -> int | None:
        """The child's process id (None when not running)."""
        return None if self._proc is None else self._proc.pid

    def is_alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def start(self) -> None:
        """Start the child (no-op when running); waits until its scene is built."""
        if self._proc is not None:
            return
        ctx = mp.get_context("spawn")
        h, w = self.camera.height, self.camera.width
        self._shm = shared_memory.SharedMemory(create=True, size=7 * h * w)
        self._views = _image_views(self._shm.buf, self.camera)
        parent, child = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=_child_main, args=(child, self.camera, self._shm.name), daemon=True,
                           name="bite-transfer-render")
        try:
            proc.start()
        except BaseException:
            self._release()
            raise
        child.close()  # only the child holds its end now: its death closes the pipe
        self._proc, self._conn = proc, parent
        self._pending, self._sent_food, self._seq = None, None, 0
        try:
            msg = self._recv(self.startup_timeout, "start")
        except BaseException:
            self.close()
            raise
        if msg[0] != "ready":
            self.close()
            raise RuntimeError(f"render process failed to start:\n{msg[2]}")

    def restart(self) -> None:
        """Stop the child (if any) and start a fresh one."""
        self.close()
        self.start()

    def _recv(self, timeout: float, what: str):
        """The next message within ``timeout`` [s]; TimeoutError, or RuntimeError if the child died."""
        ready = connection.wait([self._conn, self._proc.sentinel], timeout)
        if self._conn in ready:
            try:
                return self._conn.recv()
            except (EOFError, OSError):
                pass
        elif not ready:
            raise TimeoutError(f"render process (pid {self._proc.pid}): no reply to {what} within {timeout:.3g} s")
        self._proc.join(1.0)
        hint = "its stderr says why" if what == "start" else "call restart()"
        raise RuntimeError(f"render process (pid {self._proc.pid}) died (exit code {self._proc.exitcode}) "
                           f"during {what}; {hint}")

    def render(self, snapshot: SceneSnapshot, timeout: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 [m]) of ``snapshot``, rendered in the child."""
        if self._proc is None:
            raise RuntimeError("render process: not running (closed); call start()")
        if self._proc.exitcode is not None:
            raise RuntimeError(f"render process (pid {self._proc.pid}) died (exit code {self._proc.exitcode}); "
                               "call restart()")
        deadline = time.monotonic() + float(timeout)
        while self._pending is not None:  # a late reply of a timed-out request
            msg = self._recv(max(0.0, deadline - time.monotonic()), "an earlier, timed-out render")
            if msg[1] == self._pending:
                self._pending = None
        food = snapshot.food
        food_key = None if food is None else (food.food_type, int(food.version), len(food.vertices), len(food.faces))
        food_mesh = None
        if food_key is not None and food_key != self._sent_food:
            food_mesh = (np.asarray(food.vertices, dtype=float), np.asarray(food.faces, dtype=np.int64))
        self._seq += 1
        seq = self._seq
        msg = ("render", seq, float(snapshot.stamp), np.asarray(snapshot.q, dtype=float),
               np.asarray(snapshot.T_base_food, dtype=float), np.asarray(snapshot.T_base_mouth, dtype=float),
               food_key, food_mesh, (snapshot.mouth_width, snapshot.mouth_height, snapshot.mouth_depth))
        try:
            self._conn.send(msg)
        except (BrokenPipeError, EOFError, OSError):
            self._proc.join(1.0)
            raise RuntimeError(f"render process (pid {self._proc.pid}) died (exit code {self._proc.exitcode}); "
                               "call restart()") from None
        self._sent_food = food_key
        self._pending = seq
        while True:
            reply = self._recv(max(0.0, deadline - time.monotonic()), "render")
            if reply[1] == seq:
                break
        self._pending = None
        if reply[0] == "error":
            raise RuntimeError(f"render process: the render failed:\n{reply[2]}")
        self.last_render_s = float(reply[2])
        depth, rgb = self._views
        return rgb.copy(), depth.copy()

    def _release(self) -> None:
        self._views = None
        if self._shm is not None:
            try:
                self._shm.close()
                self._shm.unlink()
            except (BufferError, FileNotFoundError):
                pass
            self._shm = None

    def close(self, timeout: float = 2.0) -> None:
        """Stop the child (politely, then by force) and free the shared memory. Idempotent."""
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        self._pending = None
        if proc is not None:
            try:
                conn.send(("close",))
            except (BrokenPipeError, EOFError, OSError):
                pass
            proc.join(timeout)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout)
            conn.close()
            proc.close()
        self._release()

    def __enter__(self) -> RenderProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort at garbage collection
        try:
            self.close()
        except (AttributeError, TypeError, ValueError, OSError):
            pass


# --- CLI ------------------------------------------------------------------------------------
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


def _median_ms(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="scene.png", help="PNG: colour and depth side by side")
    ap.add_argument("--width", type=int, default=None, help="[px] (default 640; with --height: time only this size)")
    ap.add_argument("--height", type=int, default=None, help="[px] (default 480)")
    ap.add_argument("--food", default="carrot", help="food on the fork (carrot, celery, strawberry, cantaloupe)")
    ap.add_argument("--renders", type=int, default=20, help="renders per timing (median)")
    args = ap.parse_args(argv)
    if (args.width is None) != (args.height is None):
        ap.error("give --width and --height together")
    import cv2

    sizes = [(args.width, args.height)] if args.width else [(320, 240), (640, 480)]
    out_size = sizes[-1]
    try:
        cameras = {s: DEFAULT_CAMERA.scaled(*s) for s in sizes}
    except ValueError as exc:
        print(f"render: {exc}", file=sys.stderr)
        return 2
    print(f"render: default scene ({args.food} on the fork at HOME_Q, the person at DEFAULT_T_BASE_MOUTH), "
          f"camera at {np.round(DEFAULT_CAMERA.T_base_camera[:3, 3], 3).tolist()} m", flush=True)
    rows = []
    for size, cam in cameras.items():
        print(f"[{size[0]}x{size[1]}] building the scene in-process ...", flush=True)
        with SceneRenderer(cam) as r:
            snap = default_snapshot(args.food, robot=r.robot)
            rgb, depth = r.render(snap)
            if size == out_size:
                image = np.hstack([rgb, depth_colour_map(depth, cam.far)])
                if not cv2.imwrite(args.out, cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
                    print(f"render: cannot write {args.out}", file=sys.stderr)
                    return 1
                print(f"[{size[0]}x{size[1]}] wrote {args.out} ({image.shape[1]}x{image.shape[0]})", flush=True)
            print(f"[{size[0]}x{size[1]}] timing {args.renders} in-process renders ...", flush=True)
            t_in = _median_ms(lambda snap=snap: r.render(snap), args.renders)
        print(f"[{size[0]}x{size[1]}] starting a RenderProcess (spawn) ...", flush=True)
        t0 = time.perf_counter()
        with RenderProcess(cam) as rp:
            t_start = time.perf_counter() - t0
            rp.render(snap, timeout=30.0)
            child: list[float] = []

            def one(rp=rp, snap=snap, child=child):
                rp.render(snap, timeout=30.0)
                child.append(rp.last_render_s)

            print(f"[{size[0]}x{size[1]}] timing {args.renders} RenderProcess renders ...", flush=True)
            t_rp = _median_ms(one, args.renders)
        rows.append((size, t_in, t_rp, 1e3 * statistics.median(child), t_start))
    print(f"\nmedian of {args.renders} renders (this machine's load changes these by up to 1.5x):")
    print(f"{'size':>9} {'in-process':>11} {'RenderProcess':>14} {'(child render)':>15} {'overhead':>9} {'start':>7}")
    for (w, h), t_in, t_rp, t_child, t_start in rows:
        print(f"{w:>4}x{h:<4} {t_in:>8.1f} ms {t_rp:>11.1f} ms {t_child:>12.1f} ms {t_rp - t_child:>6.2f} ms "
              f"{t_start:>5.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
