"""Food segmentation in one RGB-D frame (paper Appendix C, food perception): HSV and depth filtering.

The food on the fork is found by its colour and by where it must be: each food type has HSV
ranges (``config/food_colours.yaml``, :func:`load_food_colours`), and only pixels within a depth
window around the fork tip and inside a disc around the tip's image count (the person's face,
often the same hue as a carrot or a melon, is 5-15 cm behind the fork).  The colour class with
the most pixels names the food; its mask is cleaned by a morphological opening and keeps the
connected blobs of at least a tenth of the largest (OpenCV): the tines in front of the food may
cut its image in two.

The segmenter is one replaceable function of the :data:`Segmenter` type: a learned model can
take the place of :func:`segment_food_hsv` without touching the point clouds or the fit.

Images: rgb (H, W, 3) uint8 RGB; depth (H, W) float32 [m] along the optical axis, registered to
the colour image, NaN or 0 where unknown.  HSV in OpenCV's units: H in [0, 180), S and V in
[0, 255].  Units: m, px.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
import yaml

MAX_IMAGE_SIDE = 8192  # [px] far beyond any colour stream


@dataclass(frozen=True)
class HsvRange:
    """One box in HSV space: lower and upper (3,) inclusive, OpenCV units (H [0, 179], S, V [0, 255])."""

    lower: tuple[int, int, int]
    upper: tuple[int, int, int]

    def __post_init__(self):
        for name in ("lower", "upper"):
            v = getattr(self, name)
            if len(v) != 3 or not all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in v):
                raise ValueError(f"{name}: need three integers (H, S, V), got {v!r}")
            if not (0 <= v[0] <= 179 and 0 <= v[1] <= 255 and 0 <= v[2] <= 255):
                raise ValueError(f"{name}: H must be in [0, 179], S and V in [0, 255], got {list(v)}")
            object.__setattr__(self, name, tuple(int(x) for x in v))
        if any(lo > hi for lo, hi in zip(self.lower, self.upper)):
            raise ValueError(f"lower {list(self.lower)} exceeds upper {list(self.upper)}: split a hue range that "
                             "wraps past 179 into two ranges")


@dataclass(frozen=True)
class SegmentationWindow:
    """Where the food can be in this frame: the fork tip's pixel (u, v) [px] and depth [m] (its
    Z in the optical frame), the depth window around it [m] and the radius of the disc around the
    tip's pixel [px] (the food's reach from the tips, seen at that depth)."""

    tip_px: tuple[float, float]
    tip_depth: float
    depth_before: float = 0.06  # [m] nearer than the tip
    depth_after: float = 0.06   # [m] farther than the tip
    radius_px: float = 120.0

    def __post_init__(self):
        vals = (*self.tip_px, self.tip_depth, self.depth_before, self.depth_after, self.radius_px)
        if not all(isinstance(v, (int, float, np.floating)) and math.isfinite(v) for v in vals):
            raise ValueError(f"SegmentationWindow: every value must be a finite number, got {vals}")
        if self.tip_depth <= 0.0:
            raise ValueError(f"tip_depth: the fork tip must be in front of the camera, got {self.tip_depth:.3f} m")
        if self.depth_before < 0 or self.depth_after <= 0 or self.radius_px <= 0:
            raise ValueError("SegmentationWindow: depth_before >= 0, depth_after > 0 and radius_px > 0 are needed")


@dataclass(frozen=True)
class Segmentation:
    """The food's mask (H, W) bool, its type (the colour class with the most pixels; "" when none
    had any), the pixel count of every class inside the window, and ``reason`` when empty."""

    mask: np.ndarray
    food_type: str
    counts: dict[str, int] = field(default_factory=dict)
    reason: str = ""

    @property
    def pixels(self) -> int:
        return int(np.count_nonzero(self.mask))


# The default ranges, tuned on the fake hardware's renders (the foods' natural colours under ambient +
# diffuse light: V spans the shading); config/food_colours.yaml is generated from them
# (:func:`food_colours_yaml`).  The person's skin (S 40-90) and the steel fork (S < 20) fall outside.
DEFAULT_FOOD_COLOURS: dict[str, tuple[HsvRange, ...]] = {
    "carrot": (HsvRange((8, 190, 40), (19, 255, 255)),),          # orange: H 13, S 234
    "cantaloupe": (HsvRange((9, 105, 60), (21, 175, 255)),),      # pale orange: H 14, S 135
    "celery": (HsvRange((33, 90, 40), (58, 255, 255)),),          # green: H 45, S 144
    "strawberry": (HsvRange((170, 150, 40), (179, 255, 255)),     # red: H 178, S 235 (the hue wraps)
                   HsvRange((0, 150, 40), (4, 255, 255))),
}

FOOD_COLOURS_HEADER = """\
# Per-food-type colour ranges of food_perception's segmenter (bite_transfer_perception/food_segmentation.py).
# HSV in OpenCV's units: H in [0, 179] (degrees / 2), S and V in [0, 255]; a hue range that wraps past 179 is
# two ranges.  These are the defaults (food_perception's food_colours_file "" uses them), tuned on the fake
# hardware's renders; retune for a real camera and real food from cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV) of the
# food's pixels and pass the file as food_colours_file.  Generated by
#   python -m bite_transfer_perception.nodes.food_perception --print-colours > config/food_colours.yaml
"""


def food_colours_yaml(colours: dict[str, tuple[HsvRange, ...]] | None = None) -> str:
    """config/food_colours.yaml: the ranges (default: DEFAULT_FOOD_COLOURS) as YAML."""
    colours = DEFAULT_FOOD_COLOURS if colours is None else colours
    lines = [FOOD_COLOURS_HEADER.rstrip("\n")]
    for food_type, ranges in colours.items():
        lines.append(f"{food_type}:")
        lines += [f"  - {{lower: {list(r.lower)}, upper: {list(r.upper)}}}" for r in ranges]
    return "\n".join(lines) + "\n"


Segmenter = Callable[[np.ndarray, np.ndarray, SegmentationWindow], Segmentation]
"""(rgb, depth, window) -> Segmentation: the food segmenter's type (HSV here; a learned model fits)."""


