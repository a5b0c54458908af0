"""What the page shows, gathered from the graph (the web_app node feeds it; no rclpy here).

PageState is written by the node's callbacks and read by the server's tasks (a lock between);
:meth:`PageState.snapshot` is the JSON the page receives a few times a second, the camera frame
(JPEG bytes) goes separately as a binary message.  Units on the page: N, s, cm^3.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

STAGES = ("calibrate", "perceive", "mouth", "plan", "execute", "bite", "back_out", "done")
FORCE_POINTS = 1000  # at most this many force samples per snapshot (10 s at 100 Hz)


def project(points_base: np.ndarray, K: np.ndarray, T_base_camera: np.ndarray) -> np.ndarray:
    """(n, 2) pixels of (n, 3) points in base, through the pinhole K of the camera at T_base_camera
    (its optical frame: +z forward); NaN for a point behind the camera."""
    pts = np.asarray(points_base, float).reshape(-1, 3)
    T = np.linalg.inv(T_base_camera)
    pc = pts @ T[:3, :3].T + T[:3, 3]
    uv = np.full((len(pts), 2), np.nan)
    front = pc[:, 2] > 1e-3
    h = pc[front] @ np.asarray(K, float).T
    uv[front] = h[:, :2] / h[:, 2:3]
    return uv


def mouth_overlay(T_base_mouth: np.ndarray, width: float, height: float, K, T_base_camera) -> dict | None:
    """The mouth's ellipse on the image: centre and the two axis end points [px]."""
    c, ax, ay = T_base_mouth[:3, 3], T_base_mouth[:3, 0], T_base_mouth[:3, 1]
    uv = project(np.array([c, c + ax * width / 2, c + ay * height / 2]), K, T_base_camera)
    if not np.all(np.isfinite(uv)):
        return None
    return {"u": float(uv[0, 0]), "v": float(uv[0, 1]), "rx": float(np.linalg.norm(uv[1] - uv[0])),
            "ry": float(np.linalg.norm(uv[2] - uv[0]))}


def food_overlay(points_base: np.ndarray, K, T_base_camera) -> dict | None:
    """The food's outline on the image: the bounding box of its projected vertices [px]."""
    uv = project(points_base, K, T_base_camera)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if not len(uv):
        return None
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    return {"u0": float(lo[0]), "v0": float(lo[1]), "u1": float(hi[0]), "v1": float(hi[1])}


@dataclass
class Frame:
    jpeg: bytes
    seq: int
    width: int
    height: int
    t: float  # [s] monotonic arrival


