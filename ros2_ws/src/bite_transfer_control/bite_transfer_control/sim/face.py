"""The person's head for the fake hardware's camera: a real photograph on a face plane.

A real face-landmark model (the mouth tracker's) must find this face in the simulated camera,
so the front of the head is a real photograph: Grace Hopper's portrait that matplotlib ships
(``mpl-data/sample_data/grace_hopper.jpg``, 512x600 px), cropped around the face, textured on a
flat grid in the face plane z = 0 of the mouth frame (ARCHITECTURE.md "Frames and units": the
mouth model's face plane), its normal along mouth +z.  The photo is scaled to ``FACE_WIDTH``
(0.16 m across the crop; the landmark model's face outline then spans 0.135 m and the outer
eye corners 91 mm, an adult's proportions) and placed so that the photo's mouth centre
``PHOTO_MOUTH_PX`` lies exactly at the mouth frame origin.  Image columns grow along mouth +x
(the viewer's right when facing the person), rows along mouth -y.  The grid has lines through
the mouth (x = 0, y = 0) and cells of about 2 cm.  Outside an ellipse around the face the photo fades into the
head's skin colour (no flag or uniform at the temples).

Behind the face plane: a skin-coloured head box, a dark cap on it (the photo's) and a neck (no
shoulders: they would fill the bottom of the default camera's image and cost TinyRenderer 8 ms
a frame at 640x480).  Every part is posed relative to the mouth frame
(``HEAD_PARTS``: T_mouth_part), so ``move_head`` with a new T_base_mouth moves the whole person.

The OBJ (positions, UVs with ``vt v = 1 - row / H``, normals) and its texture PNG are written
once to a cache folder under ``tempfile.gettempdir()`` named by a hash of the photo and the
parameters (atomic renames: concurrent processes may build it at once).

Units: m, px.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as p
from bite_transfer_core.transforms import matrix_to_quat

# --- the photograph ----------------------------------------------------------------------
PHOTO_NAME = "grace_hopper.jpg"  # matplotlib's sample data
PHOTO_SIZE = (512, 600)          # (W, H) [px] of the photo as matplotlib ships it

# The photo's mouth centre (u = column, v = row) [px, pixel centres at integers] in the full
# 512x600 photo, measured once with mediapipe 0.10.14's FaceMesh (static_image_mode=True,
# refine_landmarks=False) on the whole photo: the midpoint of the inner-lip landmarks 13 and 14,
# (x W, y H) = (268.65, 277.04), minus half a pixel (mediapipe's normalised coordinates span the
# pixel edges).  The inner-lip ring's mean is 1.3 px higher; with refine_landmarks=True or on a
# crop the midpoint moves by up to 3 px = 2 mm on the face.  test_sim_camera.py re-measures it.
PHOTO_MOUTH_PX = (268.15, 276.54)

# The crop that becomes the face: columns [x0, x1), rows [y0, y1) of the photo [px]: below the
# cap's crown to below the chin, temple to temple.
PHOTO_CROP = (158, 104, 378, 364)

FACE_WIDTH = 0.16  # [m] across the crop
FACE_CELL = 0.02   # [m] about: grid cell size of the textured face (TinyRenderer interpolates
                   # textures perspective-correctly; the grid only keeps lines through the mouth)

SKIN_RGBA = (0.86, 0.70, 0.60, 1.0)
CAP_RGBA = (0.06, 0.06, 0.10, 1.0)


def photo_path() -> str:
    """Path of the face photograph (matplotlib's sample data); FileNotFoundError if missing."""
    import matplotlib

    path = os.path.join(matplotlib.get_data_path(), "sample_data", PHOTO_NAME)
    if not os.path.isfile(path):
        try:
            from matplotlib import cbook

            path = str(cbook.get_sample_data(PHOTO_NAME, asfileobj=False))
        except (OSError, ValueError):
            pass
    if not os.path.isfile(path):
        raise FileNotFoundError(f"face photo {PHOTO_NAME!r} not found in matplotlib's sample data "
                                f"({matplotlib.get_data_path()}/sample_data): reinstall matplotlib")
    return path


def load_photo() -> np.ndarray:
    """The full photograph (H, W, 3) uint8 RGB."""
    path = photo_path()
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise OSError(f"{path}: cannot decode the face photo")
    if (bgr.shape[1], bgr.shape[0]) != PHOTO_SIZE:
        raise ValueError(f"{path}: expected a {PHOTO_SIZE[0]}x{PHOTO_SIZE[1]} photo (PHOTO_MOUTH_PX was measured "
                         f"on it), got {bgr.shape[1]}x{bgr.shape[0]}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def face_scale() -> float:
    """Metres per photo pixel on the face plane."""
    return FACE_WIDTH / (PHOTO_CROP[2] - PHOTO_CROP[0])


def face_extent() -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) [m] of the textured face in the mouth frame (z = 0)."""
    x0, y0, x1, y1 = PHOTO_CROP
    s = face_scale()
    mu, mv = PHOTO_MOUTH_PX
    return ((x0 - 0.5 - mu) * s, (x1 - 0.5 - mu) * s, (mv - (y1 - 0.5)) * s, (mv - (y0 - 0.5)) * s)


def photo_to_mouth(u, v) -> np.ndarray:
    """Points (..., 3) [m] in the mouth frame (on the face plane) of photo pixels (u, v) [px]
    of the full photo (pixel centres at integers)."""
    s = face_scale()
    u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
    return np.stack([(u - PHOTO_MOUTH_PX[0]) * s, (PHOTO_MOUTH_PX[1] - v) * s, np.zeros_like(u)], axis=-1)


def face_texture(photo: np.ndarray | None = None) -> np.ndarray:
    """The face texture (h, w, 3) uint8 RGB: the crop, faded into the skin colour outside an
    ellipse around the face."""
    img = load_photo() if photo is None else photo
    x0, y0, x1, y1 = PHOTO_CROP
    crop = img[y0:y1, x0:x1].astype(np.float32)
    h, w = crop.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    # the face ellipse (photo px, around the landmark outline: x 171-357, y 131-333)
    cx, cy, ax, ay = 264.0 - x0, 234.0 - y0, 100.0, 124.0
    r = np.sqrt(((xx - cx) / ax) ** 2 + ((yy - cy) / ay) ** 2)
    alpha = np.clip((1.08 - r) / 0.1, 0.0, 1.0)[..., None]  # 1 inside r = 0.98, 0 beyond 1.08
    skin = np.array(SKIN_RGBA[:3], np.float32) * 255.0
    return np.clip(alpha * crop + (1.0 - alpha) * skin, 0, 255).astype(np.uint8)


def _breaks(lo: float, hi: float) -> np.ndarray:
    """Grid lines from lo to hi (lo < 0 < hi) with one at 0, cells of about FACE_CELL."""
    a = np.linspace(lo, 0.0, max(1, int(np.ceil(-lo / FACE_CELL))) + 1)
    b = np.linspace(0.0, hi, max(1, int(np.ceil(hi / FACE_CELL))) + 1)
    return np.concatenate([a, b[1:]])


def face_obj_text() -> str:
    """The textured face grid as OBJ text (mouth frame, m; ``vt v = 1 - row / H``; normals +z)."""
    x_min, x_max, y_min, y_max = face_extent()
    xs, ys = _breaks(x_min, x_max), _breaks(y_min, y_max)
    s = face_scale()
    x0, y0, x1, y1 = PHOTO_CROP
    w, h = x1 - x0, y1 - y0
    lines = ["# bite_transfer_control.sim.face: the face plane (mouth frame, z = 0)"]
    for y in ys:
        for x in xs:
            lines.append(f"v {x:.6f} {y:.6f} 0.0")
    for y in ys:
        for x in xs:
            col = PHOTO_MOUTH_PX[0] + x / s - x0 + 0.5  # texture coordinates: edges of the crop are 0 and 1
            row = PHOTO_MOUTH_PX[1] - y / s - y0 + 0.5
            lines.append(f"vt {col / w:.6f} {1.0 - row / h:.6f}")
    lines.append("vn 0.0 0.0 1.0")
    n = len(xs)
    for j in range(len(ys) - 1):
        for i in range(n - 1):
            a, b, c, d = j * n + i + 1, j * n + i + 2, (j + 1) * n + i + 2, (j + 1) * n + i + 1
            lines.append(f"f {a}/{a}/1 {b}/{b}/1 {c}/{c}/1")
            lines.append(f"f {a}/{a}/1 {c}/{c}/1 {d}/{d}/1")
    return "\n".join(lines) + "\n"


def _write_atomic(path: str, data: bytes) -> None:
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


def face_assets(cache_dir: str | None = None) -> tuple[str, str]:
    """(OBJ path, texture PNG path) of the face, built on first use in ``cache_dir`` (default: a
    folder under the system temp dir named by a hash of the photo and the face parameters)."""
    photo = photo_path()
    with open(photo, "rb") as fh:
        photo_bytes = fh.read()
    key = hashlib.sha256(photo_bytes + repr((PHOTO_MOUTH_PX, PHOTO_CROP, FACE_WIDTH, FACE_CELL, SKIN_RGBA,
                                             2)).encode()).hexdigest()[:16]
    folder = cache_dir or os.path.join(tempfile.gettempdir(), f"bite_transfer_face_{key}")
    os.makedirs(folder, exist_ok=True)
    obj_path = os.path.join(folder, "face.obj")
    png_path = os.path.join(folder, "face.png")
    if not (os.path.isfile(obj_path) and os.path.isfile(png_path)):
        tex = face_texture(load_photo())
        ok, buf = cv2.imencode(".png", cv2.cvtColor(tex, cv2.COLOR_RGB2BGR))
        if not ok:  # pragma: no cover - defensive
            raise OSError("cannot encode the face texture")
        _write_atomic(png_path, buf.tobytes())
        _write_atomic(obj_path, face_obj_text().encode())
    return obj_path, png_path


# --- the head's parts ----------------------------------------------------------------------
@dataclass(frozen=True)
class HeadPart:
    """One rigid part of the person: ``kind`` 'face' (the textured grid), 'box' (half_extents
    (3,) [m]) or 'cylinder' (radius, length [m] along the part's z); T_mouth_part (4, 4)."""

    name: str
    kind: str
    T_mouth_part: np.ndarray
    rgba: tuple[float, float, float, float]
    half_extents: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0


def _at(x: float, y: float, z: float, rot: np.ndarray | None = None) -> np.ndarray:
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    t[:3, 3] = (x, y, z)
    return t


def head_parts() -> tuple[HeadPart, ...]:
    """The person's parts in the mouth frame (face first)."""
    x_min, x_max, y_min, y_max = face_extent()
    head_h = y_max - y_min + 0.01
    head_d = 0.19
    y_mid = 0.5 * (y_min + y_max)
    along_y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # part z = mouth y
    return (
        HeadPart("face", "face", np.eye(4), (1.0, 1.0, 1.0, 1.0)),
        HeadPart("head", "box", _at(0.5 * (x_min + x_max), y_mid, -0.002 - head_d / 2), SKIN_RGBA,
                 half_extents=(0.5 * (x_max - x_min), head_h / 2, head_d / 2)),
        HeadPart("cap", "box", _at(0.5 * (x_min + x_max), y_max + 0.02, -0.002 - head_d / 2 - 0.005), CAP_RGBA,
                 half_extents=(0.5 * (x_max - x_min) + 0.005, 0.025, head_d / 2 + 0.01)),
        HeadPart("neck", "cylinder", _at(0.0, y_min - 0.05, -0.09, along_y), SKIN_RGBA, radius=0.05, length=0.12),
    )


HEAD_PARTS = head_parts()


def _pose(t: np.ndarray) -> tuple[list[float], list[float]]:
    return t[:3, 3].tolist(), matrix_to_quat(t[:3, :3]).tolist()


def add_head(client: int, T_base_mouth) -> list[int]:
    """Add the person (``HEAD_PARTS``, face first) to the pybullet ``client`` at T_base_mouth
    (4, 4); visual-only bodies (no collision, no mass).  Returns their body ids in HEAD_PARTS order."""
    t_base_mouth = np.asarray(T_base_mouth, dtype=float)
    if t_base_mouth.shape != (4, 4) or not np.all(np.isfinite(t_base_mouth)):
        raise ValueError("add_head: T_base_mouth must be a finite (4, 4) transform")
    bodies = []
    for part in HEAD_PARTS:
        if part.kind == "face":
            obj_path, png_path = face_assets()
            vis = p.createVisualShape(p.GEOM_MESH, fileName=obj_path, meshScale=[1.0, 1.0, 1.0],
                                      rgbaColor=list(part.rgba), specularColor=[0.0, 0.0, 0.0],
                                      physicsClientId=client)
        elif part.kind == "box":
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(part.half_extents), rgbaColor=list(part.rgba),
                                      specularColor=[0.0, 0.0, 0.0], physicsClientId=client)
        else:
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=part.radius, length=part.length,
                                      rgbaColor=list(part.rgba), specularColor=[0.0, 0.0, 0.0],
                                      physicsClientId=client)
        pos, quat = _pose(t_base_mouth @ part.T_mouth_part)
        body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=vis,
                                 basePosition=pos, baseOrientation=quat, physicsClientId=client)
        if part.kind == "face":
            tex = p.loadTexture(png_path, physicsClientId=client)
            p.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1.0, 1.0, 1.0, 1.0], physicsClientId=client)
        bodies.append(body)
    return bodies


def move_head(client: int, bodies: list[int], T_base_mouth) -> None:
    """Re-pose the person's ``bodies`` (from ``add_head``) at T_base_mouth (4, 4)."""
    t_base_mouth = np.asarray(T_base_mouth, dtype=float)
    if t_base_mouth.shape != (4, 4) or not np.all(np.isfinite(t_base_mouth)):
        raise ValueError("move_head: T_base_mouth must be a finite (4, 4) transform")
    if len(bodies) != len(HEAD_PARTS):
        raise ValueError(f"move_head: expected {len(HEAD_PARTS)} bodies (from add_head), got {len(bodies)}")
    for body, part in zip(bodies, HEAD_PARTS):
        pos, quat = _pose(t_base_mouth @ part.T_mouth_part)
        p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=client)
