"""Training data of the feasibility classifier: GPG positives, hard and soft negatives.

- Hard negatives (paper Sec. IV-D): ``X exp(eps)`` for a valid grasp X and
  ``eps ~ N(0, Sigma_small)`` in se(3), twist order (rho, phi) in the grasp frame G,
  ``Sigma_small = diag(sigma_t^2 I_3, sigma_r^2 I_3)`` with the defaults
  sigma_t = 0.01 m and sigma_r = 0.15 rad (8.6 deg), drawn at each scale c of
  ``hard_scales`` (covariance c^2 Sigma_small; default c = 1 and 0.35, so that some
  negatives lie just outside the valid set).
- Soft negatives: positions uniform in the object's bounding box grown by the
  gripper's reach, rotations uniform (Haar).

Every negative is re-tested with the independent :func:`check_grasp`; those that pass
are relabelled positive (``labels`` says which). Positives are augmented with the
finger-swapped copy ``X Rz(pi)`` (the gripper is symmetric, so it is the same grasp),
kept only when the check accepts it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jfto_drake import geometry as G

from .check import check_grasp
from .criteria import GraspCriteria
from .gripper import GripperDims

KIND_POS, KIND_HARD, KIND_SOFT = 0, 1, 2

_RZ_PI = np.diag([-1.0, -1.0, 1.0, 1.0])


@dataclass
class GraspDataset:
    """Poses X_OG (N,4,4), labels (N,) in {0,1}, kind (N,) (0 GPG, 1 hard, 2 soft),
    group (N,) index of the GPG grasp a sample came from (-1 for soft negatives), scale
    (N,) the c of a hard negative's c^2 Sigma_small (0 for the other kinds)."""

    X_OG: np.ndarray
    labels: np.ndarray
    kind: np.ndarray
    group: np.ndarray
    n_relabelled: int
    scale: np.ndarray | None = None

    def subset(self, mask: np.ndarray) -> "GraspDataset":
        return GraspDataset(self.X_OG[mask], self.labels[mask], self.kind[mask], self.group[mask], self.n_relabelled,
                            None if self.scale is None else self.scale[mask])


def finger_swapped(X_OG: np.ndarray) -> np.ndarray:
    """X_OG Rz(pi): the same physical grasp with the fingers' roles swapped."""
    return X_OG @ _RZ_PI


def hard_negatives(X_OG: np.ndarray, n_per: int, sigma_t: float, sigma_r: float, rng: np.random.Generator,
                   scales: tuple[float, ...] = (1.0,)):
    """(K*n_per*len(scales), 4, 4) poses X exp(eps), eps ~ N(0, (c Sigma_small)) for each
    scale c in ``scales``, and their parent indices."""
    K = len(X_OG)
    sig = np.array([sigma_t] * 3 + [sigma_r] * 3)
    Xs, parents = [], []
    for c in scales:
        eps = rng.standard_normal((K * n_per, 6)) * (c * sig)
        parent = np.repeat(np.arange(K), n_per)
        Xs.append(G.perturb(X_OG[parent], eps))
        parents.append(parent)
    return np.concatenate(Xs), np.concatenate(parents)


def soft_negatives(points_O: np.ndarray, margin: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 4, 4) poses uniform in the bounding box of points_O grown by margin (m), Haar rotations."""
    lo, hi = points_O.min(0) - margin, points_O.max(0) + margin
    p = lo + (hi - lo) * rng.random((n, 3))
    return G.make_pose(G.random_rotations(n, rng), p)


def build_dataset(
    X_pos: np.ndarray,
    points_O: np.ndarray,
    normals_O: np.ndarray,
    dims: GripperDims,
    criteria: GraspCriteria,
    seed: int = 0,
    n_hard_per: int = 4,
    soft_ratio: float = 4.0,
    sigma_t: float = 0.01,
    sigma_r: float = 0.15,
    hard_scales: tuple[float, ...] = (1.0,),
) -> GraspDataset:
    """Positives (with finger-swapped copies), hard and soft negatives, labelled by the check."""
    rng = np.random.default_rng(seed)
    K = len(X_pos)
    if K == 0:
        raise ValueError("no positive grasps: GPG found none on this object (too wide for the gripper?)")
    sw = finger_swapped(X_pos)
    sw_ok = check_grasp(sw, points_O, dims, criteria=criteria, normals_O=normals_O, every_test=False).valid
    P_all = np.concatenate([X_pos, sw[sw_ok]])
    g_all = np.concatenate([np.arange(K), np.arange(K)[sw_ok]])
    H, parent = hard_negatives(P_all, n_hard_per, sigma_t, sigma_r, rng, hard_scales)
    S = soft_negatives(points_O, dims.reach, int(soft_ratio * len(P_all)), rng)
    neg = np.concatenate([H, S])
    neg_label = check_grasp(neg, points_O, dims, criteria=criteria, normals_O=normals_O,
                            every_test=False).valid.astype(float)
    X = np.concatenate([P_all, neg])
    labels = np.concatenate([np.ones(len(P_all)), neg_label])
    kind = np.concatenate([np.full(len(P_all), KIND_POS), np.full(len(H), KIND_HARD), np.full(len(S), KIND_SOFT)])
    group = np.concatenate([g_all, g_all[parent], np.full(len(S), -1)])
    scale = np.concatenate([np.zeros(len(P_all)), np.repeat(np.asarray(hard_scales, float), len(P_all) * n_hard_per),
                            np.zeros(len(S))])
    return GraspDataset(X, labels, kind, group, int(neg_label.sum()), scale)


def split_by_group(ds: GraspDataset, holdout: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Boolean train/test masks holding out a fraction of GPG grasps with all their
    perturbations, and the same fraction of soft negatives."""
    rng = np.random.default_rng(seed + 1)
    groups = np.unique(ds.group[ds.group >= 0])
    test_groups = rng.choice(groups, size=int(round(holdout * len(groups))), replace=False)
    test = np.isin(ds.group, test_groups)
    soft = np.flatnonzero(ds.group < 0)
    test[rng.choice(soft, size=int(round(holdout * len(soft))), replace=False)] = True
    return ~test, test


def auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney statistic, ties counted half)."""
    from scipy.stats import rankdata

    pos, neg = labels > 0.5, labels <= 0.5
    n1, n0 = pos.sum(), neg.sum()
    if n1 == 0 or n0 == 0:
        return float("nan")
    r = rankdata(scores)
    return float((r[pos].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))
