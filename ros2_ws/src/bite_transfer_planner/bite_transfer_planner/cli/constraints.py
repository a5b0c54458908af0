"""``bite-transfer constraints``: the Learned Constraints model (goals/learned.py; paper Section
III-B, Appendix A): ``train`` generates labelled goals, trains the MLP and saves it;
``evaluate`` reports its holdout accuracy and its sampling time and quality against the
projection check.

    bite-transfer constraints train --samples 1000000 --goals-per-scene 512 --epochs 20 --out F.pt
    bite-transfer constraints evaluate [--model PATH]
    bite-transfer constraints compare --trials 100 --out DIR   # Table I -> DIR/table1.md, table1.json

``compare`` exits 0 when both samplers planned at least one trial, 1 when not, 2 on a bad option
and 130 when interrupted (what finished is written).
"""

from __future__ import annotations

import argparse
import sys
import time

from bite_transfer_planner.cli.common import add_engine_arguments, engine_from_args, standalone


class ConstraintsVerb:
    """The ``constraints`` verb."""

    description = "learned constraint model: train / evaluate the goal-check MLP"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        sub = parser.add_subparsers(dest="cmd", required=True)
        tr = sub.add_parser("train", help="generate data, train and save a model")
        tr.add_argument("--samples", type=int, default=300_000)
        tr.add_argument("--goals-per-scene", type=int, default=2048)
        tr.add_argument("--holdout", type=float, default=0.1,
                        help="size of the holdout (unseen scenes, D_g draws only) as a fraction of --samples")
        tr.add_argument("--boundary-fraction", type=float, default=0.5,
                        help="share of each training scene's samples drawn near its feasible goals")
        tr.add_argument("--epochs", type=int, default=30)
        tr.add_argument("--batch-size", type=int, default=1024)
        tr.add_argument("--lr", type=float, default=3e-3)
        tr.add_argument("--hidden", type=int, default=128)
        tr.add_argument("--seed", type=int, default=0)
        tr.add_argument("--threads", type=int, default=2)
        tr.add_argument("--out", default=None, help="model file (default: the shipped models/constraint_mlp.pt)")
        add_engine_arguments(tr, 1)  # where the training scenes are made
        ev = sub.add_parser("evaluate", help="holdout accuracy and sampling time/quality")
        ev.add_argument("--model", default=None)
        ev.add_argument("--samples", type=int, default=100_000)
        ev.add_argument("--goals-per-scene", type=int, default=2048)
        ev.add_argument("--seed", type=int, default=12345)
        ev.add_argument("--scenes", type=int, default=10, help="scenes for the sampling comparison")
        ev.add_argument("--threshold", type=float, default=0.5)
        ev.add_argument("--threads", type=int, default=2)

        cp = sub.add_parser("compare", help="Table I: projection vs learned sampling, side by side with the paper")
        cp.add_argument("--trials", type=int, default=100)
        cp.add_argument("--seed", type=int, default=0, help="trial seed (the evaluate verb's trials)")
        add_engine_arguments(cp, 2)
        cp.add_argument("--out", required=True, help="folder for table1.md and table1.json")
        cp.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a PlannerParams override for both samplers (repeatable)")
        cp.add_argument("--no-progress", action="store_true")

    def main(self, args: argparse.Namespace) -> int:
        return {"train": train, "evaluate": evaluate, "compare": compare}[args.cmd](args)


def train(args) -> int:
    """Generate data, train and save a model; prints the holdout accuracy."""
    import torch

    from bite_transfer_planner.goals import learned
    from bite_transfer_planner.goals import learned_training as training

    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    if not 0.0 < args.holdout < 1.0:
        raise ValueError(f"holdout: must be in (0, 1), got {args.holdout}")
    engine = engine_from_args(args)
    train_set = training.make_dataset(args.samples, args.seed, args.goals_per_scene, progress=True,
                                     boundary_fraction=args.boundary_fraction, engine=engine)
    hold = training.make_dataset(max(1, int(args.holdout * args.samples)), args.seed + 1, args.goals_per_scene,
                                 engine=engine)
    t_data = time.perf_counter() - t0
    print(f"data: {len(train_set)} samples from {train_set.meta['n_scenes']} scenes in {t_data:.1f} s, "
          f"{100 * train_set.positive_fraction:.2f} % constraint-satisfying ({100 * args.boundary_fraction:.0f} % "
          f"drawn near feasible goals); holdout {len(hold)} D_g draws, {100 * hold.positive_fraction:.2f} %")
    model, hist = training.train(train_set, hold, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                                hidden=args.hidden, seed=args.seed, progress=False, log=print)
    model.meta["data_seconds"] = t_data
    out = learned.save(model, args.out or learned.DEFAULT_MODEL_PATH)
    final = hist[-1]
    print(f"trained in {model.meta['train_seconds']:.1f} s; holdout accuracy: non-colliding "
          f"{final['holdout_acc_pos']:.3f}, colliding {final['holdout_acc_neg']:.3f}, balanced "
          f"{final['holdout_acc_balanced']:.3f}; saved {out} ({out.stat().st_size / 1024:.1f} KiB)")
    prob = model.predict_proba(hold.X)
    print("  threshold  precision  recall (feasible)  acc infeasible")
    for th in (0.5, 0.8, 0.9, 0.95, 0.98):
        a = training.accuracy(prob > th, hold.y)
        print(f"  {th:9.2f}  {a['precision']:9.3f}  {a['pos']:17.3f}  {a['neg']:14.3f}")
    return 0


