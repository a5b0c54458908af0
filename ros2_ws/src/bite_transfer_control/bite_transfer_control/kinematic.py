"""Closed-loop checks without hardware (node-free): a perfect velocity-controlled fork and a
spring-like mouth surface, used by the tests and the pictures (``render.py``).

* ``integrate_twist``: the fork_tip pose after applying a base-frame twist for dt.
* ``run_follower``: a TrajectoryFollower driving that fork until done (or t_max), with the
  mouth pose a function of time.
* ``run_contact``: the admittance filter (or none) between a follower that pushes along -z at
  constant speed and a mouth surface at z = 0 that pushes back with stiffness * depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


def integrate_twist(T_base_fork: np.ndarray, twist, dt: float) -> np.ndarray:
    """(4, 4) pose after the twist (6,) [m/s, rad/s, base frame, about the fork_tip origin] for dt [s]."""
    t = np.array(T_base_fork, dtype=float)
    tw = np.asarray(twist, dtype=float)
    t[:3, 3] += tw[:3] * dt
    t[:3, :3] = Rotation.from_rotvec(tw[3:] * dt).as_matrix() @ t[:3, :3]
    return t


@dataclass
class FollowRun:
    """times (K,) [s], fork poses (K, 4, 4) and mouth poses (K, 4, 4) in base, the commands."""

    times: np.ndarray
    forks: np.ndarray
    mouths: np.ndarray
    commands: list

    @property
    def done(self) -> bool:
        return bool(self.commands and self.commands[-1].done)

    @property
    def speeds(self) -> np.ndarray:
        return np.array([np.linalg.norm(c.twist[:3]) for c in self.commands])

    @property
    def rates(self) -> np.ndarray:
        return np.array([np.linalg.norm(c.twist[3:]) for c in self.commands])


def run_follower(follower, T_base_fork_start: np.ndarray, mouth_at, dt: float = 0.01,
                 t_max: float = 30.0) -> FollowRun:
    """Tick ``follower`` every dt [s] from the start pose, integrating its twist, with the mouth
    at ``mouth_at(t)`` (4, 4); stops when it reports done or after t_max [s]."""
    t_fork = np.array(T_base_fork_start, dtype=float)
    times, forks, mouths, cmds = [], [], [], []
    for k in range(int(round(t_max / dt))):
        now = k * dt
        mouth = np.asarray(mouth_at(now), dtype=float)
        cmd = follower.step(t_fork, mouth, dt)
        times.append(now)
        forks.append(t_fork.copy())
        mouths.append(mouth)
        cmds.append(cmd)
        if cmd.done:
            break
        t_fork = integrate_twist(t_fork, cmd.twist, dt)
    return FollowRun(np.array(times), np.array(forks), np.array(mouths), cmds)


def run_contact(admittance, steps: int = 4000, dt: float = 0.001, stiffness: float = 200.0,
                push: float = 0.02, z0: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    """(times [s], contact force on the fork [N]): the follower pushes the fork along -z at
    ``push`` [m/s] from z0 [m] into a surface at z = 0 that pushes back along +z with
    ``stiffness`` [N/m] x depth; ``admittance`` (an AdmittanceFilter, or None for the
    follower alone) sits in between."""
    z, forces = z0, np.empty(steps)
    nominal = np.array([0.0, 0.0, -push, 0.0, 0.0, 0.0])
    for k in range(steps):
        f = np.array([0.0, 0.0, stiffness * max(0.0, -z)])
        forces[k] = f[2]
        twist = admittance.step(f, nominal, dt)[0] if admittance is not None else nominal
        z += twist[2] * dt
    return np.arange(steps) * dt, forces
