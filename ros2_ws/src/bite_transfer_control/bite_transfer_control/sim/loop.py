"""The fake hardware's physics loop (node-free): one thread owns the :class:`SimWorld` and
steps it at a fixed rate, paced to real time (or faster), and hands every reading to a sink.

* **Clock.** Step k is at sim time k dt.  Every stamp comes from one clock:
  ``stamp = origin + k dt`` with origin 0 under ``use_sim_time`` (the sink also gets the
  ``/clock`` ticks) and the wall-clock time at start otherwise.  When the loop falls behind
  real time by more than ``MAX_LAG`` it re-anchors (origin moves by the lost time, counted
  as an overrun) so that stamps stay on the wall clock.  The loop is paced by the monotonic clock;
  when the wall clock steps against it by more than ``MAX_LAG`` (NTP, a VM paused and resumed:
  once here the wall clock moved 13 s, every stamp was then 13 s old and every command 13 s
  ahead of the loop, dropped as stale), origin follows the step (counted as a clock step).
* **Commands.** :meth:`SimLoop.command` (any thread) accepts a fork_tip twist (6,) with its
  stamp and frame.  A twist that is not finite, whose stamp is more than ``command_timeout``
  away from the loop's clock (stale, or from a clock that does not match), or in a frame
  other than base is dropped and counted, never obeyed.  With no accepted command for
  ``command_timeout`` the arm stops.
* **Schedule.** F/T every ``physics_rate / ft_rate`` steps; joint states and fork pose every
  ``physics_rate / state_rate``; mouth ground truth at ``mouth_rate``; a camera snapshot at
  ``camera_rate`` (rendered elsewhere: the sink must not block); diagnostics at 1 Hz.
* **Faults** (:class:`Faults`, swapped at run time): stop the F/T stream, freeze its values,
  add a one-shot force spike, publish NaN, delay the messages, drop camera frames, jerk the
  head by an offset, hide the mouth (the ground truth then says "not detected").
* **Calls.** :meth:`SimLoop.call` runs a function on the world in the physics thread between
  two steps (reset, a new food or person) and returns its result.
"""

from __future__ import annotations

import collections
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from bite_transfer_core.frames import BASE_FRAMES

from bite_transfer_control.rates import RateMeter
from bite_transfer_control.sim.config import BiteEvent, Faults, Rates
from bite_transfer_control.sim.state import SceneSnapshot
from bite_transfer_control.sim.world import SimWorld

MAX_LAG = 0.05  # [s] behind real time by more than this: re-anchor the clock (an overrun)


class Sink(Protocol):
    """Where the loop's readings go (the node publishes them). Called from the physics thread."""

    def ft(self, stamp: float, force: np.ndarray, torque: np.ndarray) -> None: ...
    def state(self, stamp: float, world: SimWorld) -> None: ...
    def mouth(self, stamp: float, world: SimWorld, detected: bool) -> None: ...
    def food(self, stamp: float, world: SimWorld) -> None: ...
    def bite(self, stamp: float, event: BiteEvent, world: SimWorld) -> None: ...
    def clock(self, stamp: float) -> None: ...
    def camera(self, stamp: float, snapshot: SceneSnapshot) -> None: ...
    def diagnostics(self, stamp: float, counters: dict) -> None: ...
    def stopped(self, stamp: float, reason: str) -> None: ...


@dataclass
class Counters:
    steps: int = 0
    overruns: int = 0
    clock_steps: int = 0  # the wall clock stepped against the monotonic one; the stamps followed
    commands: int = 0
    dropped_nan: int = 0
    dropped_stale: int = 0
    dropped_frame: int = 0
    camera_dropped: int = 0
    bites: int = 0
    contacts: dict = field(default_factory=lambda: {"lips": 0, "mouth": 0, "head": 0})


