"""Batched, differentiable forward kinematics of the Piper in torch, matching Drake.

The fixed transforms (joint frames on parent and child, grasp frame, base weld) and the
joint axes are read once from the Drake plant of a :class:`~jfto_drake.robot.Piper`.
Evaluation is pure batched tensor algebra: the six revolute motions are built in one
Rodrigues step for the whole batch, then composed down the chain (a fixed loop of 8
joints, never over the batch). Frames as in :mod:`jfto_drake.robot.piper`; poses are
(...,4,4) homogeneous transforms, metres and radians.
"""
from __future__ import annotations

import numpy as np
import torch

from .piper import ARM_JOINTS, FINGER_JOINTS, GRASP_FRAME, LINK_NAMES, Piper


def _hat(a: np.ndarray) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=float)


class PiperTorchFK:
    """Torch FK of a :class:`Piper` (poses of every link, G, sphere centres, Jacobian).

    Args:
        piper: the model whose plant supplies the fixed transforms.
        dtype: torch dtype of the outputs (float64 matches Drake to ~1e-15).
        device: torch device (CPU by default).
    """

    def __init__(self, piper: Piper, dtype: torch.dtype = torch.float64, device: str | torch.device = "cpu"):
        plant, model = piper.plant, piper.model_instance
        self.dtype, self.device = dtype, torch.device(device)
        self.link_names: tuple[str, ...] = LINK_NAMES
        self._L = {n: i for i, n in enumerate(LINK_NAMES)}
        t = lambda a: torch.as_tensor(np.asarray(a, dtype=float), dtype=dtype, device=self.device)  # noqa: E731

        base = plant.GetBodyByName("base_link", model)
        self._X_WBase = t(plant.CalcRelativeTransform(plant.CreateDefaultContext(), plant.world_frame(),
                                                      base.body_frame()).GetAsMatrix4())
        parents, R_PJ, p_PJ, R_JC, p_JC, axes = [], [], [], [], [], []
        for name in ARM_JOINTS + FINGER_JOINTS:
            j = plant.GetJointByName(name, model)
            if j.child_body().name() != LINK_NAMES[len(parents) + 1]:
                raise ValueError(f"unexpected kinematic tree at {name}: child {j.child_body().name()}")
            X_PJ = j.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix4()
            X_CJ = j.frame_on_child().GetFixedPoseInBodyFrame().GetAsMatrix4()
            X_JC = np.linalg.inv(X_CJ)
            parents.append(self._L[j.parent_body().name()])
            R_PJ.append(X_PJ[:3, :3]); p_PJ.append(X_PJ[:3, 3])
            R_JC.append(X_JC[:3, :3]); p_JC.append(X_JC[:3, 3])
            ax = j.revolute_axis() if name in ARM_JOINTS else j.translation_axis()
            axes.append(np.asarray(ax, dtype=float) / np.linalg.norm(ax))
        self._parents = parents
        self._R_PJ, self._p_PJ = t(np.stack(R_PJ)), t(np.stack(p_PJ))
        self._R_JC, self._p_JC = t(np.stack(R_JC)), t(np.stack(p_JC))
        self._axes = t(np.stack(axes))  # (8,3) in the joint frames
        K = np.stack([_hat(a) for a in axes[:6]])
        self._K, self._K2 = t(K), t(K @ K)  # (6,3,3)
        X_6G = plant.GetFrameByName(GRASP_FRAME, model).GetFixedPoseInBodyFrame().GetAsMatrix4()
        self._R_6G, self._p_6G = t(X_6G[:3, :3]), t(X_6G[:3, 3])
        spheres = piper.sphere_set
        self._sphere_link = torch.as_tensor([self._L[n] for n in spheres.link_names], device=self.device)
        self._sphere_c = t(spheres.centers_L)
        self.radii: torch.Tensor = t(spheres.radii)  #: (S,) sphere radii, m
        self.max_opening = piper.max_opening

    # ------------------------------------------------------------------ core
    def _check_q(self, q: torch.Tensor) -> torch.Tensor:
        if not isinstance(q, torch.Tensor):
            q = torch.as_tensor(q, dtype=self.dtype, device=self.device)
        if q.ndim != 2 or q.shape[1] != 6:
            raise ValueError(f"q must be a (B,6) tensor of arm joint angles (rad), got shape {tuple(q.shape)}")
        return q.to(self.dtype)

    def _opening(self, opening, B: int) -> torch.Tensor:
        o = torch.as_tensor(opening, dtype=self.dtype, device=self.device)
        if o.ndim == 0:
            o = o.expand(B)
        if o.shape != (B,):
            raise ValueError(f"opening must be a scalar or a ({B},) tensor, got shape {tuple(o.shape)}")
        if bool(((o < 0) | (o > self.max_opening + 1e-12)).any()):
            raise ValueError(f"gripper opening must be in [0, {self.max_opening}] m")
        return o

    def _chain(self, q: torch.Tensor, opening=0.0, with_fingers: bool = True):
        """Rotations (B,L,3,3) and positions (B,L,3) of every link in W (fingers optional)."""
        B = q.shape[0]
        s, c = torch.sin(q)[..., None, None], torch.cos(q)[..., None, None]
        eye = torch.eye(3, dtype=self.dtype, device=self.device)
        R_m = eye + s * self._K + (1 - c) * self._K2  # (B,6,3,3) joint motions
        R_PC = self._R_PJ[:6] @ R_m @ self._R_JC[:6]  # (B,6,3,3)
        p_PC = self._p_PJ[:6] + (self._R_PJ[:6] @ (R_m @ self._p_JC[:6, :, None]))[..., 0]  # (B,6,3)
        R = [self._X_WBase[:3, :3].expand(B, 3, 3)]
        p = [self._X_WBase[:3, 3].expand(B, 3)]
        for i in range(6):
            Rp, pp = R[self._parents[i]], p[self._parents[i]]
            R.append(Rp @ R_PC[:, i])
            p.append(pp + (Rp @ p_PC[:, i, :, None])[..., 0])
        if with_fingers:
            o = self._opening(opening, B)
            d = torch.stack([-o / 2, o / 2], dim=1)  # joint7, joint8 coordinates (B,2)
            R_f = self._R_PJ[6:] @ self._R_JC[6:]  # (2,3,3) constant
            p_f = self._p_PJ[6:] + (self._R_PJ[6:] @ (self._axes[6:, :, None] * d[:, :, None, None]
                                                      + self._p_JC[6:, :, None]))[..., 0]  # (B,2,3)
            for k in range(2):
                Rp, pp = R[self._parents[6 + k]], p[self._parents[6 + k]]
                R.append(Rp @ R_f[k])
                p.append(pp + (Rp @ p_f[:, k, :, None])[..., 0])
        return torch.stack(R, dim=1), torch.stack(p, dim=1)

    @staticmethod
    def _to_pose(R: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        top = torch.cat([R, p[..., None]], dim=-1)
        bottom = torch.zeros_like(top[..., :1, :])
        bottom[..., 0, 3] = 1.0
        return torch.cat([top, bottom], dim=-2)

    # ------------------------------------------------------------------ public
    def link_poses(self, q: torch.Tensor, opening=0.0) -> torch.Tensor:
        """(B,L,4,4) poses X_WL of the links ``link_names`` (base_link..link8)."""
        R, p = self._chain(self._check_q(q), opening)
        return self._to_pose(R, p)

    def X_WG(self, q: torch.Tensor) -> torch.Tensor:
        """(B,4,4) pose of the grasp frame G in W."""
        R, p = self._chain(self._check_q(q), with_fingers=False)
        R6, p6 = R[:, 6], p[:, 6]
        return self._to_pose(R6 @ self._R_6G, p6 + R6 @ self._p_6G)

    def _joint_axes(self, R: torch.Tensor, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Axes (B,6,3) and origins (B,6,3) in W of the arm joints, from ``_chain``'s R, p."""
        parents = self._parents[:6]
        R_par, p_par = R[:, parents], p[:, parents]  # (B,6,3,3), (B,6,3)
        w = (R_par @ self._R_PJ[:6] @ self._axes[:6, :, None])[..., 0]
        p_J = p_par + (R_par @ self._p_PJ[:6, :, None])[..., 0]
        return w, p_J

    @property
    def X_6G(self) -> np.ndarray:
        """(4, 4) pose of the grasp frame G in link6 (fixed)."""
        X = np.eye(4)
        X[:3, :3] = self._R_6G.cpu().numpy()
        X[:3, 3] = self._p_6G.cpu().numpy()
        return X

    def joint_moves_link(self) -> np.ndarray:
        """(6, L) bool: arm joint j moves link ``link_names[L]`` (j is one of L's ancestors)."""
        out = np.zeros((6, len(self.link_names)), dtype=bool)
        for L in range(1, len(self.link_names)):
            k = L - 1                       # the joint whose child is link L
            while True:
                if k < 6:
                    out[k, L] = True
                parent = self._parents[k]
                if parent == 0:
                    break
                k = parent - 1
        return out

    def link_poses_and_joint_axes(self, q: torch.Tensor, opening=0.0):
        """Link poses (B,L,4,4) as :meth:`link_poses`, with the arm joints' axes (B,6,3) and
        origins (B,6,3) in W: a point ``c`` fixed to link L moves with ``dc/dq_j =
        w_j x (c - p_j)`` where ``joint_moves_link()[j, L]``, else 0 (fingers at a fixed opening)."""
        R, p = self._chain(self._check_q(q), opening)
        w, p_J = self._joint_axes(R, p)
        return self._to_pose(R, p), w, p_J

    def link_poses_and_joint_axes_np(self, q: np.ndarray, opening: float = 0.0):
        """:meth:`link_poses_and_joint_axes` in float64 numpy for one batch ``q`` (B, 6) and one scalar
        ``opening`` (no autograd): the same chain, without torch's per-operation overhead (a solver
        calls it once per cost evaluation; ``tests/test_robot_kinematics.py`` checks it against the torch
        form)."""
        q = np.asarray(q, np.float64)
        if q.ndim != 2 or q.shape[1] != 6:
            raise ValueError(f"q must be a (B,6) array of arm joint angles (rad), got shape {q.shape}")
        o = float(opening)
        if not 0.0 <= o <= self.max_opening + 1e-12:
            raise ValueError(f"gripper opening must be in [0, {self.max_opening}] m")
        k = self._np_constants()
        B = q.shape[0]
        s, c = np.sin(q)[..., None, None], np.cos(q)[..., None, None]
        R_m = np.eye(3) + s * k["K"] + (1 - c) * k["K2"]                       # (B,6,3,3)
        R_PC = k["R_PJ"][:6] @ R_m @ k["R_JC"][:6]
        p_PC = k["p_PJ"][:6] + (k["R_PJ"][:6] @ (R_m @ k["p_JC"][:6, :, None]))[..., 0]
        L = len(self.link_names)
        R = np.empty((B, L, 3, 3))
        p = np.empty((B, L, 3))
        R[:, 0], p[:, 0] = k["R_WB"], k["p_WB"]
        par = self._parents
        for i in range(6):
            Rp = R[:, par[i]]
            R[:, i + 1] = Rp @ R_PC[:, i]
            p[:, i + 1] = p[:, par[i]] + (Rp @ p_PC[:, i, :, None])[..., 0]
        for f, d in ((0, -o / 2), (1, o / 2)):
            Rp = R[:, par[6 + f]]
            R[:, 7 + f] = Rp @ k["R_f"][f]
            p[:, 7 + f] = p[:, par[6 + f]] + Rp @ (k["p_f0"][f] + k["p_f1"][f] * d)
        R_par, p_par = R[:, par[:6]], p[:, par[:6]]
        w = (R_par @ k["w_J"][:, :, None])[..., 0]
        p_J = p_par + (R_par @ k["p_PJ"][:6, :, None])[..., 0]
        X = np.zeros((B, L, 4, 4))
        X[..., :3, :3], X[..., :3, 3], X[..., 3, 3] = R, p, 1.0
        return X, w, p_J

    def _np_constants(self) -> dict:
        k = getattr(self, "_np_k", None)
        if k is None:
            n = lambda a: a.detach().cpu().numpy().astype(np.float64)  # noqa: E731
            R_PJ, p_PJ, R_JC, p_JC, axes = n(self._R_PJ), n(self._p_PJ), n(self._R_JC), n(self._p_JC), n(self._axes)
            k = {"K": n(self._K), "K2": n(self._K2), "R_PJ": R_PJ, "p_PJ": p_PJ, "R_JC": R_JC, "p_JC": p_JC,
                 "R_WB": n(self._X_WBase)[:3, :3], "p_WB": n(self._X_WBase)[:3, 3],
                 "R_f": R_PJ[6:] @ R_JC[6:],                                       # finger links' rotations
                 "p_f0": p_PJ[6:] + (R_PJ[6:] @ p_JC[6:, :, None])[..., 0],        # at opening 0
                 "p_f1": (R_PJ[6:] @ axes[6:, :, None])[..., 0],                   # per metre of joint travel
                 "w_J": (R_PJ[:6] @ axes[:6, :, None])[..., 0]}                    # axes in the parents' frames
            self._np_k = k
        return k

    def X_WG_and_jacobian(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,4,4) X_WG and (B,6,6) spatial Jacobian J_V_WG (rows omega; v of G's origin,
        in W, as Drake's CalcJacobianSpatialVelocity), columns joint1..joint6."""
        q = self._check_q(q)
        R, p = self._chain(q, with_fingers=False)
        R6, p6 = R[:, 6], p[:, 6]
        p_G = p6 + R6 @ self._p_6G
        w, p_J = self._joint_axes(R, p)
        v = torch.cross(w, p_G[:, None, :] - p_J, dim=-1)
        J = torch.cat([w, v], dim=-1).transpose(1, 2)  # (B,6,6)
        return self._to_pose(R6 @ self._R_6G, p_G), J

    def jacobian_G(self, q: torch.Tensor) -> torch.Tensor:
        """(B,6,6) spatial Jacobian of G (see :meth:`X_WG_and_jacobian`)."""
        return self.X_WG_and_jacobian(q)[1]

    def sphere_centers_W(self, q: torch.Tensor, opening=0.0) -> torch.Tensor:
        """(B,S,3) centres in W of the sphere set (fingers at ``opening``, m)."""
        R, p = self._chain(self._check_q(q), opening)
        Rs, ps = R[:, self._sphere_link], p[:, self._sphere_link]  # (B,S,3,3), (B,S,3)
        return ps + (Rs @ self._sphere_c[:, :, None])[..., 0]
