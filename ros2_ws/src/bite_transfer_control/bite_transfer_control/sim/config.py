"""The fake hardware's configuration and results (node-free, no PyBullet): what the node's
parameters become (:class:`Rates`, :class:`WorldParams`, :class:`Person`, :class:`Faults`) and
what a step reports (:class:`Contact`, :class:`BiteEvent`, :class:`StepOutput`).  The models
behind them are in world.py and loop.py.  Units: m, rad, s, N, N m, kg, m^3, Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from bite_transfer_core.geometry.mouth import MouthModel


@dataclass(frozen=True)
class WorldParams:
    """Limits and models of the simulated hardware (units in the comments)."""

    max_linear_speed: float = 0.25    # [m/s] commanded fork_tip speed is clamped to this
    max_angular_speed: float = 1.0    # [rad/s]
    max_joint_speed: float = 1.5      # [rad/s]
    fork_mass: float = 0.05           # [kg] fork + mount beyond the sensor
    fork_com: tuple = (0.0, 0.004, 0.07)  # [m] its centre of mass in the sensor frame
    food_density: float = 1000.0      # [kg/m^3]
    force_bias: tuple = (0.35, -0.20, 0.55)       # [N]
    torque_bias: tuple = (0.012, -0.008, 0.004)   # [N m]
    force_noise: float = 0.02         # [N] standard deviation per axis
    torque_noise: float = 0.0005      # [N m]
    contact_stiffness: float = 400.0  # [N/m] the person's face, lips and mouth
    lip_width: float = 0.012          # [m] the band around the mouth's rim that counts as lips
    bite_depth: float = 0.005         # [m] food this far past the face plane, in the opening, can be bitten
    bite_dwell: float = 0.5           # [s] the fork still this long before the person bites
    still_speed: float = 0.005        # [m/s] "still": fork_tip speed below this ...
    still_rate: float = 0.05          # [rad/s] ... and its angular speed below this
    pull_force: float = 1.5           # [N] the bite's pull on the food, into the mouth
    pull_duration: float = 0.3        # [s]
    min_bite_volume: float = 1e-8     # [m^3] a bite that would take less is no bite


@dataclass(frozen=True)
class Person:
    """The person: the mouth frame at rest (4, 4) in base, the elliptical-tube mouth, and a slow
    head motion (amplitude (3,) [m] in base, period [s]; period 0 or amplitude 0: still)."""

    T_base_mouth: np.ndarray
    mouth: MouthModel
    motion_amplitude: np.ndarray = field(default_factory=lambda: np.zeros(3))
    motion_period: float = 0.0

    def mouth_pose(self, t: float, offset=None) -> np.ndarray:
        """T_base_mouth (4, 4) at sim time t [s], moved by ``offset`` (3,) [m] (the jerk fault)."""
        out = np.array(self.T_base_mouth, dtype=float)
        if self.motion_period > 0:
            out[:3, 3] += np.asarray(self.motion_amplitude) * math.sin(2 * math.pi * t / self.motion_period)
        if offset is not None:
            out[:3, 3] += np.asarray(offset, dtype=float)
        return out


@dataclass(frozen=True)
class Contact:
    """One contact: where (``lips``, ``mouth`` or ``head``), which body (``fork`` or ``food``),
    the point (3,) [m, base], the force on the fork/food (3,) [N, base], the depth [m]."""

    place: str
    body: str
    point: np.ndarray
    force: np.ndarray
    depth: float


@dataclass(frozen=True)
class BiteEvent:
    """A bite: its index (from 1), sim time [s], volume taken and left [m^3]."""

    index: int
    stamp: float
    volume_taken: float
    volume_left: float


@dataclass
class StepOutput:
    """What one step produced: the raw F/T reading (sensor frame), the contacts, a bite."""

    force: np.ndarray
    torque: np.ndarray
    contacts: list[Contact]
    bite: BiteEvent | None = None


@dataclass(frozen=True)
class Rates:
    """Rates [Hz] (each a divisor of physics_rate), pacing and the command timeout [s]."""

    physics: float = 1000.0
    ft: float = 500.0
    state: float = 100.0
    mouth: float = 50.0
    camera: float = 10.0    # 0: no camera
    clock: float = 1000.0   # /clock ticks under use_sim_time
    real_time_factor: float = 1.0  # 0: as fast as possible (the camera then runs in lockstep)
    use_sim_time: bool = False
    command_timeout: float = 0.1

    def every(self, rate: float) -> int:
        """Steps between two messages of a stream at ``rate`` (0 for a stream that is off)."""
        return 0 if rate <= 0 else max(1, int(round(self.physics / rate)))

    def check(self) -> None:
        """ValueError when a rate does not divide the physics rate (the stream would jitter)."""
        for name in ("ft", "state", "mouth", "camera", "clock"):
            r = getattr(self, name)
            if r > self.physics:
                raise ValueError(f"{name}_rate: {r:g} Hz is above physics_rate {self.physics:g} Hz")
            if r > 0 and abs(self.physics / r - round(self.physics / r)) > 1e-9:
                raise ValueError(f"{name}_rate: {r:g} Hz must divide physics_rate {self.physics:g} Hz "
                                 "(a whole number of steps between messages)")
        if self.real_time_factor != 1.0 and not self.use_sim_time:
            raise ValueError("real_time_factor: a simulation faster or slower than real time needs "
                             "use_sim_time:=true (stamps on the wall clock would drift)")


@dataclass(frozen=True)
class Faults:
    """Injected faults (all off by default)."""

    ft_stop: bool = False        # no F/T messages
    ft_freeze: bool = False      # the F/T values stop changing (stamps go on)
    ft_spike: float = 0.0        # [N] a change to a non-zero value adds one spike along sensor -z
    ft_spike_duration: float = 0.02  # [s]
    ft_nan: bool = False         # NaN wrenches
    ft_delay: float = 0.0        # [s] F/T messages leave this late (stamps keep the measurement time)
    camera_drop: float = 0.0     # probability that a camera frame is dropped
    head_jerk: tuple = (0.0, 0.0, 0.0)  # [m, base] the head is moved by this offset
    mouth_hidden: bool = False   # /sim/mouth_state says "not detected" (the face hidden from a tracker)