class PageState:
    """The page's state; every method may be called from any thread."""

    def __init__(self, dead_band: float, hard_limit: float, force_window: float = 10.0):
        self.lock = threading.Lock()
        self.dead_band, self.hard_limit, self.force_window = float(dead_band), float(hard_limit), float(force_window)
        self.forces: deque = deque()  # (monotonic t, |F| [N])
        self.feed = {"active": False, "stage": "", "detail": "", "bite_index": 0, "bites": 0,
                     "remaining_cm3": None, "initial_cm3": None, "status": "", "message": ""}
        self.plan: dict | None = None
        self.watchdog = {"level": "UNKNOWN", "message": "no /watchdog/status yet", "t": None}
        self.frame: Frame | None = None
        self.overlay: dict = {}
        self.events: deque = deque(maxlen=8)  # (wall time, text) of command results
        self.twist = {"speed": 0.0, "t": None}
        self.food_choice = False  # whether the page may choose the food (a food service is there)
        self.viewers = 0  # pages connected (the node makes camera JPEGs only while one is)
        self._finished: deque = deque(maxlen=64)  # goal ids whose result came (their late feedback is stale)
        self._serial = 0  # feeds started (start_feed): which feed runs, for the page that started it

    # ---- writers (the node)
    def add_force(self, t: float, magnitude: float) -> None:
        with self.lock:
            if math.isfinite(magnitude):
                self.forces.append((t, float(magnitude)))
            while self.forces and self.forces[0][0] < t - self.force_window:
                self.forces.popleft()

    def set_feedback(self, stage: str, detail: str, bite_index: int, remaining: float, goal: bytes = b"") -> None:
        """A /feed feedback of goal id ``goal``; one of a goal whose result came already is dropped (feedback
        and result travel apart: the cancel's last "back_out" feedback, arriving after the CANCELED result,
        had the page show a feed running for good and its buttons disabled)."""
        with self.lock:
            if goal and goal in self._finished:
                return
            f = self.feed
            f.update(active=stage != "done", stage=stage, detail=detail, bite_index=int(bite_index),
                     remaining_cm3=_cm3(remaining))
            if f["initial_cm3"] is None and f["remaining_cm3"]:
                f["initial_cm3"] = f["remaining_cm3"]
            if stage == "back_out":  # a bite was taken (or tried) when the fork backs out
                f["bites"] = max(f["bites"], int(bite_index))

    def start_feed(self) -> int:
        """A feed was sent: its serial number (1, 2, ...)."""
        with self.lock:
            self._serial += 1
            self.feed.update(active=True, stage="start", detail="goal sent", bite_index=0, bites=0,
                             status="", message="", initial_cm3=None)
            return self._serial

    def set_result(self, status: str, message: str, bites: int, remaining: float, initial: float,
                   goal: bytes = b"") -> None:
        with self.lock:
            if goal:
                self._finished.append(goal)
            self.feed.update(active=False, status=status, message=message, bites=int(bites),
                             remaining_cm3=_cm3(remaining), initial_cm3=_cm3(initial))

    def set_plan(self, method: str, comfort: float, efficiency: float, distance: float, total: float,
                 planning_time: float) -> None:
        with self.lock:
            self.plan = {"method": method, "comfort": _num(comfort), "efficiency": _num(efficiency),
                         "distance": _num(distance), "total": _num(total), "planning_time": _num(planning_time)}

    def set_watchdog(self, level: str, message: str, t: float) -> None:
        with self.lock:
            self.watchdog = {"level": level, "message": message, "t": t}

    def set_frame(self, jpeg: bytes, width: int, height: int, overlay: dict, t: float) -> None:
        with self.lock:
            seq = self.frame.seq + 1 if self.frame else 1
            self.frame, self.overlay = Frame(jpeg, seq, width, height, t), overlay

    def set_twist(self, speed: float, t: float) -> None:
        with self.lock:
            self.twist = {"speed": float(speed), "t": t}

    def event(self, text: str) -> None:
        with self.lock:
            self.events.append((time.time(), text))

    def set_food_choice(self, available: bool) -> None:
        with self.lock:
            self.food_choice = bool(available)

    def viewer(self, delta: int) -> None:
        with self.lock:
            self.viewers = max(0, self.viewers + delta)

    # ---- readers (the server)
    def feed_now(self) -> tuple[int, bool]:
        """(the serial of the last feed started, whether a feed runs)."""
        with self.lock:
            return self._serial, bool(self.feed["active"])

    def latest_frame(self) -> Frame | None:
        with self.lock:
            return self.frame

    def snapshot(self, now: float | None = None) -> dict:
        """The JSON-ready state: times relative to ``now`` (monotonic) [s]."""
        now = time.monotonic() if now is None else now
        with self.lock:
            forces = list(self.forces)[-FORCE_POINTS:]
            wd = dict(self.watchdog)
            frame = self.frame
            out = {"feed": dict(self.feed), "plan": None if self.plan is None else dict(self.plan),
                   "force": {"dead_band": self.dead_band, "hard_limit": self.hard_limit, "window": self.force_window},
                   "watchdog": {"level": wd["level"], "message": wd["message"],
                                "age": None if wd["t"] is None else round(now - wd["t"], 3)},
                   "camera": None if frame is None else {"seq": frame.seq, "width": frame.width,
                                                          "height": frame.height, "age": round(now - frame.t, 3),
                                                          **self.overlay},
                   "arm": {"speed": self.twist["speed"],
                           "age": None if self.twist["t"] is None else round(now - self.twist["t"], 3)},
                   "food_choice": self.food_choice,
                   "events": [{"t": t, "text": text} for t, text in self.events]}
        # (the plot's points outside the lock: the node's writers wait on it)
        out["force"]["t"] = [round(t - now, 3) for t, _ in forces]
        out["force"]["f"] = [round(f, 4) for _, f in forces]
        return out


def _cm3(volume_m3: float) -> float | None:
    return round(volume_m3 * 1e6, 3) if math.isfinite(volume_m3) and volume_m3 >= 0 else None


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
