"""Learned Constraints: a goal-check replacement predicted by a small MLP (paper Section
III-B "Improved Sampling via Learned Constraints", Appendix A, Table I, Fig. 9).

The sampler of Algorithm 1 draws batches from D_g and filters them with the projection check
(``Scene.goal_batch_check``: C0 projection + C1 fork/hand + C2 inside fraction).  Here that
check is replaced by one forward pass of a 3-layer network (Linear-ReLU-Linear-ReLU-Linear)
that predicts the label from

    d_m   mouth width, height, depth                                       3
    M     food type one-hot (FOOD_TYPES), extents (3), volume^(1/3)        8
    p_f   T_fork_food: translation (3), rotation columns 1-2 (6)           9
    p_G   T_mouth_food: translation (3), rotation columns 1-2 (6)          9
    P     the food's bounding-box corners and three points of the fork      33
          (tip, 6 and 12 cm up the handle) in the mouth frame at p_G

standardised with means/stds stored with the weights.  P (format 2, our addition) is a function
of M, p_f and p_G, but one the network would otherwise have to learn: where the food's extreme
points and the fork end up relative to the elliptical tube, which is what C0-C2 test.  With half
of the training samples drawn near feasible goals (``make_dataset(boundary_fraction=0.5)``) it
raised the precision of the accepted goals on the evaluate trials from 54 % to 81 %
(docs/results/table1.md).  Inference runs in numpy with the scene's part of the first layer
computed once per scene and P folded into it (:meth:`ConstraintModel.scene_logits`), so a
candidate costs a 12-input layer (the pose's entries) and one hidden layer.  The labels are
imbalanced (~1-5 % positives in D_g), so the BCE loss weights the positive class by n_neg / n_pos
of the training set (the paper's "label shift" weighting).  The learned sampler may accept
infeasible goals; as in the paper, an extra check of the cluster representatives removes them
(the pipeline passes ``make_learned_check(...)`` to ``representatives.find_goals``, which applies
the ground-truth label to them, falling back on other members of a cluster whose representative
fails (``learned_recheck``), then the fcl/IK check).

The training data and the training loop are in goals/learned_training.py.

Units: m, rad, s.  Command line (cli/constraints.py)::

    bite-transfer constraints train --samples 3000000 --goals-per-scene 512 --epochs 24 --hidden 64
    bite-transfer constraints evaluate [--model PATH]
    bite-transfer constraints compare --trials 100 --out DIR
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from bite_transfer_core.geometry.foods import FOOD_TYPES
from bite_transfer_core.geometry.mouth import MouthModel
from torch import nn

from bite_transfer_planner.scene import Scene

DEFAULT_MODEL_PATH = Path(__file__).resolve().parent.parent / "models" / "constraint_mlp.pt"
FORMAT_VERSION = 2
# the fork points of P in the fork_tip frame [m]: the tine tips and two points up the handle
FORK_POINTS = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.06], [0.0, 0.0, -0.12]])
N_POINTS = 8 + len(FORK_POINTS)

FEATURE_NAMES: tuple[str, ...] = (
    ("mouth_width", "mouth_height", "mouth_depth")
    + tuple(f"food_is_{t}" for t in FOOD_TYPES)
    + ("food_extent_x", "food_extent_y", "food_extent_z", "food_volume_cbrt")
    + tuple(f"pf_t{a}" for a in "xyz") + tuple(f"pf_r{i}{j}" for j in (0, 1) for i in range(3))
    + tuple(f"goal_t{a}" for a in "xyz") + tuple(f"goal_r{i}{j}" for j in (0, 1) for i in range(3))
    + tuple(f"p{k}_{a}" for k in range(N_POINTS) for a in "xyz")
)
N_SCENE_FEATURES = 20  # d_m, M, p_f: constant for a scene
N_FEATURES = len(FEATURE_NAMES)  # 62

# ----------------------------------------------------------------------------- features
def _rot_cols(t: np.ndarray) -> np.ndarray:
    """(..., 4, 4) -> (..., 6): rotation columns 1 and 2 (x and y axes), column-major."""
    r = t[..., :3, :2]
    return np.swapaxes(r, -1, -2).reshape(*t.shape[:-2], 6)


def scene_features(mouth: MouthModel, food, T_fork_food) -> np.ndarray:
    """(20,) float features of d_m, M and p_f (see the module docstring)."""
    t_ff = np.asarray(T_fork_food, float)
    if t_ff.shape != (4, 4) or not np.all(np.isfinite(t_ff)):
        raise ValueError(f"T_fork_food: expected a finite (4, 4) transform, got shape {t_ff.shape}")
    onehot = np.array([float(food.food_type == t) for t in FOOD_TYPES])
    ext = np.asarray(food.extents, float).reshape(3)
    return np.concatenate([[mouth.width, mouth.height, mouth.depth], onehot, ext,
                           [float(food.volume) ** (1.0 / 3.0)], t_ff[:3, 3], _rot_cols(t_ff)])


def food_points(food, T_fork_food) -> np.ndarray:
    """(11, 3) points of P in the food frame: the 8 corners of the food's vertex bounding box,
    then FORK_POINTS (fork_tip frame) moved into the food frame by inv(T_fork_food)."""
    v = np.asarray(food.vertices, float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    corners = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    t_ff = np.asarray(T_fork_food, float)
    fork = (FORK_POINTS - t_ff[:3, 3]) @ t_ff[:3, :3]   # inv(T_fork_food) applied to the points
    return np.vstack([corners, fork])


def goal_features(T_mouth_food, points: np.ndarray) -> np.ndarray:
    """(B, 42) features of goal food poses T_mouth_food (B, 4, 4): translation, rotation
    columns, then ``points`` (11, 3) (food frame, :func:`food_points`) in the mouth frame;
    ValueError on bad shapes or values."""
    t = _as_goal_batch(T_mouth_food)
    pts = np.einsum("bij,kj->bki", t[:, :3, :3], points) + t[:, None, :3, 3]
    return np.concatenate([t[:, :3, 3], _rot_cols(t), pts.reshape(len(t), -1)], axis=1)


def goal_feature_map(points: np.ndarray) -> np.ndarray:
    """(12, 42) M with ``goal_features(T, points) == pose_entries(T) @ M``: every goal feature is
    linear in the pose's rotation and translation entries."""
    pts = np.asarray(points, float).reshape(N_POINTS, 3)
    m = np.zeros((12, 9 + 3 * N_POINTS))
    for a in range(3):
        m[9 + a, a] = 1.0                                # translation
        for j in (0, 1):
            m[a * 3 + j, 3 + j * 3 + a] = 1.0            # rotation column j, row a
        for k in range(N_POINTS):
            m[9 + a, 9 + 3 * k + a] = 1.0                # R p_k + t, component a
            m[a * 3:a * 3 + 3, 9 + 3 * k + a] = pts[k]
    return m