def evaluate(args) -> int:
    """Holdout accuracy at several thresholds, and sampling time and quality against the
    projection check on random scenes."""
    import numpy as np
    import torch

    from bite_transfer_planner.goals import learned
    from bite_transfer_planner.goals import learned_training as training
    from bite_transfer_planner.goals.sampling import sample_feasible_goals

    torch.set_num_threads(args.threads)
    model = learned.load(args.model)
    print(f"model: {args.model or learned.DEFAULT_MODEL_PATH} (hidden {model.meta.get('hidden')}, "
          f"trained on {model.meta.get('n_train')} samples)")
    hold = training.make_dataset(args.samples, args.seed, args.goals_per_scene, progress=True)
    prob = model.predict_proba(hold.X)
    print(f"holdout: {len(hold)} samples from {hold.meta['n_scenes']} unseen scenes (seed {args.seed}), "
          f"{100 * hold.positive_fraction:.2f} % constraint-satisfying")
    print("  threshold  acc non-colliding  acc colliding  balanced  precision")
    for th in sorted({args.threshold, 0.5, 0.8, 0.9, 0.95}):
        a = training.accuracy(prob > th, hold.y)
        print(f"  {th:9.2f}  {a['pos']:17.3f}  {a['neg']:13.3f}  {a['balanced']:8.3f}  {a['precision']:9.3f}")
    rng = np.random.default_rng(args.seed + 1)
    t_proj, t_learn, quality, n_proj = [], [], [], []
    for _ in range(args.scenes):
        scene = training.random_scene(rng)
        check = learned.make_learned_check(scene, args.threshold, model=model)
        r0 = sample_feasible_goals(scene.mouth, scene.food, scene.T_fork_food, scene.params,
                                   np.random.default_rng(int(rng.integers(2**31))), check=scene.goal_batch_check)
        r1 = sample_feasible_goals(scene.mouth, scene.food, scene.T_fork_food, scene.params,
                                   np.random.default_rng(int(rng.integers(2**31))), check=check)
        t_proj.append(r0.elapsed)
        t_learn.append(r1.elapsed)
        n_proj.append(r0.n_goals)
        if r1.n_goals:
            true = scene.goal_batch_check(scene.mouth, scene.food.vertices, scene.food.edges, r1.goals)
            quality.append(float(true.mean()))
    n = scene.params.n_samples
    print(f"sampling {n} goals over {args.scenes} random scenes (threshold {args.threshold}):")
    print(f"  projection check: {np.mean(t_proj) * 1e3:7.1f} +- {np.std(t_proj) * 1e3:6.1f} ms "
          f"({np.mean(n_proj):.0f} goals on average)")
    print(f"  learned check:    {np.mean(t_learn) * 1e3:7.1f} +- {np.std(t_learn) * 1e3:6.1f} ms")
    if quality:
        print(f"  sample quality (learned goals passing the true check): "
              f"{100 * np.mean(quality):.1f} +- {100 * np.std(quality):.1f} %")
    return 0


def compare(args) -> int:
    """Table I (evaluation/table1.py): both samplers on ``--trials`` random trials."""
    import os

    from bite_transfer_planner.cli.evaluate import parse_params
    from bite_transfer_planner.evaluation.table import write_json
    from bite_transfer_planner.evaluation.table1 import table1, table1_markdown
    from bite_transfer_planner.evaluation.trials import make_trials

    if args.trials < 1:
        raise ValueError(f"trials: must be at least 1, got {args.trials}")
    engine = engine_from_args(args)
    from bite_transfer_planner.params import PlannerParams

    params = parse_params(args.param) or PlannerParams()
    os.makedirs(args.out, exist_ok=True)
    res = table1(make_trials(args.trials, args.seed), engine, params, progress=not args.no_progress)
    res["parameters"] = {"trials": args.trials, "seed": args.seed, "workers": args.workers, "engine": args.engine,
                         "param": list(args.param)}
    md = table1_markdown(res, params.n_clusters, params.n_samples)
    with open(os.path.join(args.out, "table1.md"), "w") as f:
        f.write(md)
    write_json(os.path.join(args.out, "table1.json"), res)
    print(md)
    print(f"{res['timing']['plans']} plans in {res['timing']['wall_s']:.1f} s with {args.workers} workers; "
          f"wrote {args.out}/table1.md and table1.json")
    if res["interrupted"]:
        print("bite-transfer constraints compare: interrupted; partial results written", file=sys.stderr)
        return 130
    s = res["summary"]
    if not (s["projection"]["n_success"] and s["learned"]["n_success"]):
        print("bite-transfer constraints compare: a sampler planned no trial", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(standalone(ConstraintsVerb(), None, "bite-transfer constraints"))