class SimLoop:
    """Steps a world built by ``make_world`` (in the loop's own thread) at ``rates.physics``."""

    def __init__(self, make_world: Callable[[], SimWorld], rates: Rates, sink: Sink, seed: int = 0,
                 camera_ready: Callable[[], bool] | None = None, closed: Callable[[], bool] | None = None,
                 on_error: Callable[[str], None] = print):
        rates.check()
        self.rates = rates
        self._make_world = make_world
        self._sink = sink
        self._camera_ready = camera_ready or (lambda: True)
        self._closed = closed or (lambda: False)
        self._on_error = on_error
        self.errors = 0
        self.max_lag = 0.0  # [s] the most the loop was behind real time since the last diagnostics
        self.rates_seen = RateMeter()
        self.dt = 1.0 / rates.physics
        self.counters = Counters()
        self.faults = Faults()
        self._prev_spike = 0.0
        self._spike_until = -1.0
        self._frozen = None
        self._delayed: collections.deque = collections.deque()
        self._rng = np.random.default_rng(seed)
        self._cmd = None  # (twist (6,), sim time accepted)
        self._moving = False  # the command in force is a motion (a stop event when it ends)
        self._latencies: list[float] = []  # [s] accepted commands' age at arrival since the last diagnostics
        self._calls: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.now = 0.0  # the stamp of the last step [s]
        self.origin = 0.0
        self._wall_offset = 0.0  # [s] time.time() - time.monotonic() as the loop last saw it
        self.k = 0
        self._thread = threading.Thread(target=self._run, name="fake_hardware_physics", daemon=True)

    # --- lifecycle ----------------------------------------------------------------------
    def start(self, timeout: float = 30.0) -> None:
        self._thread.start()
        if not self._ready.wait(timeout):
            raise RuntimeError("physics: the world was not built in time")
        if self._error is not None:
            raise RuntimeError(f"physics: {self._error}") from self._error

    def request_stop(self) -> None:
        """Ask the loop to end after the current step (returns at once)."""
        self._stop.set()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # --- from other threads -------------------------------------------------------------
    def command(self, twist, stamp: float, frame_id: str) -> str | None:
        """Offer a fork_tip twist (6,) [m/s, rad/s] stamped ``stamp`` [s] in ``frame_id``; the
        reason when it is dropped (None: accepted)."""
        c = self.counters
        tw = np.asarray(twist, dtype=float)
        if tw.shape != (6,) or not np.all(np.isfinite(tw)):
            c.dropped_nan += 1
            return "not finite"
        if frame_id not in BASE_FRAMES:
            c.dropped_frame += 1
            return f"frame '{frame_id}' is not base"
        # against the clock now: on the wall clock, the time itself (after a stall the physics
        # thread may not have moved self.now on yet); under sim time, the last step's stamp
        age = (self.now if self.rates.use_sim_time else time.time()) - stamp
        if abs(age) > self.rates.command_timeout:
            c.dropped_stale += 1
            return f"stamp {age * 1e3:+.0f} ms from the clock (limit {self.rates.command_timeout * 1e3:.0f} ms)"
        self._cmd = (tw, self.k * self.dt)
        c.commands += 1
        self.rates_seen.tick("cmd_twist")
        if len(self._latencies) < 100000:
            self._latencies.append(age)
        if np.any(tw):
            self._moving = True
        elif self._moving:  # the first zero twist after a motion: when the arm was told to stop
            self._moving = False
            self._sink.stopped(time.time() if not self.rates.use_sim_time else self.now, "zero command")
        return None

    def call(self, fn: Callable[[SimWorld], object], timeout: float = 5.0):
        """Run fn(world) in the physics thread between two steps; its result (or its exception)."""
        if not self._thread.is_alive():
            raise RuntimeError("physics: the loop is not running")
        done = threading.Event()
        box: dict = {}
        self._calls.put((fn, box, done))
        if not done.wait(timeout):
            raise TimeoutError(f"physics: no answer within {timeout:g} s")
        if "error" in box:
            raise box["error"]
        return box["result"]

    def set_faults(self, faults: Faults) -> None:
        self.faults = faults

    # --- the loop -----------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self.world = self._make_world()
        except BaseException as exc:  # reported by start()
            self._error = exc
            self._ready.set()
            return
        r = self.rates
        every = {name: r.every(getattr(r, name)) for name in ("ft", "state", "mouth", "camera", "clock")}
        every["diagnostics"] = r.every(1.0)
        self.now = 0.0 if r.use_sim_time else time.time()
        self._sink.food(self.now, self.world)  # the first publish of a type can take tens of ms
        # the clock's origin and the pacing's start are one instant (else the stamps carry the gap)
        wall0 = time.monotonic()
        self.origin = 0.0 if r.use_sim_time else time.time()
        self._wall_offset = time.time() - wall0  # the wall clock's lead on the monotonic one
        self.now = self.origin
        self._ready.set()
        try:
            while not self._stop.is_set():
                self._serve_calls()
                self.k += 1
                k, t = self.k, self.k * self.dt
                if r.real_time_factor > 0:
                    wall0 = self._pace(wall0, k * self.dt / r.real_time_factor)
                self.now = self.origin + t
                try:
                    self._step(t, k, every)
                except Exception as exc:  # a sink that cannot publish: stop when closing, else go on
                    if self._stop.is_set() or self._closed():
                        return
                    self.errors += 1
                    if self.errors <= 10 or self.errors % 1000 == 0:
                        self._on_error(f"physics step {k}: {type(exc).__name__}: {exc} ({self.errors} errors)")
        finally:
            self.world.close()

    def _pace(self, wall0: float, due: float) -> float:
        mono = time.monotonic()
        lag = mono - wall0 - due
        if not self.rates.use_sim_time:
            stepped = time.time() - mono - self._wall_offset
            if abs(stepped) > MAX_LAG:  # the wall clock stepped: the stamps follow it
                self.counters.clock_steps += 1
                self._wall_offset += stepped
                self.origin += stepped
        self.max_lag = max(self.max_lag, lag)
        if lag < 0:
            time.sleep(-lag)
        elif lag > MAX_LAG:  # re-anchor: the sim lost this time, stamps stay on the wall clock
            self.counters.overruns += 1
            wall0 += lag
            if not self.rates.use_sim_time:
                self.origin += lag
        return wall0

    def _serve_calls(self) -> None:
        while not self._calls.empty():
            fn, box, done = self._calls.get_nowait()
            try:
                box["result"] = fn(self.world)
            except Exception as exc:  # the caller gets it; the loop goes on
                box["error"] = exc
            done.set()

    def _step(self, t: float, k: int, every: dict) -> None:
        w, f, sink, c = self.world, self.faults, self._sink, self.counters
        cmd = self._cmd
        twist = cmd[0] if cmd is not None and t - cmd[1] <= self.rates.command_timeout else None
        if twist is None and self._moving:  # the stream died mid-motion: the timeout stops the arm
            self._moving = False
            sink.stopped(self.now, "command timeout")
        w.head_offset = np.asarray(f.head_jerk, dtype=float)
        # the world senses (contacts, the person, the F/T model) only on the steps that publish F/T
        sense = not every["ft"] or k % every["ft"] == 0
        out = w.step(twist, self.dt, t, sense=sense)
        c.steps += 1
        now = self.now
        if out is not None:
            for contact in out.contacts:
                c.contacts[contact.place] += 1
            if out.bite is not None:
                c.bites += 1
                sink.bite(now, out.bite, w)
                sink.food(now, w)
        if every["clock"] and k % every["clock"] == 0 and self.rates.use_sim_time:
            sink.clock(now)
        if out is not None and every["ft"] and k % every["ft"] == 0:
            self._ft(now, t, out.force, out.torque)
        self._release_delayed()
        if every["state"] and k % every["state"] == 0:
            sink.state(now, w)
            self.rates_seen.tick("joint_states")
        if every["mouth"] and k % every["mouth"] == 0:
            sink.mouth(now, w, not f.mouth_hidden)
        if every["camera"] and k % every["camera"] == 0:
            self._camera(now, t)
        if k % every["diagnostics"] == 0:
            sink.diagnostics(now, self.diagnostics())

    def _ft(self, now: float, t: float, force: np.ndarray, torque: np.ndarray) -> None:
        f = self.faults
        if f.ft_spike != self._prev_spike:
            self._prev_spike = f.ft_spike
            if f.ft_spike != 0.0:
                self._spike_until = t + f.ft_spike_duration
        if t < self._spike_until:
            force = force + np.array([0.0, 0.0, -self._prev_spike])
        if f.ft_freeze:
            if self._frozen is None:
                self._frozen = (force, torque)
            force, torque = self._frozen
        else:
            self._frozen = None
        if f.ft_nan:
            force, torque = np.full(3, math.nan), np.full(3, math.nan)
        if f.ft_stop:
            return
        if f.ft_delay > 0:
            self._delayed.append((time.monotonic() + f.ft_delay, now, force, torque))
        else:
            self._release_delayed(flush=True)
            self._sink.ft(now, force, torque)
            self.rates_seen.tick("ft")

    def _release_delayed(self, flush: bool = False) -> None:
        wall = time.monotonic()
        while self._delayed and (flush or self._delayed[0][0] <= wall):
            _, stamp, force, torque = self._delayed.popleft()
            self._sink.ft(stamp, force, torque)
            self.rates_seen.tick("ft")

    def _camera(self, now: float, t: float) -> None:
        if self.rates.real_time_factor == 0:  # lockstep: wait for the previous frame
            while not self._camera_ready() and not self._stop.is_set():
                time.sleep(0.001)
        if self._rng.random() < self.faults.camera_drop:
            self.counters.camera_dropped += 1
            return
        self._sink.camera(now, self.world.snapshot(t))

    def diagnostics(self) -> dict:
        c = self.counters
        lag, self.max_lag = self.max_lag, 0.0
        latencies, self._latencies = np.asarray(self._latencies), []
        # a command's age at arrival: for the admittance's, stamped with the F/T sample they answer,
        # the latency from the sensor sample to the command the hardware gets
        age = {"cmd_twist age median [ms]": round(float(np.median(latencies)) * 1e3, 2),
               "cmd_twist age p99 [ms]": round(float(np.percentile(latencies, 99)) * 1e3, 2)} if len(latencies) else {}
        return {**self.rates_seen.report(), **age, "steps": c.steps, "overruns": c.overruns,
                "max lag [ms]": round(lag * 1e3, 1),
                "commands accepted": c.commands,
                "commands dropped (not finite)": c.dropped_nan, "commands dropped (stale)": c.dropped_stale,
                "commands dropped (frame)": c.dropped_frame, "camera frames dropped (fault)": c.camera_dropped,
                "bites": c.bites, "contact steps (lips)": c.contacts["lips"],
                "contact steps (mouth)": c.contacts["mouth"], "contact steps (head)": c.contacts["head"]}
