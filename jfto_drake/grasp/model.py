"""GraspModel: the learned grasp feasibility S_feas(X_OG) = sigma(f(E(X_OG))) (paper Sec. IV-D).

``GraspModel.fit`` samples GPG grasps, builds hard and soft negatives (labelled by the
independent check), trains the MLP with binary cross-entropy and, when ``holdout`` > 0,
measures it on grasps (and their perturbations) it never saw. Near the boundary of the
valid set it is sharpened by ``mining_rounds`` rounds of hard-negative mining: gradient
ascent on the current classifier (:func:`~jfto_drake.grasp.refine.ascend_feasibility`)
from training negatives and from fresh ``X exp(eps)``, ``eps ~ N(0, Sigma_small)``, of
training positives (``mining_perturbed``), the end poses labelled by the independent
check and added to the training set. With ``calibration`` > 0 a share of the training
grasps (with their negatives) is kept apart and sets the decision threshold
(:func:`calibrate_threshold`), subtracted from the output bias. The rotation enters the
encoding as ``rotation="axes"`` (z_G and y_G y_G^T: continuous, so no jump at angle pi as
with the rotation vector, and the same code for both finger assignments of one grasp).
Evaluation:

- ``feasibility(X_OG)`` (N,) numpy, the fast hand-written path;
- ``feasibility_grad(X_OG)`` -> (f (N,), g (N, 6)) with g = d f(X exp(xi)) / d xi at 0,
  xi = (rho, phi) the body twist in G (the order of ``geometry.se3_exp``);
- ``feasibility_torch(X_OG)`` differentiable in torch (autograd through the 4x4 entries).

The numpy paths split a batch of at least ``ROW_BLOCKS * THREAD_MIN_ROWS`` poses into
``ROW_BLOCKS`` (2) row blocks, each through single-threaded BLAS, evaluated on up to
``model.threads`` threads at once (numpy and BLAS release the GIL; default min(2, cores), set
``model.threads = 1`` to evaluate them one after the other). The blocks do not depend on the
thread count, so neither do the results, bit for bit (tested).
"""
from __future__ import annotations

import functools
import json
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from jfto_drake import geometry as G
from jfto_drake import fileio
from jfto_drake.errors import CheckpointError

from .check import check_grasp
from .cloud import validate_points
from .encoding import EncodingCfg, encode, encode_torch, pose_to_u
from .gpg import GPGCfg, sample_gpg
from .gripper import gripper_dims
from .mlp import make_torch_mlp, mlp_forward_backward, torch_mlp_weights
from .refine import ascend_feasibility
from .negatives import KIND_HARD, KIND_POS, KIND_SOFT, auc, build_dataset, split_by_group

FORMAT = "jfto-grasp-model"
FORMAT_VERSION = 1
Progress = Callable[[int, int, dict], None]
THREAD_MIN_ROWS = 128             # below 2 x this many poses one thread is faster (thread hand-off ~50 us)
                                  # (a multiple of 64, the block alignment in GraspModel._blocks)
ROW_BLOCKS = 2                    # a large batch's row blocks (whatever model.threads: bit-equal results)

_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()


def _pool(threads: int) -> ThreadPoolExecutor:
    """One shared executor per thread count (created on first use)."""
    with _POOLS_LOCK:
        if threads not in _POOLS:
            _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="jfto-grasp")
        return _POOLS[threads]


