"""``bite-transfer constraints``: the Learned Constraints model (goals/learned.py; paper Section
III-B, Appendix A): ``train`` generates labelled goals, trains the MLP and saves it;
``evaluate`` reports its holdout accuracy and its sampling time and quality against the
projection check.

    bite-transfer constraints train --samples 1000000 --goals-per-scene 512 --epochs 20 --out F.pt
    bite-transfer constraints evaluate [--model PATH]
"""

from __future__ import annotations

import argparse
import sys
import time

from bite_transfer_planner.cli.common import standalone


class ConstraintsVerb:
    """The ``constraints`` verb."""

    description = "learned constraint model: train / evaluate the goal-check MLP"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        sub = parser.add_subparsers(dest="cmd", required=True)
        tr = sub.add_parser("train", help="generate data, train and save a model")
        tr.add_argument("--samples", type=int, default=300_000)
        tr.add_argument("--goals-per-scene", type=int, default=2048)
        tr.add_argument("--holdout", type=float, default=0.1, help="fraction of scenes held out")
        tr.add_argument("--epochs", type=int, default=30)
        tr.add_argument("--batch-size", type=int, default=1024)
        tr.add_argument("--lr", type=float, default=3e-3)
        tr.add_argument("--hidden", type=int, default=128)
        tr.add_argument("--seed", type=int, default=0)
        tr.add_argument("--threads", type=int, default=2)
        tr.add_argument("--out", default=None, help="model file (default: the shipped models/constraint_mlp.pt)")
        ev = sub.add_parser("evaluate", help="holdout accuracy and sampling time/quality")
        ev.add_argument("--model", default=None)
        ev.add_argument("--samples", type=int, default=100_000)
        ev.add_argument("--goals-per-scene", type=int, default=2048)
        ev.add_argument("--seed", type=int, default=12345)
        ev.add_argument("--scenes", type=int, default=10, help="scenes for the sampling comparison")
        ev.add_argument("--threshold", type=float, default=0.5)
        ev.add_argument("--threads", type=int, default=2)

    def main(self, args: argparse.Namespace) -> int:
        return train(args) if args.cmd == "train" else evaluate(args)


def train(args) -> int:
    """Generate data, train and save a model; prints the holdout accuracy."""
    import torch

    from bite_transfer_planner.goals import learned

    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    data = learned.make_dataset(args.samples, args.seed, args.goals_per_scene, progress=True)
    t_data = time.perf_counter() - t0
    train_set, hold = data.split(args.holdout, seed=args.seed)
    print(f"data: {len(data)} samples from {data.meta['n_scenes']} scenes in {t_data:.1f} s, "
          f"{100 * data.positive_fraction:.2f} % constraint-satisfying; "
          f"train {len(train_set)}, holdout {len(hold)}")
    model, hist = learned.train(train_set, hold, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                                hidden=args.hidden, seed=args.seed, progress=False, log=print)
    model.meta["data_seconds"] = t_data
    out = learned.save(model, args.out or learned.DEFAULT_MODEL_PATH)
    final = hist[-1]
    print(f"trained in {model.meta['train_seconds']:.1f} s; holdout accuracy: non-colliding "
          f"{final['holdout_acc_pos']:.3f}, colliding {final['holdout_acc_neg']:.3f}, balanced "
          f"{final['holdout_acc_balanced']:.3f}; saved {out} ({out.stat().st_size / 1024:.1f} KiB)")
    return 0


def evaluate(args) -> int:
    """Holdout accuracy at several thresholds, and sampling time and quality against the
    projection check on random scenes."""
    import numpy as np
    import torch

    from bite_transfer_planner.goals import learned
    from bite_transfer_planner.goals.sampling import sample_feasible_goals

    torch.set_num_threads(args.threads)
    model = learned.load(args.model)
    print(f"model: {args.model or learned.DEFAULT_MODEL_PATH} (hidden {model.meta.get('hidden')}, "
          f"trained on {model.meta.get('n_train')} samples)")
    hold = learned.make_dataset(args.samples, args.seed, args.goals_per_scene, progress=True)
    prob = model.predict_proba(hold.X)
    print(f"holdout: {len(hold)} samples from {hold.meta['n_scenes']} unseen scenes (seed {args.seed}), "
          f"{100 * hold.positive_fraction:.2f} % constraint-satisfying")
    print("  threshold  acc non-colliding  acc colliding  balanced  precision")
    for th in sorted({args.threshold, 0.5, 0.8, 0.95}):
        a = learned.accuracy(prob > th, hold.y)
        print(f"  {th:9.2f}  {a['pos']:17.3f}  {a['neg']:13.3f}  {a['balanced']:8.3f}  {a['precision']:9.3f}")
    rng = np.random.default_rng(args.seed + 1)
    t_proj, t_learn, quality, n_proj = [], [], [], []
    for _ in range(args.scenes):
        scene = learned.random_scene(rng)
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


if __name__ == "__main__":
    sys.exit(standalone(ConstraintsVerb(), None, "bite-transfer constraints"))
