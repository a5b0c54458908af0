"""Pictures of the control loops (matplotlib, Agg backend), with the figures printed.

    bite-transfer plan --food carrot --preset vertical --method ce --json plan.json
    python -m bite_transfer_control.render --plan plan.json [--out docs/results/control_loops.png]

Three panels:
1. the admittance filter (Eqs. 19-20) against a spring-like mouth (kinematic.run_contact): the
   contact force with and without the filter, and the band F_th;
2. the trajectory follower on a real planner path (``--plan``: e.g. the vertical carrot's ce plan) while the mouth
   moves 2 cm up and 1 cm toward the robot after 2 s: the planned fork_tip path and the
   followed one, both relative to the mouth at each instant (side view: mouth y over z);
3. the follower's linear speed and rotation rate with their bounds.
"""

from __future__ import annotations

import argparse
import sys

import matplotlib.pyplot as plt
import numpy as np

from bite_transfer_control.admittance import AdmittanceFilter, AdmittanceParams
from bite_transfer_control.follower import FollowerParams, TrajectoryFollower
from bite_transfer_control.kinematic import run_contact, run_follower
from bite_transfer_control.plan_file import load_plan


def _moving_mouth(t_base_mouth: np.ndarray, after: float, shift) -> callable:
    moved = np.array(t_base_mouth, dtype=float)
    moved[:3, 3] += moved[:3, :3] @ np.asarray(shift, dtype=float)

    def mouth_at(t: float) -> np.ndarray:
        return t_base_mouth if t < after else moved

    return mouth_at


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="control_loops.png")
    ap.add_argument("--plan", required=True, help="a plan JSON written by `bite-transfer plan --json`")
    args = ap.parse_args(argv)
    try:
        plan = load_plan(args.plan)
    except ValueError as exc:
        print(f"render: {exc}", file=sys.stderr)
        return 2

    admittance = AdmittanceParams()
    t_c, f_with = run_contact(AdmittanceFilter(admittance))
    _, f_without = run_contact(None)

    t_mouth_fork = plan.mouth_fork_poses
    params = FollowerParams()
    follower = TrajectoryFollower(t_mouth_fork, params)
    mouth_at = _moving_mouth(plan.T_base_mouth, 2.0, [0.0, 0.02, 0.01])
    run = run_follower(follower, plan.T_base_mouth @ t_mouth_fork[0], mouth_at, t_max=60.0)
    rel = np.einsum("kij,kjl->kil", np.linalg.inv(run.mouths), run.forks)  # fork in the mouth frame
    final_err = float(np.linalg.norm(rel[-1, :3, 3] - t_mouth_fork[-1, :3, 3]))

    fig, ax = plt.subplots(1, 3, figsize=(16, 4.6))
    ax[0].plot(t_c, f_without, color="tab:red", label="follower alone")
    ax[0].plot(t_c, f_with, color="tab:blue", label="with the admittance filter")
    ax[0].axhline(admittance.force_threshold, color="k", ls="--", lw=0.8,
                  label=f"F_th = {admittance.force_threshold} N")
    ax[0].set(xlabel="time [s]", ylabel="contact force on the fork [N]", ylim=(0, 1.0),
              title=f"spring mouth 200 N/m, push 0.02 m/s: max {f_with.max():.3f} N vs {f_without.max():.1f} N")
    ax[0].legend(loc="upper left", fontsize=8)
    p = follower.path[:, :3, 3]
    ax[1].plot(p[:, 2], p[:, 1], "k--", lw=1, label="planned (mouth frame)")
    ax[1].plot(rel[:, 2, 3], rel[:, 1, 3], color="tab:blue", lw=1.5, label="followed, relative to the mouth now")
    jump = int(np.searchsorted(run.times, 2.0))
    if jump < len(rel):
        ax[1].plot(rel[jump, 2, 3], rel[jump, 1, 3], "o", color="tab:orange", label="mouth moves 2 cm up, 1 cm out")
    ax[1].axvline(0.0, color="0.5", lw=0.8)
    ax[1].set(xlabel="z: out of the mouth [m]", ylabel="y: up [m]", aspect="equal",
              title=f"follower on a ce plan: done in {run.times[-1]:.1f} s, end error {1e3 * final_err:.2f} mm")
    ax[1].legend(loc="best", fontsize=8)
    ax[2].plot(run.times, run.speeds, color="tab:blue", label="linear speed [m/s]")
    ax[2].plot(run.times, run.rates / 10.0, color="tab:green", label="rotation rate / 10 [rad/s]")
    ax[2].axhline(params.max_linear_speed, color="tab:blue", ls="--", lw=0.8)
    ax[2].axhline(params.max_angular_speed / 10.0, color="tab:green", ls="--", lw=0.8)
    ax[2].set(xlabel="time [s]", ylim=(0, 0.06), title="follower speeds and their bounds (dashed)")
    ax[2].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"admittance: max contact force {f_with.max():.4f} N with the filter (F_th {admittance.force_threshold} N), "
          f"{f_without.max():.2f} N without")
    print(f"follower: path {follower.length:.3f} m, done={run.done} after {run.times[-1]:.2f} s, "
          f"end error {1e3 * final_err:.2f} mm relative to the moved mouth, max speed {run.speeds.max():.4f} m/s "
          f"(bound {params.max_linear_speed}), max rate {run.rates.max():.3f} rad/s (bound {params.max_angular_speed})")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