def pose_entries(T_mouth_food) -> np.ndarray:
    """(B, 12) float32 rotation entries (row-major) then translation of poses (B, 4, 4)."""
    t = _as_goal_batch(T_mouth_food)
    out = np.empty((len(t), 12), dtype=np.float32)
    out[:, :9] = t[:, :3, :3].reshape(len(t), 9)
    out[:, 9:] = t[:, :3, 3]
    return out


def _as_goal_batch(T_mouth_food) -> np.ndarray:
    try:
        t = np.asarray(T_mouth_food, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("T_mouth_food: not a numeric array") from None
    if t.ndim != 3 or t.shape[1:] != (4, 4):
        raise ValueError(f"T_mouth_food: expected shape (B, 4, 4), got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("T_mouth_food: not finite (contains NaN or infinite values)")
    return t


def features(scene_feat: np.ndarray, T_mouth_food, points: np.ndarray) -> np.ndarray:
    """(B, 62) float32: the scene's (20,) features next to each goal's (42,)."""
    sf = np.asarray(scene_feat, float).reshape(-1)
    if sf.shape != (N_SCENE_FEATURES,):
        raise ValueError(f"scene_feat: expected shape ({N_SCENE_FEATURES},), got {sf.shape}")
    g = goal_features(T_mouth_food, points)
    out = np.empty((len(g), N_FEATURES), dtype=np.float32)
    out[:, :N_SCENE_FEATURES] = sf
    out[:, N_SCENE_FEATURES:] = g
    return out


# ----------------------------------------------------------------------------- model
def build_net(hidden: int = 128, n_in: int = N_FEATURES) -> nn.Sequential:
    """The 3-layer MLP: n_in -> hidden -> hidden -> 1 (logit), ReLU between."""
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, 1))