@functools.cache
def _blas_controller():
    """threadpoolctl's controller, made once (~0.03 ms a limit after that)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@dataclass(frozen=True)
class GraspModelCfg:
    """Classifier and training settings (one place for the defaults)."""

    # "axes": continuous and invariant to the finger swap X -> X Rz(pi) (encoding.py). From
    # "matrix", held out (benchmarks/bench_grasp.py --accuracy): ascent from Sigma_small cup 0.816 -> 0.898,
    # bowl 0.852 -> 0.935, soldering_iron 0.845 -> 0.880; hard AUC bowl 0.916 -> 0.927,
    # cup 0.965 -> 0.974, at the same cost (0.07 ms feasibility + gradient of one pose)
    rotation: str = "axes"            # see encoding.ROTATIONS
    n_bands_pos: int = 5              # K for positions (5: finest period ~ half_width / 8)
    n_bands_rot: int = 3              # K for rotation entries
    include_input: bool = True
    hidden: tuple[int, ...] = (128, 128, 128)
    epochs: int = 50
    batch_size: int = 512
    lr: float = 3e-3
    weight_decay: float = 1e-5
    n_hard_per: int = 3               # hard negatives per positive and scale
    soft_ratio: float = 4.0           # soft negatives per positive
    sigma_t: float = 0.01             # Sigma_small = diag(sigma_t^2 I3, sigma_r^2 I3), metres
    sigma_r: float = 0.15             # radians
    hard_scales: tuple[float, ...] = (1.0, 0.35)  # hard negatives drawn at c^2 Sigma_small for each c
    # mining from Sigma_small perturbations of training positives, then a calibrated
    # threshold. Three rounds of 20 epochs (ratio 1, starts growing with the mined
    # positives) left plain ascent from failing Sigma_small starts at 0.875 (cup) and 0.859
    # (soldering_iron); six rounds of 10 epochs, twice the starts, each round as many as
    # the first, and calibration_recall 0.96 give 0.929-0.973 on all seven objects with
    # held-out recall >= 0.90 (benchmarks/bench_grasp.py --accuracy)
    mining_rounds: int = 6            # rounds of hard-negative mining by gradient ascent
    mining_ratio: float = 2.0         # mining starts per training positive (before mining) and round
    mining_fixed_starts: bool = True  # every round starts mining_ratio x the positives before mining;
                                      # False: x the positives so far (mined ones too: ~1.4x more each round)
    mining_steps: int = 60            # ascent steps of the mining (refine.ascend_feasibility)
    mining_epochs: int = 10           # training epochs after each round
    mining_perturbed: float = 1.0     # share of mining starts drawn as X exp(eps), eps ~ N(0, Sigma_small),
                                      # of training positives (the rest: training negatives)
    calibration: float = 0.1          # share of training GPG grasps (with their negatives) kept for the threshold
    calibration_recall: float = 0.96  # ... which keeps at least this share of them feasible (see calibrate_threshold);
                                      # with six mining rounds 0.93 let toy_drill's held-out recall fall to 0.876;
                                      # 0.96 keeps it >= 0.90 on all seven objects (bowl's hard accuracy 0.78)
    # more positives than the sampler's default (target 300): held-out recall on the cup
    # rose from 0.80 to 0.92 with ~1000 GPG grasps (benchmarks/bench_grasp.py --accuracy)
    gpg: GPGCfg = field(default_factory=lambda: GPGCfg(target_grasps=1000, max_samples=1500))


class _StageClock:
    """Wall seconds of a fit's stages, summed by name (``lap(name)``: the time since the last lap)."""

    def __init__(self) -> None:
        import time

        self._now = time.perf_counter
        self._t = self._now()
        self.laps: dict[str, float] = {}

    def lap(self, name: str) -> None:
        t = self._now()
        self.laps[name] = self.laps.get(name, 0.0) + (t - self._t)
        self._t = t


