"""``bite-transfer evaluate``: the simulation tables (evaluation/): Table III (--trials;
DIR/table.md, results.json), the trade-off sweep of Fig. 3 left (--sweep; sweep.json,
sweep.png) and fixed pose vs ce (--fixed-vs-ce; fixed_vs_ce.json), in parallel processes.

Exit codes: 0 success, 1 no trial had every regime succeed, 2 bad input (the message names
the option), 130 interrupted (Ctrl-C; what finished is written, marked ``"interrupted": true``).

    python -m bite_transfer_planner.cli.evaluate ...   # the same, standalone
"""

from __future__ import annotations

import argparse
import math
import os
import sys

from bite_transfer_planner.cli.common import add_engine_arguments, engine_from_args, standalone, use_file_backend
from bite_transfer_planner.params import parse_overrides as parse_params  # (the name the other CLIs import)


class EvaluateVerb:
    """The ``evaluate`` verb."""

    description = "simulation tables: Table III and the trade-off sweep"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        add_arguments(parser)

    def main(self, args: argparse.Namespace) -> int:
        return run(args)



def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``bite-transfer evaluate`` options."""
    from bite_transfer_planner.evaluation.trials import DEFAULT_REGIMES, REGIMES

    p.add_argument("--trials", type=int, default=500, help="random trials for Table III (0: skip the table)")
    p.add_argument("--out", default="eval_out", help="output folder (table.md, results.json, sweep.*)")
    p.add_argument("--seed", type=int, default=0, help="seed of the trial generator")
    add_engine_arguments(p, os.cpu_count() or 1)
    p.add_argument("--regimes", default=",".join(DEFAULT_REGIMES),
                   help=f"comma-separated regimes for the table: {', '.join(REGIMES)}")
    p.add_argument("--timeout", type=float, default=None, help="[s] planning budget per plan (default rrt_timeout)")
    p.add_argument("--sweep", action="store_true", help="also run the weight sweep (Fig. 3 left)")
    p.add_argument("--sweep-grid", default="3x3",
                   help="NCxNE: NC values of beta_C = gamma_C in [1, 100] x NE of beta_E in [0.1, 10]")
    p.add_argument("--sweep-trials", type=int, default=10, help="random trials for the sweep")
    p.add_argument("--fixed-vs-ce", action="store_true",
                   help="also compare fixed pose and ce on the vertical and yaw carrot (fixed_vs_ce.json)")
    p.add_argument("--fixed-seeds", type=int, default=3, help="seeds per preset for --fixed-vs-ce")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a planner parameter (PlannerParams, e.g. roll_limit=3.14159 for the paper's free roll); "
                        "repeatable")


def run(args) -> int:
    """Run what ``args`` asks; 0 on success, 1 if nothing succeeded, 130 if interrupted."""
    from bite_transfer_planner.evaluation.fixed_vs_ce import fixed_vs_ce
    from bite_transfer_planner.evaluation.sweep import evaluate_sweep, parse_grid, plot_sweep
    from bite_transfer_planner.evaluation.table import evaluate_table, table_markdown, write_json
    from bite_transfer_planner.evaluation.trials import MAX_EXTRA_DEG, REGIMES, SCALE_RANGE, make_trials

    names = [n.strip() for n in str(args.regimes).split(",") if n.strip()]
    unknown = [n for n in names if n not in REGIMES]
    if unknown or not names:
        raise ValueError(f"regimes: unknown {unknown or names!r}, expected some of {', '.join(REGIMES)}")
    engine = engine_from_args(args)
    if args.trials < 0 or args.sweep_trials < 0:
        raise ValueError("trials/sweep-trials: must be non-negative")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ValueError(f"timeout: must be positive, got {args.timeout}")
    grid = parse_grid(args.sweep_grid)
    params = parse_params(args.param)
    regimes = [REGIMES[n] for n in names]
    os.makedirs(args.out, exist_ok=True)
    progress = not args.no_progress
    # results.json and sweep.json record the options; "command" as they always have
    params_text = {"command": "evaluate", **{k: v for k, v in vars(args).items()
                                             if k not in ("verb", "command", "func")
                                             and isinstance(v, (int, float, str, bool))}}
    params_text.update(scale_range=list(SCALE_RANGE), max_extra_deg=MAX_EXTRA_DEG, param=list(args.param))
    status = 0
    interrupted = False
    if args.trials > 0:
        res = evaluate_table(make_trials(args.trials, args.seed), regimes, engine, params=params,
                             timeout=args.timeout, progress=progress)
        res["parameters"] = params_text
        md = table_markdown(res["summary"], regimes, res["shape_checks"], res.get("paired"))
        with open(os.path.join(args.out, "table.md"), "w") as f:
            f.write(md)
        write_json(os.path.join(args.out, "results.json"), res)
        print(md)
        tm = res["timing"]
        print(f"{tm['plans']} plans in {tm['wall_s']:.1f} s with {args.workers} workers on {args.engine} "
              f"({tm['plans_per_s']:.2f} plans/s, {tm['trials_per_s']:.3f} trials/s); "
              f"wrote {args.out}/table.md and results.json")
        interrupted |= res["interrupted"]
        report_lost(res["records"])
        if res["summary"]["n_complete"] == 0:
            print("bite-transfer evaluate: no trial had every regime succeed", file=sys.stderr)
            status = 1
    if args.sweep and not interrupted and args.sweep_trials > 0:
        sw = evaluate_sweep(make_trials(args.sweep_trials, args.seed), *grid, engine, params=params,
                            timeout=args.timeout, progress=progress)
        sw["parameters"] = params_text
        write_json(os.path.join(args.out, "sweep.json"), sw)
        use_file_backend()
        plot_sweep(sw, os.path.join(args.out, "sweep.png"))
        print(f"sweep: {len(sw['points'])} weight settings x {args.sweep_trials} trials "
              f"({sw['summary']['n_complete']} complete) in {sw['timing']['wall_s']:.1f} s; "
              f"wrote {args.out}/sweep.json and sweep.png")
        for pt in sw["points"]:
            c, e = pt["comfort_path_norm"], pt["efficiency_norm"]
            print(f"  {pt['label']:28s} comfort {c if c is None else round(c, 3)}  "
                  f"efficiency {e if e is None else round(e, 3)}  ({pt['n_success']} ok)")
        interrupted |= sw["interrupted"]
        report_lost(sw["records"])
        if sw["summary"]["n_complete"] == 0:
            status = 1
    if args.fixed_vs_ce and not interrupted:
        try:
            fx = fixed_vs_ce(seeds=tuple(range(args.fixed_seeds)), params=params, timeout=args.timeout)
        except KeyboardInterrupt:
            interrupted = True
        else:
            write_json(os.path.join(args.out, "fixed_vs_ce.json"),
                        {k: {p: (v if math.isfinite(v) else None) for p, v in d.items()} for k, d in fx.items()})
            print("fixed vs ce (total cost under the ce model, Table II weights):")
            for preset in fx["ce"]:
                print(f"  {preset:10s} ce {fx['ce'][preset]:.3f}  fixed {fx['fixed'][preset]:.3f}")
    if interrupted:
        print("bite-transfer evaluate: interrupted; partial results written", file=sys.stderr)
        return 130
    return status


def report_lost(records: list[dict]) -> None:
    """Say on stderr which plans never came back from the engine (status WORKER_LOST)."""
    from bite_transfer_planner.evaluation.runner import LOST_STATUS

    lost = [r for r in records if r["status"] == LOST_STATUS]
    if lost:
        which = ", ".join(f"trial {r['trial']} {r['regime']}" for r in lost[:10])
        print(f"bite-transfer evaluate: {len(lost)} plans lost (their worker died or failed on every attempt; "
              f"status {LOST_STATUS} in the JSON): {which}{' ...' if len(lost) > 10 else ''}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """``bite-transfer evaluate`` as its own program (the tests call it in-process)."""
    return standalone(EvaluateVerb(), argv, "bite-transfer evaluate")


if __name__ == "__main__":
    sys.exit(main())
