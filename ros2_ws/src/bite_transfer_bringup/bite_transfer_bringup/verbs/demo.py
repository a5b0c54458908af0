"""``bite-transfer demo``: the whole graph feeds a simulated person (bite_transfer_bringup.feeding_demo).

    bite-transfer demo [--out demo_out] [--food carrot] [--scale SX SY SZ] [--preset NAME |
                       --pose-on-fork X Y Z QX QY QZ QW] [--method ce] [--max-bites N]
                       [--head-motion AX AY AZ PERIOD] [--real-time-factor R] [--passive] [--graph F]
                       [--set node.param:=value ...]

Exit status 0 when the /feed goal SUCCEEDED, 1 when it did not (or a node died), 2 for bad input.
"""

from __future__ import annotations

import argparse
import math

from bite_transfer_bringup.feeding_demo import print_summary, run_demo

FOODS = ("carrot", "cantaloupe", "celery", "strawberry")
METHODS = ("ce", "comfort", "efficiency", "distance", "fixed")


def _finite(values, name: str, lo: float, hi: float) -> list[float]:
    out = [float(v) for v in values]
    if not all(math.isfinite(v) and lo <= v <= hi for v in out):
        raise ValueError(f"{name}: every value must be finite and in [{lo:g}, {hi:g}], got {values}")
    return out


def pose_on_fork(food: str, scale, preset: str | None, pose) -> tuple[list, list] | None:
    """(position, quaternion) of the food on the fork: a planner preset, the given pose, or None
    (the fake hardware's default)."""
    if pose is not None:
        p = _finite(pose[:3], "--pose-on-fork position", -0.2, 0.2)
        q = _finite(pose[3:], "--pose-on-fork quaternion", -1.0, 1.0)
        n = math.sqrt(sum(x * x for x in q))
        if abs(n - 1.0) > 1e-3:
            raise ValueError(f"--pose-on-fork: the quaternion must have unit norm, got {n:.4f}")
        return p, q
    if preset is None:
        return None
    from bite_transfer_core.geometry.foods import make_food
    from bite_transfer_core.transforms import matrix_to_quat
    from bite_transfer_planner.scene import PRESETS, pose_on_fork_preset

    if preset not in PRESETS:
        raise ValueError(f"--preset: one of {', '.join(PRESETS)}, got '{preset}'")
    t = pose_on_fork_preset(preset, make_food(food, scale=tuple(scale)))
    return [float(x) for x in t[:3, 3]], [float(x) for x in matrix_to_quat(t[:3, :3])]


class DemoVerb:
    """The ``demo`` verb."""

    description = "the whole graph feeds a simulated person (summary.json, pictures)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--out", default="demo_out", help="output folder (default demo_out)")
        parser.add_argument("--food", default="carrot", choices=FOODS)
        parser.add_argument("--scale", nargs=3, type=float, default=(1.0, 1.0, 1.0), metavar=("SX", "SY", "SZ"),
                            help="per-axis scale of the food's built-in size")
        parser.add_argument("--preset", default=None, help="the food's pose on the fork: a planner preset "
                            "(vertical, horizontal, roll-pitch, yaw); default: the fake hardware's")
        parser.add_argument("--pose-on-fork", nargs=7, type=float, default=None,
                            metavar=("X", "Y", "Z", "QX", "QY", "QZ", "QW"), help="the food's pose on the fork [m]")
        parser.add_argument("--method", default="ce", choices=METHODS)
        parser.add_argument("--max-bites", type=int, default=6, help="at most this many bites (default 6)")
        parser.add_argument("--head-motion", nargs=4, type=float, default=(0.0, 0.01, 0.005, 20.0),
                            metavar=("AX", "AY", "AZ", "PERIOD"),
                            help="slow head motion: amplitude along base x y z [m] and period [s] (0 = still)")
        parser.add_argument("--real-time-factor", type=float, default=1.0,
                            help="sim seconds per wall second (the whole graph then runs on /clock)")
        parser.add_argument("--passive", action="store_true", help="perceive the food from the frames of a "
                            "window (no turn of the fork): a shorter run")
        parser.add_argument("--graph", default=None, help="graph YAML (default: the installed feeding graph)")
        parser.add_argument("--timeout", type=float, default=900.0, help="the /feed goal at most this long [s]")
        parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM:=VALUE",
                            help="override a node's parameter (repeatable)")

    def main(self, args: argparse.Namespace) -> int:
        from bite_transfer_bringup.graph import parse_set

        if not 1 <= args.max_bites <= 50:
            raise ValueError(f"--max-bites: in [1, 50], got {args.max_bites}")
        scale = _finite(args.scale, "--scale", 0.3, 3.0)
        amp = _finite(args.head_motion[:3], "--head-motion amplitude", -0.05, 0.05)
        period = _finite(args.head_motion[3:], "--head-motion period", 0.0, 600.0)[0]
        rtf = _finite([args.real_time_factor], "--real-time-factor", 0.1, 5.0)[0]
        hw = {"food_type": args.food, "food_scale": scale, "head_motion_amplitude": amp,
              "head_motion_period": period}
        pose = pose_on_fork(args.food, scale, args.preset, args.pose_on_fork)
        if pose is not None:
            hw["food_position_on_fork"], hw["food_orientation_on_fork"] = pose
        overrides: dict = {"fake_hardware": hw}
        if rtf != 1.0:
            hw["real_time_factor"] = rtf
            for node in ("fake_hardware", "ft_compensator", "admittance_controller", "watchdog",
                         "trajectory_follower", "food_perception", "mouth_tracker", "planner", "feeding_coordinator"):
                overrides.setdefault(node, {})["use_sim_time"] = True
        if args.passive:
            overrides["food_perception"] = {"active": False, "passive_window": 1.5}
        for text in args.set:
            node, name, value = parse_set(text)
            overrides.setdefault(node, {})[name] = value
        options = {"food": args.food, "scale": scale, "preset": args.preset, "pose_on_fork": pose,
                   "method": args.method, "max_bites": args.max_bites, "head_motion": [*amp, period],
                   "real_time_factor": rtf, "passive": args.passive, "set": args.set}
        data = run_demo(args.out, overrides, args.max_bites, args.method, args.graph, args.timeout, options)
        print_summary(data)
        return 0 if data["status"] == "SUCCEEDED" else 1
