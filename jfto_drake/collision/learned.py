"""The paper's learned distance field (Sec. IV-E): a network trained on the scene cloud.

Model (instant-NGP style, no analytic prior): a multi-resolution feature grid over the
workspace box (``levels`` levels, cells from ``coarsest_cell`` down to ``finest_cell``
in geometric progression, ``features_per_level`` trainable features per node; a level
with more nodes than ``2**log2_table`` is stored in a hash table of that size, the
spatial hash of instant-NGP), trilinearly interpolated at the query point, concatenated
with the normalised position and fed to a small softplus MLP that outputs d (m). Every
feature and weight is trained by Adam from labelled samples; nothing of the exact field
is copied into the model.

Training data (from the cloud): the labels are the exact signed field
(:class:`ExactDistanceField`: the signed distance to the height-map solid, continuous and
1-Lipschitz, negative inside the table so that its gradient points out). Half of a
fixed pool of samples lies near the surfaces (cloud and inferred wall points plus
Gaussian offsets of random scale up to ``near_sigma``), half uniformly in the workspace
box (the cloud's box grown by ``pad``, above the solid's floor). The loss is a Huber
error (quadratic below ``huber_delta`` = 3 mm, linear above; plain L2 diverged from the
decimetre-sized initial errors at this learning rate, L1 left larger worst errors)
weighted by ``near_weight`` where |d| < 5 cm, plus an optional eikonal term
(|grad d| = 1; it did not help here). A quarter of every batch is drawn from the
currently worst-fitted samples (``hard_fraction``; the targets are on the largest
error). Outside the workspace box the field is ``d(clamp(p)) + |p - clamp(p)|`` (as the
grid field).

Accuracy against the exact field: see ``benchmarks/bench_learned_field.py`` (per scene
workspace and near-surface max / p99 / mean, where the worst errors lie) and issue 6's
closing note for the measured numbers. Doubling the budget (``steps=2000``, ~77 s CPU)
did not close the max gaps (bench, seed 0, load 10-15): workspace max cup 10.67 -> 10.44,
solder 9.51 -> 10.77, saw 10.96 -> 14.41, metertape 8.62 -> 10.07 mm (the 20000-sample max is
a noisy tail; the worst points lie inside the solid or near kinks); near max 5.45 -> 4.62,
5.60 -> 5.14, 5.34 -> 5.52, 5.46 -> 5.58 mm; on all 8 scenes workspace max 6.9-14.4 mm
and near max 4.5-7.1 mm at 2000 steps vs 5.7-11.0 / 4.8-6.3 mm at 1000. So the default
stays at 1000 steps.

Save/load: ``model.safetensors`` + ``config.json`` (format version below); a wrong
version or shape raises :class:`CheckpointError`.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from jfto_drake.collision.fields import DistanceField, ExactDistanceField
from jfto_drake.collision.solid import SceneCloudError, check_points
from jfto_drake.errors import CheckpointError, JftoError

FORMAT_VERSION = 2  # 2: multi-resolution (hashed) feature grid + MLP; 1 was Fourier features

_PRIMES = (1, 2654435761, 805459861)


@dataclass
class LearnedFieldConfig:
    """Network and training settings (one place for the defaults).

    Attributes:
        levels: resolution levels of the feature grid.
        coarsest_cell, finest_cell: cell of the coarsest / finest level, m.
        features_per_level: trainable features per grid node.
        log2_table: a level with more than 2**log2_table nodes is hashed into a table of
            that size (instant-NGP); smaller levels are dense.
        hidden: width of each hidden layer of the MLP.
        layers: number of hidden layers.
        steps: Adam steps.
        batch: points per step.
        lr: Adam learning rate (cosine-annealed to 0).
        near_sigma: largest std of the offsets of the near-surface samples, m.
        pad: the workspace box is the cloud's box grown by pad, m.
        near_weight: loss weight of samples with |d| < 5 cm (1 elsewhere).
        eikonal_weight: weight of the eikonal term (0: off).
        pool: number of labelled training samples (redrawn from at every step).
        loss: "l1", "huber" (quadratic below ``huber_delta``, linear above: weighs the
            larger of the small errors more than l1 without l2's blow-up on the early,
            decimetre-sized errors) or "l2" (squared error in cm units).
        huber_delta: the Huber loss's switch point, m.
        hard_fraction: fraction of each batch drawn from the currently worst-fitted
            samples (hard-example mining: every 50 steps the errors of 16 batches of the
            pool are evaluated and the worst 1/8 kept), 0 to disable.
    """

    levels: int = 6
    coarsest_cell: float = 0.16
    finest_cell: float = 0.005
    features_per_level: int = 2
    log2_table: int = 19
    hidden: int = 64
    layers: int = 2
    steps: int = 1000
    batch: int = 8192
    lr: float = 1e-2
    near_sigma: float = 0.05
    pad: float = 0.3
    near_weight: float = 3.0
    eikonal_weight: float = 0.0
    pool: int = 400_000
    loss: str = "huber"
    huber_delta: float = 0.003
    hard_fraction: float = 0.25

    def cells(self) -> np.ndarray:
        """(levels,) cell size of every level, coarse to fine, m."""
        if self.levels == 1:
            return np.array([self.finest_cell])
        return np.geomspace(self.coarsest_cell, self.finest_cell, self.levels)


class LearnedFieldConfigError(JftoError, ValueError):
    """A :class:`LearnedFieldConfig` value is out of range."""


def _check_config(cfg: LearnedFieldConfig) -> None:
    if cfg.levels < 1 or cfg.features_per_level < 1 or cfg.layers < 0 or cfg.hidden < 1:
        raise LearnedFieldConfigError(f"levels, features_per_level, hidden must be >= 1 and layers >= 0, got {cfg}")
    if not (0 < cfg.finest_cell <= cfg.coarsest_cell):
        raise LearnedFieldConfigError(f"need 0 < finest_cell <= coarsest_cell (m), got {cfg.finest_cell}, {cfg.coarsest_cell}")
    if cfg.pool < 2 or not 1 <= cfg.log2_table <= 30:
        raise LearnedFieldConfigError(f"need pool >= 2 and 1 <= log2_table <= 30, got {cfg.pool}, {cfg.log2_table}")
    if cfg.loss not in ("l1", "l2", "huber") or not cfg.huber_delta > 0:
        raise LearnedFieldConfigError(f"loss must be 'l1', 'l2' or 'huber' (huber_delta > 0), got {cfg.loss!r}, "
                                      f"{cfg.huber_delta}")
    if not 0.0 <= cfg.hard_fraction < 1.0:
        raise LearnedFieldConfigError(f"hard_fraction must be in [0, 1), got {cfg.hard_fraction}")
    if cfg.steps < 1 or cfg.batch < 1 or not cfg.lr > 0:
        raise LearnedFieldConfigError(f"steps, batch must be >= 1 and lr > 0, got {cfg.steps}, {cfg.batch}, {cfg.lr}")


def _build_net(cfg: LearnedFieldConfig, seed: int, lo: np.ndarray, hi: np.ndarray):  # noqa: ANN202
    """The model for the workspace box [lo, hi] (m)."""
    import torch
    from torch import nn

    _check_config(cfg)
    g = torch.Generator().manual_seed(seed)
    table = 2 ** cfg.log2_table

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.lo_W = np.asarray(lo, dtype=np.float64).reshape(3)  # workspace box, m (in config.json)
            self.hi_W = np.asarray(hi, dtype=np.float64).reshape(3)
            self.cells = [float(c) for c in cfg.cells()]
            ext = self.hi_W - self.lo_W
            self.dims, self.hashed = [], []
            tables = []
            for c in self.cells:
                n = np.ceil(ext / c).astype(np.int64) + 1
                size = int(np.prod(n))
                self.dims.append(n.tolist())
                self.hashed.append(size > table)
                rows = table if size > table else size
                tables.append(nn.Parameter(1e-4 * (2 * torch.rand(rows, cfg.features_per_level, generator=g) - 1)))
            self.tables = nn.ParameterList(tables)
            dims = [3 + cfg.levels * cfg.features_per_level] + [cfg.hidden] * cfg.layers
            mods: list = []
            for a, b in zip(dims[:-1], dims[1:]):
                mods += [nn.Linear(a, b), nn.Softplus(beta=100.0)]
            mods.append(nn.Linear(dims[-1], 1))
            self.mlp = nn.Sequential(*mods)

        def encode(self, p):  # noqa: ANN001, ANN202
            """(N, 3) -> (N, 3 + levels * F): normalised position and grid features."""
            lo = torch.as_tensor(self.lo_W, dtype=p.dtype)
            hi = torch.as_tensor(self.hi_W, dtype=p.dtype)
            pc = torch.minimum(torch.maximum(p, lo), hi)
            parts = [2 * (pc - lo) / (hi - lo) - 1]
            for c, n, hashed, tab in zip(self.cells, self.dims, self.hashed, self.tables):
                u = (pc - lo) / c
                i0 = torch.clamp(u.detach().floor(), max=torch.tensor(n, dtype=p.dtype) - 2).clamp(min=0)
                f = u - i0                                          # (N, 3) in [0, 1]
                i0 = i0.long()
                acc = 0
                for corner in range(8):
                    o = [(corner >> k) & 1 for k in range(3)]
                    ix, iy, iz = i0[:, 0] + o[0], i0[:, 1] + o[1], i0[:, 2] + o[2]
                    if hashed:
                        idx = (ix * _PRIMES[0]) ^ (iy * _PRIMES[1]) ^ (iz * _PRIMES[2])
                        idx = idx & (table - 1)
                    else:
                        idx = ix + n[0] * (iy + n[1] * iz)
                    w = 1
                    for k in range(3):
                        w = w * (f[:, k] if o[k] else 1 - f[:, k])
                    acc = acc + w[:, None] * tab[idx].to(p.dtype)
                parts.append(acc)
            return torch.cat(parts, dim=-1), p - pc

        def forward(self, p):  # noqa: ANN001, ANN202
            """(N, 3) -> (N,) signed distance, m. Outside the box: d(clamp p) + |p - clamp p|."""
            z, off = self.encode(p)
            d = self.mlp(z.to(self.mlp[0].weight.dtype)).squeeze(-1).to(p.dtype)
            return d + off.norm(dim=-1)

    torch.manual_seed(seed)
    return Net()


def _training_pool(exact: ExactDistanceField, lo: np.ndarray, hi: np.ndarray, cfg: LearnedFieldConfig,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) samples in W (m) and their exact signed distances (P,), m."""
    n_near = cfg.pool // 2
    near = exact.surface_W[rng.integers(0, len(exact.surface_W), n_near)]
    near = near + rng.normal(size=near.shape) * (cfg.near_sigma * rng.uniform(0, 1, (n_near, 1)))
    near = np.clip(near, lo, hi)
    uni = rng.uniform(lo, hi, size=(cfg.pool - n_near, 3))
    X = np.concatenate([near, uni])
    return X, exact.distance(X)