class ConstraintModel:
    """The network with its feature normalisation (mean/std (29,)) and metadata."""

    def __init__(self, net: nn.Module, mean: np.ndarray, std: np.ndarray, meta: dict | None = None):
        self.net = net.eval()
        self.mean = torch.as_tensor(np.asarray(mean, np.float32).reshape(N_FEATURES))
        self.std = torch.as_tensor(np.asarray(std, np.float32).reshape(N_FEATURES))
        self.meta = dict(meta or {})
        self._np = None

    def _weights(self):
        """The layers as float32 numpy arrays, the normalisation folded into the first layer."""
        if self._np is None:
            lin = [m for m in self.net if isinstance(m, nn.Linear)]
            w = [m.weight.detach().numpy().astype(np.float32) for m in lin]
            b = [m.bias.detach().numpy().astype(np.float32) for m in lin]
            mean, std = self.mean.numpy(), self.std.numpy()
            w0 = w[0] / std                    # W (x - mean) / std = (W / std) x - (W / std) mean
            b0 = b[0] - w0 @ mean
            self._np = (np.ascontiguousarray(w0[:, :N_SCENE_FEATURES]),
                        np.ascontiguousarray(w0[:, N_SCENE_FEATURES:].T),
                        b0, [np.ascontiguousarray(x.T) for x in w[1:]], b[1:])
        return self._np

    def scene_logits(self, scene_feat: np.ndarray, goal_map: np.ndarray | None = None):
        """A function G (B, 42) -> (B,) logits for one scene's (20,) features: the scene's part of
        the first layer is computed here once, a call costs the goal part and the hidden layers
        (numpy float32; equal to :meth:`logits` on the concatenated features to rounding).
        With ``goal_map`` M (12, 42) (:func:`goal_feature_map`) the function takes the pose
        entries (B, 12) instead (:func:`pose_entries`), M folded into the first layer."""
        ws, wg, b0, wh, bh = self._weights()
        if goal_map is not None:
            wg = np.ascontiguousarray((np.asarray(goal_map, np.float64) @ wg).astype(np.float32))
        bias = (ws @ np.asarray(scene_feat, np.float32) + b0).astype(np.float32)

        def run(G: np.ndarray) -> np.ndarray:
            h = np.asarray(G, np.float32) @ wg
            h += bias
            np.maximum(h, 0.0, out=h)
            for k, (w, b) in enumerate(zip(wh, bh)):
                h = h @ w
                h += b
                if k < len(wh) - 1:
                    np.maximum(h, 0.0, out=h)
            return h[:, 0]

        return run

    def logits(self, X) -> np.ndarray:
        """(B,) logits for features X (B, 29)."""
        x = np.asarray(X, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != N_FEATURES:
            raise ValueError(f"X: expected shape (B, {N_FEATURES}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("X: contains NaN or infinite values")
        with torch.no_grad():
            xt = (torch.from_numpy(x) - self.mean) / self.std
            return self.net(xt)[:, 0].numpy()

    def predict_proba(self, X) -> np.ndarray:
        """(B,) predicted probability that the constraints hold."""
        return 1.0 / (1.0 + np.exp(-self.logits(X).astype(np.float64)))

    def predict(self, X, threshold: float = 0.5) -> np.ndarray:
        """(B,) bool: predicted constraint-satisfying."""
        if not 0.0 < threshold < 1.0:
            raise ValueError(f"threshold: must be in (0, 1), got {threshold!r}")
        return self.logits(X) > math.log(threshold / (1.0 - threshold))

    @property
    def n_bytes(self) -> int:
        return sum(p.numel() * p.element_size() for p in self.net.parameters())


def save(model: ConstraintModel, path) -> Path:
    """torch.save the state dict, normalisation and metadata (loadable with weights_only)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    hidden = int(model.net[0].out_features)
    blob = {"format_version": FORMAT_VERSION, "feature_names": list(FEATURE_NAMES), "hidden": hidden,
            "state_dict": {k: v.detach().clone() for k, v in model.net.state_dict().items()},
            "mean": model.mean.clone(), "std": model.std.clone(), "meta": _plain(model.meta)}
    torch.save(blob, path)
    return path


def _plain(obj):
    """Metadata as plain python types (weights_only loading accepts them)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (bool, int, float, str)) or obj is None:
        return obj
    return str(obj)


def load(path=None) -> ConstraintModel:
    """Load a model saved by :func:`save` (default: the shipped models/constraint_mlp.pt)."""
    path = Path(path) if path is not None else DEFAULT_MODEL_PATH
    if not path.is_file():
        raise FileNotFoundError(f"constraint model: {path} does not exist (train one with "
                                f"`bite-transfer constraints train`)")
    blob = torch.load(path, map_location="cpu", weights_only=True)
    need = {"format_version", "feature_names", "hidden", "state_dict", "mean", "std"}
    if not isinstance(blob, dict) or not need <= set(blob):
        raise ValueError(f"constraint model: {path} is not a constraint model file")
    if blob["format_version"] != FORMAT_VERSION or tuple(blob["feature_names"]) != FEATURE_NAMES:
        raise ValueError(f"constraint model: {path} has another format/feature set")
    net = build_net(int(blob["hidden"]))
    net.load_state_dict(blob["state_dict"])
    return ConstraintModel(net, blob["mean"].numpy(), blob["std"].numpy(), blob.get("meta", {}))


@lru_cache(maxsize=4)
def _cached_model(path: str) -> ConstraintModel:
    return load(path)


# ----------------------------------------------------------------------------- the check
class LearnedCheck:
    """The learned constraint check for one scene, with the ``check`` signature of
    :func:`~bite_transfer_planner.goals.sampling.sample_feasible_goals`:
    ``check(mouth, vertices, edges, T_mouth_food (B, 4, 4)) -> bool (B,)``.

    The food (M) and its pose on the fork (p_f) come from ``scene``; the mouth dims from the
    ``mouth`` argument; ``vertices``/``edges`` are ignored (the food is described by its
    features).  ``model``: a ConstraintModel, else loaded (cached) from ``model_path``
    (default: the shipped models/constraint_mlp.pt).  Predictions are ``p > threshold``.
    """

    def __init__(self, model_path=None, scene: Scene | None = None, threshold: float = 0.5,
                 model: ConstraintModel | None = None):
        if not 0.0 < threshold < 1.0:
            raise ValueError(f"threshold: must be in (0, 1), got {threshold!r}")
        path = Path(model_path) if model_path is not None else DEFAULT_MODEL_PATH
        self.model = model if model is not None else _cached_model(str(path.resolve()))
        self.threshold = float(threshold)
        self._logit_threshold = math.log(self.threshold / (1.0 - self.threshold))
        self.scene = scene
        self._food_feat = self._points = None
        self._nets: dict = {}
        if scene is not None:
            self._food_feat = scene_features(scene.mouth, scene.food, scene.T_fork_food)
            self._points = food_points(scene.food, scene.T_fork_food)
            self._goal_map = goal_feature_map(self._points)
            # pose entries of T_mouth_food from the fork's: R_food = R_fork @ R_fork_food is linear in
            # R_fork's entries (row-major: kron(I3, R_fork_food)); the translation is the offset itself
            fold = np.eye(12)
            fold[:9, :9] = np.kron(np.eye(3), np.asarray(scene.T_fork_food, float)[:3, :3])
            self._fork_map = fold @ self._goal_map

    def bind(self, scene: Scene, threshold: float | None = None) -> LearnedCheck:
        """A check for ``scene`` sharing this one's model."""
        return LearnedCheck(scene=scene, threshold=self.threshold if threshold is None else threshold,
                            model=self.model)

    def probabilities(self, mouth: MouthModel, T_mouth_food) -> np.ndarray:
        """(B,) predicted probability that each goal satisfies the constraints."""
        return 1.0 / (1.0 + np.exp(-self.logits(mouth, T_mouth_food).astype(float)))

    def logits(self, mouth: MouthModel, T_mouth_food) -> np.ndarray:
        """(B,) logits of the goals (the scene's part of the network cached per mouth size)."""
        return self._net(mouth, "food")(pose_entries(T_mouth_food))

    def _net(self, mouth: MouthModel, pose: str):
        """The scene's network for a mouth size, taking the food's ("food") or the fork's ("fork")
        pose entries (cached per mouth size)."""
        if self._food_feat is None:
            raise ValueError("LearnedCheck: not bound to a scene (use bind(scene))")
        if not isinstance(mouth, MouthModel):
            raise ValueError(f"mouth: expected a MouthModel, got {type(mouth).__name__}")
        key = (mouth.width, mouth.height, mouth.depth, pose)
        net = self._nets.get(key)
        if net is None:
            sf = self._food_feat.copy()
            sf[:3] = key[:3]
            net = self._nets[key] = self.model.scene_logits(
                sf, self._goal_map if pose == "food" else self._fork_map)
        return net

    def check_parts(self, mouth: MouthModel, r_fork: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """(B,) bool for goals given as fork_tip orientations r_fork (B, 3, 3) and food-centre
        offsets (B, 3) in the mouth frame, the food held at the bound scene's T_fork_food: the same
        predictions as ``self(mouth, ..., compose_goals(r_fork, offsets, T_fork_food))`` without
        composing the poses (the fast path of sample_feasible_goals)."""
        r = np.asarray(r_fork)
        if r.ndim != 3 or r.shape[1:] != (3, 3) or np.shape(offsets) != (len(r), 3):
            raise ValueError(f"check_parts: expected r_fork (B, 3, 3) and offsets (B, 3), got "
                             f"{r.shape} and {np.shape(offsets)}")
        entries = np.empty((len(r), 12), dtype=np.float32)
        entries[:, :9] = r.reshape(len(r), 9)
        entries[:, 9:] = offsets
        return self._net(mouth, "fork")(entries) > self._logit_threshold

    def _features(self, mouth: MouthModel, T_mouth_food) -> np.ndarray:
        """(B, 62) features of the goals (for :meth:`ConstraintModel.logits`)."""
        if self._food_feat is None:
            raise ValueError("LearnedCheck: not bound to a scene (use bind(scene))")
        sf = self._food_feat.copy()
        sf[:3] = (mouth.width, mouth.height, mouth.depth)
        return features(sf, T_mouth_food, self._points)

    def __call__(self, mouth: MouthModel, vertices, edges, T_mouth_food) -> np.ndarray:
        return self.logits(mouth, T_mouth_food) > self._logit_threshold


def make_learned_check(scene: Scene, threshold: float = 0.5, model_path=None,
                       model: ConstraintModel | None = None) -> LearnedCheck:
    """The learned ``check`` for ``scene`` (see :class:`LearnedCheck`)."""
    return LearnedCheck(model_path, scene=scene, threshold=threshold, model=model)


if __name__ == "__main__":
    raise SystemExit("the command line moved: bite-transfer constraints train|evaluate ...")
