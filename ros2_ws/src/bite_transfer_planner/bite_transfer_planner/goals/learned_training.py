"""Data and training for the Learned Constraints model (goals/learned.py; paper Appendix A):
random training scenes, labelled goals (with hard examples near the constraint boundary), the
positive-weighted BCE training loop and the accuracy figures.

    bite-transfer constraints train --samples 3000000 --goals-per-scene 512 --epochs 24 --hidden 64
    bite-transfer constraints evaluate [--model PATH]

Units: m, rad, s.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from bite_transfer_core.geometry.foods import FOOD_TYPES
from bite_transfer_core.transforms import axis_angle_to_matrix
from torch import nn

from bite_transfer_planner.goals.learned import (
    N_FEATURES,
    ConstraintModel,
    build_net,
    features,
    food_points,
    scene_features,
)
from bite_transfer_planner.goals.sampling import GoalDistribution
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.scene import PRESETS, Scene

# Data-generation ranges (the paper: a superset of what the real world shows).
SCALE_RANGE = (0.7, 1.3)            # per-axis food scale
MOUTH_WIDTH_RANGE = (0.045, 0.065)  # [m]
MOUTH_HEIGHT_RANGE = (0.035, 0.055)  # [m]
EXTRA_ROTATION_DEG = 10.0           # [deg] largest random extra rotation of the preset p_f
BOUNDARY_FRACTION = 0.5             # share of each scene's samples drawn near its feasible goals
BOUNDARY_STEP = (0.003, math.radians(4.0))  # [m, rad] std of those perturbations


# ----------------------------------------------------------------------------- data
@dataclass
class Dataset:
    """X (n, 29) float32 features, y (n,) bool labels (True = constraints satisfied),
    groups (n,) int scene index (split by scene so that a holdout sees unseen scenes)."""

    X: np.ndarray
    y: np.ndarray
    groups: np.ndarray
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.y)

    @property
    def positive_fraction(self) -> float:
        return float(self.y.mean()) if len(self.y) else 0.0

    def split(self, holdout_fraction: float, seed: int = 0) -> tuple[Dataset, Dataset]:
        """(train, holdout) by whole scenes."""
        if not 0.0 < holdout_fraction < 1.0:
            raise ValueError(f"holdout_fraction: must be in (0, 1), got {holdout_fraction!r}")
        ids = np.unique(self.groups)
        rng = np.random.default_rng(seed)
        n_hold = max(1, int(round(holdout_fraction * len(ids))))
        hold = np.isin(self.groups, rng.choice(ids, n_hold, replace=False))
        return (Dataset(self.X[~hold], self.y[~hold], self.groups[~hold], dict(self.meta)),
                Dataset(self.X[hold], self.y[hold], self.groups[hold], dict(self.meta)))


def random_scene(rng: np.random.Generator, params: PlannerParams | None = None,
                 extra_rotation_deg: float = EXTRA_ROTATION_DEG) -> Scene:
    """A random training scene: food type, per-axis scale in SCALE_RANGE, a preset p_f turned
    about the fork tip (yaw about the tines within +-3 ``extra_rotation_deg``, tilts within
    +-1.5 ``extra_rotation_deg``: a superset of the evaluation trials' +-20 and +-10 deg) and
    moved along the tines so that the tips are inside the food (evaluation.trials.skewer, as
    the trials and a real skewering do), and a mouth of width/height drawn from
    MOUTH_WIDTH_RANGE/MOUTH_HEIGHT_RANGE (depth from params)."""
    from bite_transfer_planner.skewering import extra_rotation, skewer

    params = params or PlannerParams()
    food_type = FOOD_TYPES[rng.integers(len(FOOD_TYPES))]
    preset = PRESETS[rng.integers(len(PRESETS))]
    scale = rng.uniform(*SCALE_RANGE, size=3)
    width = float(rng.uniform(*MOUTH_WIDTH_RANGE))
    height = float(rng.uniform(*MOUTH_HEIGHT_RANGE))
    scene = Scene.build(food_type, preset, scale=tuple(scale), mouth_width=width,
                        mouth_height=height, params=params)
    turn = np.eye(4)
    if extra_rotation_deg > 0:
        tilt = rng.uniform(-1.5, 1.5, size=2) * extra_rotation_deg
        yaw = rng.uniform(-3.0, 3.0) * extra_rotation_deg
        turn[:3, :3] = extra_rotation((tilt[0], tilt[1], yaw))
    t_ff = skewer(scene.food, turn @ scene.T_fork_food)
    return Scene(scene.food, t_ff, scene.mouth, scene.T_base_mouth, params)


def perturb(T_mouth_food: np.ndarray, rng: np.random.Generator, step=BOUNDARY_STEP) -> np.ndarray:
    """(B, 4, 4) copies of the poses moved by N(0, step[0]) [m] per axis and turned about a
    random axis by |N(0, step[1])| [rad] about the food centre: samples near known ones."""
    t = np.array(T_mouth_food, float)
    axis = rng.normal(size=(len(t), 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    turn = axis_angle_to_matrix(axis, np.abs(rng.normal(0.0, step[1], size=len(t))))
    t[:, :3, :3] = turn @ t[:, :3, :3]
    t[:, :3, 3] += rng.normal(0.0, step[0], size=(len(t), 3))
    return t


SCENES_PER_JOB = 8  # scenes of one engine job (a Ray task): about a second of work


def make_dataset(n: int, seed: int = 0, goals_per_scene: int = 2048, params: PlannerParams | None = None,
                 extra_rotation_deg: float = EXTRA_ROTATION_DEG, progress: bool = False,
                 boundary_fraction: float = 0.0, engine=None) -> Dataset:
    """``n`` labelled (features, label) samples from ceil(n / goals_per_scene) random scenes
    (:func:`random_scene`); goals from each scene's GoalDistribution, labels from
    ``scene.goal_batch_check`` (the ground truth: projection C0 + C1 fork/hand + C2).

    ``boundary_fraction``: this share of each scene's samples are :func:`perturb`-ed copies of
    its feasible D_g draws (hard examples near the constraint boundary, where the accepted
    goals' false positives come from); 0 (the default, and any holdout): D_g draws only, so
    accuracies are those the sampler sees.

    ``engine`` (engines.Engine; default: this process): where blocks of SCENES_PER_JOB scenes
    are made.  Each scene draws from its own seed (SeedSequence(seed).spawn), so the dataset is
    the same on every engine; a block lost on every attempt raises RuntimeError naming it."""
    from bite_transfer_planner.engines import Lost, Progress, run

    if not 0.0 <= boundary_fraction < 1.0:
        raise ValueError(f"boundary_fraction: must be in [0, 1), got {boundary_fraction!r}")
    if int(n) != n or n <= 0:
        raise ValueError(f"n: must be a positive integer, got {n!r}")
    if int(goals_per_scene) != goals_per_scene or goals_per_scene <= 0:
        raise ValueError(f"goals_per_scene: must be a positive integer, got {goals_per_scene!r}")
    n, per = int(n), int(goals_per_scene)
    n_scenes = -(-n // per)
    seeds = np.random.SeedSequence(seed).spawn(n_scenes)
    sizes = [min(per, n - k * per) for k in range(n_scenes)]
    X = np.empty((n, N_FEATURES), dtype=np.float32)
    y = np.empty(n, dtype=bool)
    groups = np.empty(n, dtype=np.int64)
    jobs = [(k, seeds[k:k + SCENES_PER_JOB], sizes[k:k + SCENES_PER_JOB], params, extra_rotation_deg,
             boundary_fraction) for k in range(0, n_scenes, SCENES_PER_JOB)]
    state = Progress()
    for i, out in run(_scene_block, jobs, engine, desc=f"scenes (blocks of {SCENES_PER_JOB})", unit="block",
                      progress=progress, state=state):
        first = jobs[i][0]
        if isinstance(out, Lost):
            raise RuntimeError(f"dataset: scenes {first}-{first + len(jobs[i][1]) - 1} not made: {out.message}")
        pos = first * per
        Xb, yb = out
        X[pos:pos + len(yb)] = Xb
        y[pos:pos + len(yb)] = yb
        groups[pos:pos + len(yb)] = np.repeat(np.arange(first, first + len(jobs[i][2])), jobs[i][2])
    if state.interrupted:
        raise KeyboardInterrupt
    meta = {"seed": int(seed), "goals_per_scene": per, "n_scenes": n_scenes,
            "extra_rotation_deg": float(extra_rotation_deg), "boundary_fraction": float(boundary_fraction)}
    return Dataset(X, y, groups, meta)


def _scene_block(_context, first: int, seeds, sizes, params, extra_rotation_deg: float,
                 boundary_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """(X (m, N_FEATURES) float32, y (m,) bool) of the scenes first, first + 1, ... (one engine job)."""
    Xs, ys = [], []
    for seq, m in zip(seeds, sizes):
        rng = np.random.default_rng(seq)
        scene = random_scene(rng, params, extra_rotation_deg)
        dist = GoalDistribution.from_params(scene.params, scene.food.extents)
        label = scene.goal_batch_check
        m_near = int(round(boundary_fraction * m))
        goals = dist.sample(m - m_near, rng, scene.T_fork_food)
        ok = label(scene.mouth, scene.food.vertices, scene.food.edges, goals)
        if m_near:
            pool = goals[ok] if ok.any() else goals
            near = perturb(pool[rng.integers(len(pool), size=m_near)], rng)
            goals = np.concatenate([goals, near])
            ok = np.concatenate([ok, label(scene.mouth, scene.food.vertices, scene.food.edges, near)])
        pts = food_points(scene.food, scene.T_fork_food)
        Xs.append(features(scene_features(scene.mouth, scene.food, scene.T_fork_food), goals, pts))
        ys.append(ok)
    return np.concatenate(Xs).astype(np.float32, copy=False), np.concatenate(ys)


# ----------------------------------------------------------------------------- training
def _weighted_bce(logits: torch.Tensor, y: torch.Tensor, pos_weight: float) -> torch.Tensor:
    return nn.functional.binary_cross_entropy_with_logits(
        logits, y, pos_weight=torch.tensor(pos_weight, dtype=logits.dtype))


def accuracy(pred, y) -> dict:
    """Accuracy on positives (constraint-satisfying / non-colliding), negatives (colliding),
    their mean (balanced) and the precision of the positive predictions."""
    pred, y = np.asarray(pred, bool), np.asarray(y, bool)
    if pred.shape != y.shape:
        raise ValueError(f"pred/y: shapes differ, {pred.shape} vs {y.shape}")
    acc_pos = float(pred[y].mean()) if y.any() else float("nan")
    acc_neg = float((~pred[~y]).mean()) if (~y).any() else float("nan")
    prec = float(y[pred].mean()) if pred.any() else float("nan")
    return {"pos": acc_pos, "neg": acc_neg, "balanced": 0.5 * (acc_pos + acc_neg), "precision": prec,
            "n_pos": int(y.sum()), "n_neg": int((~y).sum())}


def train(data: Dataset, holdout: Dataset | None = None, epochs: int = 30, batch_size: int = 1024,
          lr: float = 3e-3, hidden: int = 128, weight_decay: float = 1e-5, pos_weight: float | None = None,
          seed: int = 0, threads: int | None = None, progress: bool = False,
          log=None) -> tuple[ConstraintModel, list[dict]]:
    """Train the MLP with positive-weighted BCE (pos_weight default n_neg / n_pos) and Adam
    with a cosine learning-rate decay.

    Returns the model and a history: one dict per epoch (0 = before training) with the
    weighted BCE on the training set and, given ``holdout``, its loss and accuracies."""
    X, y = np.asarray(data.X, np.float32), np.asarray(data.y, bool)
    if X.ndim != 2 or X.shape[1] != N_FEATURES:
        raise ValueError(f"data.X: expected shape (n, {N_FEATURES}), got {X.shape}")
    if y.shape != (len(X),):
        raise ValueError(f"data.y: expected shape ({len(X)},), got {y.shape}")
    if not y.any() or y.all():
        raise ValueError("data.y: need both constraint-satisfying and violating samples")
    if epochs < 1 or batch_size < 1:
        raise ValueError("epochs/batch_size: must be positive")
    if threads:
        torch.set_num_threads(int(threads))
    torch.manual_seed(seed)
    mean = X.mean(axis=0)
    std = X.std(axis=0)
    std = np.where(std < 1e-8, 1.0, std).astype(np.float32)  # constant features (e.g. depth)
    pw = float((~y).sum() / y.sum()) if pos_weight is None else float(pos_weight)
    net = build_net(hidden)
    model = ConstraintModel(net, mean, std)
    xt = (torch.from_numpy(X) - model.mean) / model.std
    yt = torch.from_numpy(y.astype(np.float32))
    if holdout is not None:
        xh = (torch.from_numpy(np.asarray(holdout.X, np.float32)) - model.mean) / model.std
        yh = torch.from_numpy(np.asarray(holdout.y, np.float32))
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
    steps_per_epoch = -(-len(X) // batch_size)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs * steps_per_epoch, eta_min=lr * 0.02)
    gen = torch.Generator().manual_seed(seed)

    def evaluate(epoch: int, seconds: float) -> dict:
        net.eval()
        with torch.no_grad():
            rec = {"epoch": epoch, "seconds": seconds,
                   "train_loss": float(_weighted_bce(net(xt)[:, 0], yt, pw))}
            if holdout is not None:
                lh = net(xh)[:, 0]
                rec["holdout_loss"] = float(_weighted_bce(lh, yh, pw))
                acc = accuracy(lh.numpy() > 0, holdout.y)
                rec.update({f"holdout_acc_{k}": acc[k] for k in ("pos", "neg", "balanced", "precision")})
        net.train()
        return rec

    t0 = time.perf_counter()
    history = [evaluate(0, 0.0)]
    epochs_it = range(1, epochs + 1)
    if progress:
        from tqdm import tqdm

        epochs_it = tqdm(epochs_it, desc="epochs", unit="epoch", file=sys.stderr)
    net.train()
    for epoch in epochs_it:
        perm = torch.randperm(len(X), generator=gen)
        for i in range(steps_per_epoch):
            idx = perm[i * batch_size:(i + 1) * batch_size]
            loss = _weighted_bce(net(xt[idx])[:, 0], yt[idx], pw)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
        rec = evaluate(epoch, time.perf_counter() - t0)
        history.append(rec)
        if log is not None:
            log(_format_record(rec))
    net.eval()
    model.meta = {"hidden": hidden, "epochs": epochs, "batch_size": batch_size, "lr": lr,
                  "pos_weight": pw, "n_train": int(len(X)), "train_positive_fraction": float(y.mean()),
                  "train_seconds": time.perf_counter() - t0, "final": history[-1], "data": dict(data.meta)}
    return model, history


def _format_record(rec: dict) -> str:
    parts = [f"epoch {rec['epoch']:3d}", f"{rec['seconds']:6.1f} s", f"train {rec['train_loss']:.4f}"]
    if "holdout_loss" in rec:
        parts += [f"holdout {rec['holdout_loss']:.4f}", f"acc+ {rec['holdout_acc_pos']:.3f}",
                  f"acc- {rec['holdout_acc_neg']:.3f}", f"bal {rec['holdout_acc_balanced']:.3f}",
                  f"prec {rec['holdout_acc_precision']:.3f}"]
    return "  ".join(parts)