class LearnedDistanceField(DistanceField):
    """A trained network d(p_W) (m); same interface as the exact field."""

    def __init__(self, net, cfg: LearnedFieldConfig, seed: int = 0) -> None:  # noqa: ANN001
        self.net = net.double().eval()
        self.cfg = cfg
        self.seed = seed
        for prm in self.net.parameters():
            prm.requires_grad_(False)

    @classmethod
    def fit(
        cls,
        points_W: np.ndarray,
        seed: int = 0,
        config: LearnedFieldConfig | None = None,
        exact: ExactDistanceField | None = None,
        progress: Callable[[int, int, dict], None] | None = None,
    ) -> "LearnedDistanceField":
        """Train on the scene cloud (float32 training, float64 queries).

        Args:
            points_W: (M, 3) scene cloud in W, m.
            seed: seeds the network and the sampling.
            config: :class:`LearnedFieldConfig` (defaults if None).
            exact: a ready exact field of the same cloud (built if None).
            progress: ``progress(done, total, {"loss": ...})`` every 50 steps.
        """
        import torch

        cfg = config or LearnedFieldConfig()
        _check_config(cfg)
        p = check_points(points_W, "scene_points_W")
        if len(p) == 0:
            raise SceneCloudError("scene_points_W is empty; give at least one point")
        exact = exact or ExactDistanceField(p)
        rng = np.random.default_rng(seed)
        lo, hi = p.min(axis=0) - cfg.pad, p.max(axis=0) + cfg.pad
        if exact.solid is not None:
            lo[2] = max(lo[2], exact.solid.floor_z)
        X, Y = _training_pool(exact, lo, hi, cfg, rng)
        net = _build_net(cfg, seed, lo, hi).float()
        Xt, Yt = torch.as_tensor(X, dtype=torch.float32), torch.as_tensor(Y, dtype=torch.float32)
        opt = torch.optim.Adam([{"params": list(net.tables.parameters()), "eps": 1e-15},
                                {"params": list(net.mlp.parameters()), "weight_decay": 1e-6}], lr=cfg.lr)
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt, lambda s: 0.5 * (1 + np.cos(np.pi * min(s, cfg.steps) / cfg.steps)) * min(1.0, (s + 1) / 50))
        gen = torch.Generator().manual_seed(seed)
        n_hard = int(round(cfg.hard_fraction * cfg.batch))
        hard = None
        for step in range(cfg.steps):
            if n_hard and step % 50 == 0 and step >= 100:  # refresh the worst-fitted samples
                with torch.no_grad():
                    cand = torch.randint(0, len(Xt), (16 * cfg.batch,), generator=gen)
                    err = (net(Xt[cand]) - Yt[cand]).abs() * (1.0 + (cfg.near_weight - 1.0) * (Yt[cand].abs() < 0.05))
                    hard = cand[torch.topk(err, 2 * cfg.batch).indices]
            idx = torch.randint(0, len(Xt), (cfg.batch,), generator=gen)
            if hard is not None:
                idx[:n_hard] = hard[torch.randint(0, len(hard), (n_hard,), generator=gen)]
            x, y = Xt[idx], Yt[idx]
            if cfg.eikonal_weight > 0:
                x = x.clone().requires_grad_(True)
            d = net(x)
            w = 1.0 + (cfg.near_weight - 1.0) * (y.abs() < 0.05)
            e = d - y
            # l2 in units of 1 cm (so that its gradient is of the l1's scale near 1 cm errors)
            if cfg.loss == "l1":
                per = e.abs()
            elif cfg.loss == "huber":
                a, dl = e.abs(), cfg.huber_delta
                per = torch.where(a < dl, 0.5 * e * e / dl, a - 0.5 * dl)
            else:
                per = 100.0 * e * e
            loss = (w * per).mean()
            if cfg.eikonal_weight > 0:
                (gx,) = torch.autograd.grad(d.sum(), x, create_graph=True)
                loss = loss + cfg.eikonal_weight * ((gx.norm(dim=-1) - 1.0) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            if progress is not None and (step % 50 == 0 or step == cfg.steps - 1):
                progress(step + 1, cfg.steps, {"loss": float(loss.detach())})
        return cls(net, cfg, seed)

    # ------------------------------------------------------------------ queries
    def distance_torch(self, p_W: "torch.Tensor") -> "torch.Tensor":
        """Differentiable (..., 3) -> (...,), m."""
        return self.net(p_W.reshape(-1, 3)).reshape(p_W.shape[:-1])

    def distance_and_gradient(self, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import torch

        p = torch.as_tensor(check_points(p_W, "p_W")).requires_grad_(True)
        d = self.distance_torch(p)
        (g,) = torch.autograd.grad(d.sum(), p)
        return d.detach().numpy(), g.numpy()

    # ------------------------------------------------------------- save / load
    def save(self, directory: str | Path) -> None:
        """Write ``model.safetensors`` and ``config.json`` into ``directory``."""
        from safetensors.torch import save_file

        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        save_file({k: v.contiguous() for k, v in self.net.state_dict().items()}, str(out / "model.safetensors"))
        (out / "config.json").write_text(json.dumps(
            {"format": "jfto_learned_distance_field", "format_version": FORMAT_VERSION,
             "seed": self.seed, "lo_W": self.net.lo_W.tolist(), "hi_W": self.net.hi_W.tolist(),
             "config": asdict(self.cfg)}, indent=2))

    @classmethod
    def load(cls, directory: str | Path) -> "LearnedDistanceField":
        """Read a field written by :meth:`save`; CheckpointError on a wrong version or shape."""
        from safetensors.torch import load_file

        d = Path(directory)
        try:
            meta = json.loads((d / "config.json").read_text())
            state = load_file(str(d / "model.safetensors"))
        except FileNotFoundError as e:
            raise CheckpointError(f"learned distance field not found in {d}: {e}") from e
        if meta.get("format_version") != FORMAT_VERSION:
            raise CheckpointError(
                f"{d / 'config.json'}: format_version {meta.get('format_version')} is not {FORMAT_VERSION}; retrain the field")
        try:
            cfg = LearnedFieldConfig(**meta["config"])
            lo, hi = np.asarray(meta["lo_W"], dtype=np.float64), np.asarray(meta["hi_W"], dtype=np.float64)
            if lo.shape != (3,) or hi.shape != (3,):
                raise ValueError(f"lo_W, hi_W must be 3 numbers each, got {lo.shape}, {hi.shape}")
            net = _build_net(cfg, int(meta.get("seed", 0)), lo, hi).double()
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{d / 'config.json'} is not a valid learned-field config: {e}") from e
        try:
            net.load_state_dict(state)
        except RuntimeError as e:
            raise CheckpointError(f"{d / 'model.safetensors'} does not match its config: {e}") from e
        return cls(net, cfg, int(meta.get("seed", 0)))
