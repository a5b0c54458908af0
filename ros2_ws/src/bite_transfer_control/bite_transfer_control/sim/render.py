"""The fake hardware's RGB-D camera images in a child process, and a CLI that renders the scene.

``scene_render.SceneRenderer`` draws the scene (the Panda, the fork, the food, the person's photo
face; see there) with PyBullet's TinyRenderer in the calling process; its names are re-exported
here.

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

from bite_transfer_control.sim.camera import DEFAULT_CAMERA, CameraModel
from bite_transfer_control.sim.scene_render import (  # noqa: F401  (re-exported: the scene's names)
    LABEL_BACKGROUND,
    LABEL_FOOD,
    LABEL_FORK,
    LABEL_PERSON,
    LABEL_ROBOT,
    SceneRenderer,
    default_snapshot,
    default_t_fork_food,
    depth_colour_map,
)
from bite_transfer_control.sim.state import FoodSnapshot, SceneSnapshot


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