def load_food_colours(path: str) -> dict[str, tuple[HsvRange, ...]]:
    """The per-food-type HSV ranges of a YAML file ``{food_type: [{lower: [H, S, V], upper: [...]}, ...]}``;
    ValueError naming the entry for anything malformed."""
    try:
        with open(path) as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        raise ValueError(f"food colours: cannot read {path!r} ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"food colours: {path!r} is not valid YAML ({exc})") from None
    return parse_food_colours(data, path)


def parse_food_colours(data, source: str = "food colours") -> dict[str, tuple[HsvRange, ...]]:
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{source}: need a mapping food_type -> list of HSV ranges")
    out = {}
    for food_type, ranges in data.items():
        if not isinstance(ranges, list) or not ranges:
            raise ValueError(f"{source}: {food_type}: need a non-empty list of {{lower, upper}} ranges")
        items = []
        for k, r in enumerate(ranges):
            if not isinstance(r, dict) or set(r) != {"lower", "upper"}:
                raise ValueError(f"{source}: {food_type}[{k}]: need exactly the keys lower and upper")
            try:
                items.append(HsvRange(tuple(r["lower"]), tuple(r["upper"])))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{source}: {food_type}[{k}].{exc}") from None
        out[str(food_type)] = tuple(items)
    return out


def check_images(rgb, depth) -> tuple[np.ndarray, np.ndarray]:
    """rgb (H, W, 3) uint8 and depth (H, W) float32 of one size; ValueError naming the problem."""
    rgb = np.asarray(rgb)
    depth = np.asarray(depth)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb: need an (H, W, 3) uint8 image, got {rgb.shape} {rgb.dtype}")
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"depth: shape {depth.shape} differs from the colour image's {rgb.shape[:2]} "
                         "(the depth must be registered to colour)")
    if not 1 <= max(rgb.shape[:2]) <= MAX_IMAGE_SIDE or min(rgb.shape[:2]) < 1:
        raise ValueError(f"rgb: {rgb.shape[1]}x{rgb.shape[0]} px is not a camera image size")
    return rgb, depth.astype(np.float32, copy=False)


def segment_food_hsv(rgb, depth, window: SegmentationWindow, colours: dict[str, tuple[HsvRange, ...]],
                     open_px: int = 1, min_blob_px: int = 20) -> Segmentation:
    """The food's mask by colour (every class of ``colours``) inside the window (see the module
    docstring); ``open_px``: radius of the opening that removes specks (0: none); blobs smaller
    than ``min_blob_px`` are dropped."""
    rgb, depth = check_images(rgb, depth)
    h, w = depth.shape
    with np.errstate(invalid="ignore"):
        near = window.tip_depth - window.depth_before
        far = window.tip_depth + window.depth_after
        in_depth = np.isfinite(depth) & (depth > max(near, 1e-3)) & (depth < far)
    roi = np.zeros((h, w), np.uint8)
    cv2.circle(roi, (int(round(window.tip_px[0])), int(round(window.tip_px[1]))),
               int(math.ceil(window.radius_px)), 255, thickness=-1)
    allowed = in_depth & (roi > 0)
    if not allowed.any():
        return Segmentation(np.zeros((h, w), bool), "", {},
                            f"no valid depth within [{near:.3f}, {far:.3f}] m around the fork tip at pixel "
                            f"({window.tip_px[0]:.0f}, {window.tip_px[1]:.0f})")
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    counts, masks = {}, {}
    for food_type, ranges in colours.items():
        m = np.zeros((h, w), np.uint8)
        for r in ranges:
            m |= cv2.inRange(hsv, np.array(r.lower, np.uint8), np.array(r.upper, np.uint8))
        m &= allowed.astype(np.uint8) * 255
        masks[food_type] = m
        counts[food_type] = int(np.count_nonzero(m))
    best = max(counts, key=counts.get) if counts else ""
    if not best or counts[best] == 0:
        return Segmentation(np.zeros((h, w), bool), "", counts, "no pixel of any food colour near the fork tip")
    m = masks[best]
    if open_px > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * open_px + 1, 2 * open_px + 1))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, kernel)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 1:
        return Segmentation(np.zeros((h, w), bool), best, counts, f"the {best} pixels were only specks")
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = 1 + np.flatnonzero(areas >= max(min_blob_px, 0.1 * areas.max()))
    if keep.size == 0:
        return Segmentation(np.zeros((h, w), bool), best, counts, f"the {best} pixels were only specks")
    return Segmentation(np.isin(labels, keep), best, counts)
