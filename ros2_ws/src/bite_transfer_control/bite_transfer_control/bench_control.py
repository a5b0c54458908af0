"""Benchmark: the per-tick cost of the control modules (what bounds the nodes' rates).

    bite-transfer plan --food carrot --preset vertical --method ce --json plan.json
    python -m bite_transfer_control.bench_control --plan plan.json [--ticks 2000]

Times, over ``--ticks`` ticks of a real bite (a planner's plan, e.g. the vertical carrot's ce plan, followed on
the
fake arm, the mouth wall 1 cm before the goal so the admittance filter works too):
TrajectoryFollower.step, AdmittanceFilter.step, FTCalibration.compensate, Watchdog.check,
FakeArm.step (Jacobian + damped least squares + integration) and FakeArm.ft_raw.  Prints the
median and p95 per call [ms] and the control rate the sum of the medians allows.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from bite_transfer_core.geometry.robot import PandaFork

from bite_transfer_control.admittance import AdmittanceFilter
from bite_transfer_control.fake_arm import FakeArm, MouthWall
from bite_transfer_control.follower import TrajectoryFollower
from bite_transfer_control.ft_compensation import calibrate
from bite_transfer_control.plan_file import load_plan
from bite_transfer_control.watchdog import Watchdog


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--dt", type=float, default=0.01, help="control tick [s]")
    ap.add_argument("--plan", required=True, help="a plan JSON written by `bite-transfer plan --json`")
    args = ap.parse_args(argv)
    try:
        plan = load_plan(args.plan)
    except ValueError as exc:
        print(f"bench_control: {exc}", file=sys.stderr)
        return 2
    names = ("follower.step", "admittance.step", "compensate", "watchdog.check", "arm.step", "arm.ft_raw")
    times = {n: [] for n in names}
    with PandaFork() as robot:
        arm = FakeArm(robot, q0=plan.joints[0])
        rng = np.random.default_rng(0)
        qs = np.clip(robot.home + rng.uniform(-0.5, 0.5, (12, 7)), robot.lower, robot.upper)
        readings = [arm.ft_raw(q=q) for q in qs]
        cal = calibrate(np.array([f for f, _ in readings]), np.array([t for _, t in readings]),
                        np.array([arm.sensor_pose(q)[:3, :3] for q in qs]))
        t_mouth_fork = plan.mouth_fork_poses
        goal_z = t_mouth_fork[-1, 2, 3]
        wall = MouthWall(plan.T_base_mouth, z_wall=goal_z + 0.01)
        filt, watchdog = AdmittanceFilter(), Watchdog()
        follower = TrajectoryFollower(t_mouth_fork)

        def timed(name, fn, *a):
            t0 = time.perf_counter()
            out = fn(*a)
            times[name].append(time.perf_counter() - t0)
            return out

        for k in range(args.ticks):
            now = k * args.dt
            fork = arm.fork_pose()
            f_raw, t_raw = timed("arm.ft_raw", arm.ft_raw, wall.force(fork))
            watchdog.on_ft(np.concatenate([f_raw, t_raw]), now)
            r = arm.sensor_pose()[:3, :3]
            f_sensor, _ = timed("compensate", cal.compensate, f_raw, t_raw, r)
            cmd = timed("follower.step", follower.step, fork, plan.T_base_mouth, args.dt)
            twist, _ = timed("admittance.step", filt.step, r @ f_sensor, cmd.twist, args.dt)
            watchdog.on_cmd(twist, now)
            if timed("watchdog.check", watchdog.check, now).stop:
                twist = np.zeros(6)
            timed("arm.step", arm.step, twist, args.dt)
            if (k + 1) % 500 == 0:
                print(f"\r  {k + 1}/{args.ticks} ticks", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
    print(f"bench_control: {args.ticks} ticks of the vertical carrot's ce bite on the fake arm "
          f"(follower done: {cmd.done}, progress {cmd.progress:.2f})")
    total = 0.0
    for n in names:
        x = 1e3 * np.array(times[n])
        med = float(np.median(x))
        total += med
        print(f"  {n:16s} median {med:7.3f} ms   p95 {np.percentile(x, 95):7.3f} ms")
    controllers = total - float(np.median(times["arm.step"])) * 1e3 - float(np.median(times["arm.ft_raw"])) * 1e3
    print(f"  controllers (follower + admittance + compensate + watchdog): {controllers:.3f} ms per tick "
          f"-> up to {1e3 / controllers:.0f} Hz; with the fake arm: {total:.3f} ms -> {1e3 / total:.0f} Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
