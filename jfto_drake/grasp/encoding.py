"""Fourier positional encoding E of a grasp pose X_OG (paper Sec. IV-D), numpy and torch.

The pose is first turned into a vector u:

- position: ``p_hat = (p_OG - center) / (2 * half_width)``, so the training domain (the
  object's bounding box grown by the gripper's reach) maps into [-0.5, 0.5]^3;
- rotation, by ``rotation``:
  - ``"matrix"`` (EncodingCfg's default): the 9 entries of R_OG divided by 2
    (continuous in the pose);
  - ``"rotvec"``: the paper's axis-angle vector phi divided by 2 pi (jumps from phi to
    about -phi as the angle crosses pi: the same rotation gets two far-apart codes);
  - ``"rotvec+matrix"``: both;
  - ``"axes"``: z_G / 2 and the 6 distinct entries of y_G y_G^T / 2 (columns of R_OG):
    continuous, and the same code for X and the finger-swapped X Rz(pi) (y_G and x_G
    change sign, z_G does not), so the classifier is invariant to which finger is which
    (the parallel gripper's symmetry; the check accepts 95-97 % of swapped GPG grasps,
    the rest hit the palm, whose box is off-centre by 4.7 mm in x). GraspModelCfg's
    default.

Each entry u_d is mapped to ``[sin(2^k pi u_d), cos(2^k pi u_d)]`` for k = 0..K_d-1
(``n_bands_pos`` for positions, ``n_bands_rot`` for rotations) and the raw u is kept
too (with every |u_d| < 1 the k = 0 pair alone is one-to-one, and the raw u keeps a
pose far outside the domain from aliasing onto one inside). With the paper's choice
(``rotation="rotvec"``, equal bands K, no raw input) this is exactly its e = 12K
encoding. The feature map is written as ``U = u @ A`` with a fixed frequency matrix A
(D, M) so that the backward pass is one product.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

ROTATIONS = ("matrix", "rotvec", "rotvec+matrix", "axes")

_IU = np.array([0, 1, 2, 0, 0, 1]), np.array([0, 1, 2, 1, 2, 2])  # y_G y_G^T entries kept by "axes": 00 11 22 01 02 12


@dataclass(frozen=True)
class EncodingCfg:
    """Encoding settings; ``center`` (3,) and ``half_width`` (m) normalise positions."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    half_width: float = 0.1
    rotation: str = "matrix"
    n_bands_pos: int = 5
    n_bands_rot: int = 3
    include_input: bool = True

    def __post_init__(self) -> None:
        if self.rotation not in ROTATIONS:
            raise ValueError(f"rotation must be one of {ROTATIONS}, got {self.rotation!r}")
        if not (self.half_width > 0 and math.isfinite(self.half_width)):
            raise ValueError(f"half_width must be a positive length in metres, got {self.half_width}")
        if self.n_bands_pos < 1 or self.n_bands_rot < 1:
            raise ValueError("n_bands_pos and n_bands_rot must be >= 1")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["center"] = [float(c) for c in self.center]
        return d

    @property
    def n_rot(self) -> int:
        return {"matrix": 9, "rotvec": 3, "rotvec+matrix": 12, "axes": 9}[self.rotation]

    @property
    def dim_u(self) -> int:
        return 3 + self.n_rot

    def frequency_matrix(self) -> np.ndarray:
        """A (D, M): column m holds 2^k pi in the row of the entry it encodes."""
        cols = []
        for d in range(self.dim_u):
            K = self.n_bands_pos if d < 3 else self.n_bands_rot
            for k in range(K):
                c = np.zeros(self.dim_u)
                c[d] = (2.0**k) * math.pi
                cols.append(c)
        return np.stack(cols, axis=1)

    @property
    def dim(self) -> int:
        """Length e of E(X)."""
        M = 3 * self.n_bands_pos + self.n_rot * self.n_bands_rot
        return 2 * M + (self.dim_u if self.include_input else 0)


def pose_to_u(X_OG: np.ndarray, cfg: EncodingCfg) -> np.ndarray:
    """(N, 4, 4) -> u (N, D) (numpy)."""
    p = (X_OG[:, :3, 3] - np.asarray(cfg.center)) / (2 * cfg.half_width)
    parts = [p]
    if "rotvec" in cfg.rotation:
        from jfto_drake.geometry import so3_log

        parts.append(so3_log(X_OG[:, :3, :3]) / (2 * math.pi))
    if "matrix" in cfg.rotation:
        parts.append(X_OG[:, :3, :3].reshape(-1, 9) / 2)
    if cfg.rotation == "axes":
        y = X_OG[:, :3, 1]
        parts += [X_OG[:, :3, 2] / 2, y[:, _IU[0]] * y[:, _IU[1]] / 2]
    return np.concatenate(parts, axis=1)


def encode(X_OG: np.ndarray, cfg: EncodingCfg, A: np.ndarray | None = None) -> np.ndarray:
    """E(X_OG): (N, 4, 4) -> (N, e) (numpy)."""
    u = pose_to_u(X_OG, cfg)
    U = u @ (cfg.frequency_matrix() if A is None else A)
    parts = ([u] if cfg.include_input else []) + [np.sin(U), np.cos(U)]
    return np.concatenate(parts, axis=1)


def pose_to_u_torch(X_OG, cfg: EncodingCfg):
    """(N, 4, 4) tensor -> u (N, D), differentiable (rotvec via lie_torch.so3_log)."""
    import torch

    center = torch.as_tensor(cfg.center, dtype=X_OG.dtype)
    parts = [(X_OG[:, :3, 3] - center) / (2 * cfg.half_width)]
    if "rotvec" in cfg.rotation:
        from jfto_drake.geometry import lie_torch as GT

        parts.append(GT.so3_log(X_OG[:, :3, :3]) / (2 * math.pi))
    if "matrix" in cfg.rotation:
        parts.append(X_OG[:, :3, :3].reshape(-1, 9) / 2)
    if cfg.rotation == "axes":
        y = X_OG[:, :3, 1]
        parts += [X_OG[:, :3, 2] / 2, y[:, _IU[0].tolist()] * y[:, _IU[1].tolist()] / 2]
    return torch.cat(parts, dim=1)


def encode_torch(X_OG, cfg: EncodingCfg, A=None):
    """E(X_OG) for a tensor (N, 4, 4) -> (N, e), differentiable."""
    import torch

    u = pose_to_u_torch(X_OG, cfg)
    A_t = torch.as_tensor(cfg.frequency_matrix() if A is None else A, dtype=u.dtype)
    U = u @ A_t
    parts = ([u] if cfg.include_input else []) + [torch.sin(U), torch.cos(U)]
    return torch.cat(parts, dim=1)