def _train(net, F_np: np.ndarray, y_np: np.ndarray, epochs: int, cfg: GraspModelCfg, gen, on_epoch) -> float:
    """AdamW + one-cycle schedule, class-balanced BCE on features F (n, e), labels y (n,)."""
    import torch

    F = torch.as_tensor(F_np, dtype=torch.float32)
    y = torch.as_tensor(y_np, dtype=torch.float32)
    n = len(y)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=max(1, epochs * math.ceil(n / cfg.batch_size)))
    pos_weight = torch.tensor(float((y < 0.5).sum() / max(1.0, float((y > 0.5).sum()))))
    loss_fn = torch.nn.BCEWithLogitsLoss(pos_weight=pos_weight)
    tot = float("nan")
    for _ in range(epochs):
        perm = torch.randperm(n, generator=gen)
        tot = 0.0
        for s in range(0, n, cfg.batch_size):
            idx = perm[s : s + cfg.batch_size]
            loss = loss_fn(net(F[idx])[:, 0], y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            tot += float(loss.detach()) * len(idx)
        tot /= n
        on_epoch(tot)
    return tot


def calibrate_threshold(z: np.ndarray, labels: np.ndarray, kind: np.ndarray, min_recall: float) -> dict:
    """The logit threshold t (then subtracted from the output bias, so sigma(z - t) >= 0.5
    means feasible) from validation logits z (n,), labels (n,) and kinds (n,).

    t maximises the balanced accuracy of GPG positives against hard negatives, lowered if
    needed so that at least ``min_recall`` of the positives stay at or above it. A shift
    of the bias leaves the gradient, hence gradient ascent, unchanged.
    """
    pos = z[(kind == KIND_POS) & (labels > 0.5)]
    neg = z[(kind == KIND_HARD) & (labels < 0.5)]
    if len(pos) == 0 or len(neg) == 0:
        return {"threshold": 0.0, "n_pos": int(len(pos)), "n_hard": int(len(neg))}
    cand = np.unique(np.concatenate([pos, neg, [0.0]]))
    tpr = 1.0 - np.searchsorted(np.sort(pos), cand, side="left") / len(pos)
    tnr = np.searchsorted(np.sort(neg), cand, side="left") / len(neg)
    t = float(cand[np.argmax(tpr + tnr)])
    t = min(t, float(np.quantile(pos, 1.0 - min_recall)))
    return {"threshold": t, "n_pos": int(len(pos)), "n_hard": int(len(neg)),
            "recall": float(np.mean(pos >= t)), "hard_specificity": float(np.mean(neg < t))}


def _metrics(p: np.ndarray, labels: np.ndarray, kind: np.ndarray, scale: np.ndarray | None = None) -> dict:
    """Balanced accuracies and AUCs of probabilities p against each negative kind; with
    ``scale`` (the c of each hard negative's c^2 Sigma_small) also against the hard
    negatives of each scale alone (``hard_c<c>_...``)."""
    pos = (kind == KIND_POS) & (labels > 0.5)
    out = {"n_pos": int(pos.sum()), "pos_recall": float(np.mean(p[pos] >= 0.5)) if pos.any() else float("nan")}
    sets = [("hard", (kind == KIND_HARD)), ("soft", (kind == KIND_SOFT))]
    if scale is not None:
        sets += [(f"hard_c{c:g}", (kind == KIND_HARD) & (scale == c)) for c in np.unique(scale[kind == KIND_HARD])]
    for name, sel_kind in sets:
        neg = sel_kind & (labels < 0.5)
        tnr = float(np.mean(p[neg] < 0.5)) if neg.any() else float("nan")
        sel = pos | neg
        out[f"n_{name}"] = int(neg.sum())
        out[f"{name}_specificity"] = tnr
        out[f"{name}_balanced_accuracy"] = 0.5 * (out["pos_recall"] + tnr)
        out[f"{name}_auc"] = auc(p[sel], labels[sel])
    return out


class GraspModel:
    """The trained feasibility classifier of one object (object frame O, metres)."""

    def __init__(self, enc: EncodingCfg, hidden: tuple[int, ...], weights, report: dict | None = None):
        self.enc = enc
        self.hidden = tuple(int(h) for h in hidden)
        self.weights = [(np.asarray(W, float), np.asarray(b, float)) for W, b in weights]
        self.report = dict(report or {})
        self._A = enc.frequency_matrix()
        self._torch_cache = None
        self.threads = min(2, os.cpu_count() or 1)  # row blocks of large batches evaluated at once
        self.training_data = None  # (GPGResult, GraspDataset, train mask, test mask) after fit

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(
        cls,
        object_points_O: np.ndarray,
        seed: int = 0,
        gripper=None,
        progress: Progress | None = None,
        config: GraspModelCfg | None = None,
        holdout: float = 0.0,
        normals_O: np.ndarray | None = None,
    ) -> "GraspModel":
        """Sample grasps, build negatives, train; ``holdout`` in [0, 1) keeps that share of
        GPG grasps (with their hard negatives) and of soft negatives out of training and
        reports metrics on it in ``model.report["test"]``."""
        import torch

        cfg = config or GraspModelCfg()
        if not 0.0 <= holdout < 1.0:
            raise ValueError(f"holdout must be in [0, 1), got {holdout}")
        P = validate_points(object_points_O)
        dims = gripper_dims(gripper)
        clock = _StageClock()
        gres = sample_gpg(P, dims, cfg.gpg, seed=seed, normals_O=normals_O)
        if len(gres.X_OG) == 0:
            raise ValueError(
                "GPG found no valid grasp on this object: it is too wide for the gripper "
                f"(max opening {dims.max_opening} m) or the cloud is too sparse"
            )
        clock.lap("gpg")
        ds = build_dataset(gres.X_OG, gres.points_O, gres.normals_O, dims, cfg.gpg.criteria, seed,
                           cfg.n_hard_per, cfg.soft_ratio, cfg.sigma_t, cfg.sigma_r, cfg.hard_scales)
        clock.lap("labels")
        train, test = split_by_group(ds, holdout, seed) if holdout > 0 else (np.ones(len(ds.labels), bool), None)
        lo, hi = P.min(0), P.max(0)
        enc = EncodingCfg(center=tuple((0.5 * (lo + hi)).tolist()), half_width=float(0.5 * np.max(hi - lo) + dims.reach),
                             rotation=cfg.rotation, n_bands_pos=cfg.n_bands_pos, n_bands_rot=cfg.n_bands_rot,
                             include_input=cfg.include_input)
        torch.manual_seed(seed)
        net = make_torch_mlp(enc.dim, cfg.hidden)
        gen = torch.Generator().manual_seed(seed)
        fit_mask, val_mask = train, None
        if cfg.calibration > 0:  # a share of the training grasps (with their negatives) sets the threshold
            idx_tr = np.flatnonzero(train)
            sub_fit, sub_val = split_by_group(ds.subset(train), cfg.calibration, seed + 17)
            fit_mask, val_mask = np.zeros_like(train), np.zeros_like(train)
            fit_mask[idx_tr[sub_fit]], val_mask[idx_tr[sub_val]] = True, True
        X_tr, y_tr, kind_tr = ds.X_OG[fit_mask], ds.labels[fit_mask], ds.kind[fit_mask]
        total_epochs = cfg.epochs + cfg.mining_rounds * cfg.mining_epochs
        done = [0]
        # time left, from this fit's own clock: a mining round (its climbs, their labels, its
        # epochs) takes most of a fit and far longer than its epochs, so an epoch rate says
        # little. Once a round has ended each round left is as long as the last one; before,
        # the time is unknown (None), except without rounds (the epochs at their rate).
        t_fit, t_round, round_s = clock._now(), [clock._now()], []

        def left_s() -> float | None:
            now = clock._now()
            if cfg.mining_rounds == 0:
                return (now - t_fit) / done[0] * (total_epochs - done[0])
            if not round_s:
                return None
            # reported from a round's epochs: this round and those after it, less its time so far
            return max((cfg.mining_rounds - len(round_s)) * round_s[-1] - (now - t_round[0]), 0.0)

        def report_epoch(loss: float) -> None:
            done[0] += 1
            if progress is not None:
                progress(done[0], total_epochs, {"loss": loss, "left_s": left_s()})

        loss = _train(net, encode(X_tr, enc), y_tr, cfg.epochs, cfg, gen, report_epoch)
        clock.lap("epochs")
        n_mined = 0
        rng = np.random.default_rng(seed + 2)
        n_pos0 = int((y_tr > 0.5).sum())
        starts, valid_share = [], []
        for _ in range(cfg.mining_rounds):
            t_round[0] = clock._now()
            # hard-negative mining: climb the current classifier from training negatives,
            # label where it lands with the independent check, train on those too
            model = cls(enc, cfg.hidden, torch_mlp_weights(net))
            n_start = int(cfg.mining_ratio * (n_pos0 if cfg.mining_fixed_starts else (y_tr > 0.5).sum()))
            n_pert = int(round(cfg.mining_perturbed * n_start))
            starts.append(n_start)
            negs = np.flatnonzero(y_tr < 0.5)
            pos = X_tr[(y_tr > 0.5) & (kind_tr == KIND_POS)] if n_pert else X_tr[:0]
            parts = [X_tr[rng.choice(negs, size=min(len(negs), n_start - n_pert), replace=False)]]
            if len(pos):  # fresh X exp(eps), eps ~ N(0, Sigma_small), of training positives
                sig = np.array([cfg.sigma_t] * 3 + [cfg.sigma_r] * 3)
                parts.append(G.perturb(pos[rng.integers(0, len(pos), n_pert)], rng.standard_normal((n_pert, 6)) * sig))
            X_m = ascend_feasibility(model, np.concatenate(parts), steps=cfg.mining_steps)
            clock.lap("mining_ascent")
            y_m = check_grasp(X_m, gres.points_O, dims, criteria=cfg.gpg.criteria, normals_O=gres.normals_O,
                                 every_test=False).valid
            valid_share.append(float(np.mean(y_m)) if len(y_m) else float("nan"))
            X_tr, y_tr = np.concatenate([X_tr, X_m]), np.concatenate([y_tr, y_m.astype(float)])
            kind_tr = np.concatenate([kind_tr, np.full(len(X_m), KIND_HARD)])
            n_mined += len(X_m)
            clock.lap("mining_labels")
            loss = _train(net, encode(X_tr, enc), y_tr, cfg.mining_epochs, cfg, gen, report_epoch)
            clock.lap("mining_epochs")
            round_s.append(clock._now() - t_round[0])
        tot = loss
        report = {
            "seed": seed,
            "n_gpg": int(len(gres.X_OG)),
            "n_gpg_rejected_by_check": int(gres.n_rejected_by_check),
            "n_train": int(len(y_tr)),
            "n_mined": int(n_mined),
            "n_fit_positives_before_mining": n_pos0,
            "mining_starts": starts,        # climbs started in each round
            "mining_valid_share": valid_share,  # share of each round's climbs that end at a valid grasp
            "n_relabelled_negatives": int(ds.n_relabelled),
            "sigma_small": {"sigma_t_m": cfg.sigma_t, "sigma_r_rad": cfg.sigma_r},
            "final_train_loss": tot,
            "config": {k: v for k, v in asdict(cfg).items() if k != "gpg"},
        }
        weights = torch_mlp_weights(net)
        if val_mask is not None:
            z_val = cls(enc, cfg.hidden, weights).logit(ds.X_OG[val_mask])
            report["calibration"] = calibrate_threshold(z_val, ds.labels[val_mask], ds.kind[val_mask],
                                                        cfg.calibration_recall)
            W, b = weights[-1]
            weights[-1] = (W, b - report["calibration"]["threshold"])
        clock.lap("calibration")
        model = cls(enc, cfg.hidden, weights, report)
        if test is not None:
            p_test = model.feasibility(ds.X_OG[test])
            model.report["test"] = _metrics(p_test, ds.labels[test], ds.kind[test], ds.scale[test])
        model.report["stages_s"] = clock.laps
        model.training_data = (gres, ds, train, test)
        return model

    # ------------------------------------------------------------------ evaluation
    @staticmethod
    def _poses(X_OG) -> np.ndarray:
        X = np.asarray(X_OG, dtype=float)
        if X.shape == (4, 4):
            X = X[None]
        if X.ndim != 3 or X.shape[1:] != (4, 4) or not np.all(np.isfinite(X)):
            raise ValueError(f"X_OG must be finite poses of shape (N, 4, 4), got {X.shape}")
        return X

    def _blocks(self, fn, X: np.ndarray):
        """fn(X) for a batch; a large one as ``ROW_BLOCKS`` row blocks on up to ``self.threads``
        threads (module docstring); fn returns an array or a tuple of arrays with one row per pose."""
        k = self.threads
        if not (isinstance(k, int) and k >= 1):
            raise ValueError(f"GraspModel.threads must be an integer >= 1 (1: no threads), got {k!r}")
        n = len(X)
        if n < ROW_BLOCKS * THREAD_MIN_ROWS:
            return fn(X)
        # the same ROW_BLOCKS blocks whatever the thread count, edges at multiples of 64 rows, each
        # on one BLAS thread: identical arrays through single-threaded BLAS, so the results do not
        # depend on model.threads. (On an AMD EPYC machine, blocks that moved with the thread
        # count, or one whole batch on BLAS's own two threads, differed by 1e-17 in 2 of 700 rows.)
        cut = [0] + [(n * j // ROW_BLOCKS) // 64 * 64 for j in range(1, ROW_BLOCKS)] + [n]
        blocks = [X[a:b] for a, b in zip(cut[:-1], cut[1:])]
        with _blas_controller().limit(limits=1, user_api="blas"):   # one BLAS thread per block (2 x 2 contend: 16 ms, not 9)
            parts = [fn(b) for b in blocks] if k == 1 else list(_pool(min(k, ROW_BLOCKS)).map(fn, blocks))
        if isinstance(parts[0], tuple):
            return tuple(np.concatenate(c) for c in zip(*parts))
        return np.concatenate(parts)

    def logit(self, X_OG: np.ndarray) -> np.ndarray:
        """f(E(X_OG)) (N,)."""
        return self._blocks(self._logit, self._poses(X_OG))

    def _logit(self, X: np.ndarray) -> np.ndarray:
        return mlp_forward_backward(encode(X, self.enc, self._A), self.weights, False)[0]

    def feasibility(self, X_OG: np.ndarray) -> np.ndarray:
        """sigma(f(E(X_OG))) (N,) in [0, 1] for poses (N, 4, 4) in the object frame."""
        return 0.5 * (1.0 + np.tanh(0.5 * self.logit(X_OG)))

    def feasibility_grad(self, X_OG: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f (N,), g (N, 6)): g = d f(X exp(xi)) / d xi at xi = 0, xi = (rho, phi) in G."""
        z, g = self.logit_grad(X_OG)
        f = 0.5 * (1.0 + np.tanh(0.5 * z))
        return f, g * (f * (1.0 - f))[:, None]

    def log_feasibility_grad(self, X_OG: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(log f (N,), d log f(X exp(xi)) / d xi (N, 6)): does not vanish where f saturates at 0."""
        z, g = self.logit_grad(X_OG)
        f = 0.5 * (1.0 + np.tanh(0.5 * z))
        return -np.logaddexp(0.0, -z), g * (1.0 - f)[:, None]

    def logit_grad(self, X_OG: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z = f(E(X)) (N,), d z(X exp(xi)) / d xi at 0 (N, 6)), xi = (rho, phi) in G.

        Closed form: with dp = R drho and dR = R hat(dphi), g_rho = R^T dz/dp and
        g_phi = vee(M - M^T), M = R^T dz/dR. Hand-written numpy for
        ``rotation="matrix"`` and ``"axes"``; other encodings go through torch autograd.
        """
        X = self._poses(X_OG)
        if self.enc.rotation not in ("matrix", "axes"):
            return self._grad_via_torch(X)
        if len(X) > 4:
            return self._blocks(self._logit_grad, X)
        # a solver asks twice at one grasp (the cost's S_G, then the grasp_feasibility constraint):
        # the last few poses' answer is kept, read-only
        key = X.tobytes()
        last = self.__dict__.get("_last_logit_grad")
        if last is not None and last[0] == key:
            return last[1], last[2]
        z, g = self._blocks(self._logit_grad, X)
        z.flags.writeable = g.flags.writeable = False
        self._last_logit_grad = (key, z, g)
        return z, g

    def _logit_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        enc = self.enc
        u = pose_to_u(X, enc)
        R = X[:, :3, :3]
        U = u @ self._A
        sU, cU = np.sin(U), np.cos(U)
        H0 = np.concatenate(([u] if enc.include_input else []) + [sU, cU], axis=1)
        logit, gH = mlp_forward_backward(H0, self.weights, True)
        off = enc.dim_u if enc.include_input else 0
        M = self._A.shape[1]
        g_u = (gH[:, off : off + M] * cU - gH[:, off + M :] * sU) @ self._A.T
        if enc.include_input:
            g_u = g_u + gH[:, :off]
        g_p = g_u[:, :3] / (2 * enc.half_width)
        g_rho = np.einsum("nji,nj->ni", R, g_p)
        if enc.rotation == "matrix":
            g_R = g_u[:, 3:].reshape(-1, 3, 3) / 2
            Mm = np.swapaxes(R, 1, 2) @ g_R
            g_phi = G.vee(Mm - np.swapaxes(Mm, 1, 2))
        else:  # "axes": u = (.., z / 2, (y y^T)_ij / 2 for ij in _IU); dz/dx_G = 0, so with
            # g_y = dz/dy_G, g_z = dz/dz_G: g_phi = (z.g_y - y.g_z, x.g_z, -x.g_y)
            x, y, zc = R[:, :, 0], R[:, :, 1], R[:, :, 2]
            g_z = g_u[:, 3:6] / 2
            q = g_u[:, 6:] / 2                      # d z / d (y_i y_j), ij = 00 11 22 01 02 12
            g_y = np.stack([2 * q[:, 0] * y[:, 0] + q[:, 3] * y[:, 1] + q[:, 4] * y[:, 2],
                            2 * q[:, 1] * y[:, 1] + q[:, 3] * y[:, 0] + q[:, 5] * y[:, 2],
                            2 * q[:, 2] * y[:, 2] + q[:, 4] * y[:, 0] + q[:, 5] * y[:, 1]], axis=1)
            g_phi = np.stack([np.einsum("ni,ni->n", zc, g_y) - np.einsum("ni,ni->n", y, g_z),
                              np.einsum("ni,ni->n", x, g_z), -np.einsum("ni,ni->n", x, g_y)], axis=1)
        return logit, np.concatenate([g_rho, g_phi], axis=1)

    def _grad_via_torch(self, X: np.ndarray):
        import torch

        from jfto_drake.geometry import lie_torch as GT

        Xt = torch.as_tensor(X, dtype=torch.float64)
        xi = torch.zeros(len(X), 6, dtype=torch.float64, requires_grad=True)
        z = self.logit_torch(Xt @ GT.se3_exp(xi))
        (g,) = torch.autograd.grad(z.sum(), xi)
        return z.detach().numpy(), g.numpy()

    def feasibility_torch(self, X_OG):
        """sigma(f(E(X_OG))) for a tensor (N, 4, 4) (float64 or float32), differentiable."""
        import torch

        return torch.sigmoid(self.logit_torch(X_OG))

    def logit_torch(self, X_OG):
        """f(E(X_OG)) for a tensor (N, 4, 4), differentiable."""
        import torch

        if self._torch_cache is None or self._torch_cache[0] != X_OG.dtype:
            Ws = [(torch.as_tensor(W, dtype=X_OG.dtype), torch.as_tensor(b, dtype=X_OG.dtype)) for W, b in self.weights]
            self._torch_cache = (X_OG.dtype, Ws, torch.as_tensor(self._A, dtype=X_OG.dtype))
        _, Ws, A = self._torch_cache
        h = encode_torch(X_OG, self.enc, A)
        for W, b in Ws[:-1]:
            h = torch.nn.functional.silu(h @ W.T + b)
        W, b = Ws[-1]
        return (h @ W.T + b)[:, 0]

    # ------------------------------------------------------------------ checkpoints
    def save(self, directory: str | Path) -> Path:
        """Write ``grasp_model.safetensors`` and ``grasp_model.json`` into ``directory``."""
        from safetensors.numpy import save_file

        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        tensors = {}
        for i, (W, b) in enumerate(self.weights):
            tensors[f"layer{i}.weight"] = np.ascontiguousarray(W)
            tensors[f"layer{i}.bias"] = np.ascontiguousarray(b)
        save_file(tensors, str(d / "grasp_model.safetensors"))
        meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "encoding": self.enc.to_dict(),
                "hidden": list(self.hidden), "report": self.report}
        (d / "grasp_model.json").write_text(json.dumps(meta, indent=2))
        return d

    @classmethod
    def load(cls, directory: str | Path) -> "GraspModel":
        """Read a model written by :meth:`save`; CheckpointError when missing or malformed."""
        d = Path(directory)
        jf, wf = d / "grasp_model.json", d / "grasp_model.safetensors"
        if not jf.is_file() or not wf.is_file():
            raise CheckpointError(f"no grasp model in {d}: expected grasp_model.json and grasp_model.safetensors "
                                  "(train one with `jfto train grasp --task NAME --out DIR`)")
        todo = "retrain the grasp model (`jfto train grasp --task NAME --out DIR`)"
        meta = fileio.read_json(jf, error=CheckpointError, top=dict, todo=todo)
        if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
            raise CheckpointError(f"{jf}: format {meta.get('format')!r} version {meta.get('format_version')!r}; "
                                  f"this code reads {FORMAT!r} version {FORMAT_VERSION} (retrain the grasp model)")
        enc_d = fileio.check_config(fileio.require(meta, "encoding", dict, jf, CheckpointError, todo=todo),
                                    EncodingCfg, jf, CheckpointError, field="encoding")
        hidden_l = fileio.require(meta, "hidden", list, jf, CheckpointError, todo=todo)
        if not all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in hidden_l):
            raise fileio.fail(CheckpointError, jf, f"must be a list of positive layer widths, got {hidden_l!r:.80}",
                              field="hidden", todo=todo)
        if "center" in enc_d and len(enc_d["center"]) != 3:
            raise fileio.fail(CheckpointError, jf, f"must be 3 numbers (m), got {enc_d['center']!r:.80}",
                              field="encoding.center", todo=todo)
        try:
            if "center" in enc_d:
                enc_d["center"] = tuple(enc_d["center"])
            enc = EncodingCfg(**enc_d)
            hidden = tuple(int(h) for h in hidden_l)
        except (KeyError, TypeError, ValueError) as err:
            raise CheckpointError(f"{jf}: bad encoding/hidden fields: {err}") from err
        if not isinstance(meta.get("report") or {}, dict):
            raise fileio.fail(CheckpointError, jf, "must be a JSON object (the training report)", field="report",
                              todo=todo)
        t = fileio.read_safetensors(wf, error=CheckpointError, framework="numpy", todo=todo)
        sizes = [enc.dim, *hidden, 1]
        weights = []
        for i in range(len(sizes) - 1):
            W, b = t.get(f"layer{i}.weight"), t.get(f"layer{i}.bias")
            if W is None or b is None or W.shape != (sizes[i + 1], sizes[i]) or b.shape != (sizes[i + 1],):
                raise CheckpointError(
                    f"{wf}: layer {i} should be weight {(sizes[i + 1], sizes[i])} and bias {(sizes[i + 1],)}, "
                    f"got {None if W is None else W.shape} and {None if b is None else b.shape}")
            if W.dtype.kind != "f" or b.dtype.kind != "f":
                raise CheckpointError(f"{wf}: layer {i} is {W.dtype}/{b.dtype}, expected float weights; {todo}")
            weights.append((W.astype(float), b.astype(float)))
        if len(t) != 2 * (len(sizes) - 1):
            raise CheckpointError(f"{wf}: {len(t)} tensors, expected {2 * (len(sizes) - 1)}")
        return cls(enc, hidden, weights, meta.get("report"))
