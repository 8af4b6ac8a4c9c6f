"""The paper's learned distance field (Sec. IV-E): a network trained on the scene cloud.

Model (instant-NGP style, no analytic prior): a multi-resolution feature grid over the
workspace box (``levels`` levels, cells from ``coarsest_cell`` down to ``finest_cell``
in geometric progression, ``features_per_level`` trainable features per node,
:class:`~jfto_drake.collision.learned_grid.FeatureGrid`), trilinearly interpolated at the
query point, concatenated with the normalised position and fed to a small softplus MLP
that outputs d (m). The coarse levels (at most ``dense_max_nodes`` nodes) are dense over
the whole box. The fine levels (by default 13.5, 8.2 and 5 mm) are stored only in a *narrow
band*: the blocks of 2 x 2 x 2 nodes within ``band`` = 5 cm of the scene's surface
samples, one row per node, so no two nodes share features (format 2 hashed them into
2**19 rows, up to 40 nodes per row at 5 mm, and the collisions were what training could
not resolve); beyond the band the fine features fade to 0 over one cell and the coarse
levels carry the field. Every feature and weight is trained by Adam from labelled
samples; nothing of the exact field is copied into the model.

Training data (from the cloud): the labels are the exact signed field
(:class:`ExactDistanceField`: the signed distance to the height-map solid, continuous and
1-Lipschitz, negative inside the table so that its gradient points out). Half of a
fixed pool of ``pool`` = 3 M samples lies near the surfaces (cloud and inferred wall
points plus Gaussian offsets of random scale up to ``near_sigma``), half uniformly in the
workspace box (the cloud's box grown by ``pad``, above the solid's floor); the band's
1-3 M fine nodes need millions of labels (a 0.4 M pool left the near-surface p99 at
2.3 mm, noise of nodes seen by few samples). The loss is a Huber error (quadratic below
``huber_delta`` = 3 mm, linear above; plain L2 diverged from the decimetre-sized initial
errors at this learning rate, L1 left larger worst errors) weighted by ``near_weight``
where |d| < 5 cm, plus an optional eikonal term (|grad d| = 1; it did not help). A
quarter of every batch is drawn from the currently worst-fitted samples
(``hard_fraction``; the targets are on the largest error). Outside the workspace box the
field is ``d(clamp(p)) + |p - clamp(p)|`` (as the grid field).

Measured on drill (the worst scene of format 2), seed 0 unless said, max over 20000 fresh
samples (``benchmarks/bench_learned_field.py``'s sampling), workspace / near-surface max,
mm, training CPU s (load 6-10): format 2 (hashed, 1000 steps) 10.16 / 6.30, 40 s; band,
0.4 M pool, 1000 steps 13.0 / 4.16, 62 s; band, 3 M pool, 1500 steps 5.37 / 3.25, 87 s;
4 M pool, 2000 steps (seed 1) 6.53 / 3.13, 114 s; 8 levels (the default), 3 M pool, 1500
steps 7.13 / 2.86, 106 s. Tried and dropped: the band levels' features added directly to
the output (a linear residual grid): with Adam every rarely-seen node jumps by the
learning rate, 35 mm errors. Per-scene numbers: ``benchmarks/bench_learned_field.py``.

Which field the planner uses: the grid-sampled exact field
(:class:`~jfto_drake.collision.fields.GridDistanceField`): no training, the exact field up
to interpolation, and S_C + gradient in about 2 ms for 64 waypoints, while this network
costs tens of ms per 10000 points with gradient (the bench measures it) and 1.5-2 min of
CPU training per scene. The learned field stays selectable (``ModelCfg(field="learned")``
in the planner's model options) as the paper's variant.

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
from jfto_drake import fileio
from jfto_drake.errors import CheckpointError, JftoError

FIELD_FORMAT = "jfto_learned_distance_field"
FORMAT_VERSION = 3  # 3: dense + narrow-band (or hashed) feature grid + MLP; 2: hashed grid; 1: Fourier features


@dataclass
class LearnedFieldCfg:
    """Network and training settings (one place for the defaults).

    Attributes:
        levels: resolution levels of the feature grid.
        coarsest_cell, finest_cell: cell of the coarsest / finest level, m.
        features_per_level: trainable features per grid node.
        log2_table: rows of the hash table of a ``"hash"`` level (2**log2_table).
        fine_storage: how a level with more than ``dense_max_nodes`` nodes is stored:
            ``"band"`` (only blocks near the surfaces, no collisions) or ``"hash"``
            (instant-NGP's spatial hash into 2**log2_table rows; format 2's model).
        dense_max_nodes: a level with at most this many nodes is stored densely.
        band: a band level stores the blocks within ``band`` of the scene's surface
            samples (cloud and inferred walls), m.
        block: nodes per block side of a band level.
        band_inside: a band level also stores every block whose centre lies in the solid.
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

    levels: int = 8
    coarsest_cell: float = 0.16
    finest_cell: float = 0.005
    features_per_level: int = 2
    log2_table: int = 19
    fine_storage: str = "band"
    dense_max_nodes: int = 2 ** 19
    band: float = 0.05
    block: int = 2
    band_inside: bool = False
    hidden: int = 64
    layers: int = 2
    steps: int = 1500
    batch: int = 8192
    lr: float = 1e-2
    near_sigma: float = 0.05
    pad: float = 0.3
    near_weight: float = 3.0
    eikonal_weight: float = 0.0
    pool: int = 3_000_000
    loss: str = "huber"
    huber_delta: float = 0.003
    hard_fraction: float = 0.25

    def cells(self) -> np.ndarray:
        """(levels,) cell size of every level, coarse to fine, m."""
        if self.levels == 1:
            return np.array([self.finest_cell])
        return np.geomspace(self.coarsest_cell, self.finest_cell, self.levels)


class LearnedFieldConfigError(JftoError, ValueError):
    """A :class:`LearnedFieldCfg` value is out of range."""


def _check_config(cfg: LearnedFieldCfg) -> None:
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
    if cfg.fine_storage not in ("band", "hash") or cfg.block < 1 or not cfg.band >= 0 or cfg.dense_max_nodes < 8:
        raise LearnedFieldConfigError(f"fine_storage must be 'band' or 'hash', block >= 1, band >= 0 m, "
                                      f"dense_max_nodes >= 8; got {cfg.fine_storage!r}, {cfg.block}, {cfg.band}, "
                                      f"{cfg.dense_max_nodes}")
    if cfg.steps < 1 or cfg.batch < 1 or not cfg.lr > 0:
        raise LearnedFieldConfigError(f"steps, batch must be >= 1 and lr > 0, got {cfg.steps}, {cfg.batch}, {cfg.lr}")


def _level_kinds(cfg: LearnedFieldCfg, lo: np.ndarray, hi: np.ndarray) -> list[str]:
    """Storage of every level: dense up to ``dense_max_nodes`` nodes, else ``fine_storage``."""
    from jfto_drake.collision.learned_grid import level_dims

    return ["dense" if int(np.prod(level_dims(lo, hi, c))) <= cfg.dense_max_nodes else cfg.fine_storage
            for c in cfg.cells()]


def _band_slots(cfg: LearnedFieldCfg, exact: ExactDistanceField, lo: np.ndarray, hi: np.ndarray) -> list:
    """Block slots of every band level (None for the others), from the scene's surface samples."""
    from jfto_drake.collision.learned_grid import band_blocks

    inside = None
    if cfg.band_inside and exact.solid is not None:
        inside = exact.solid.inside
    return [band_blocks(exact.surface_W, lo, hi, c, cfg.block, cfg.band, inside) if k == "band" else None
            for c, k in zip(cfg.cells(), _level_kinds(cfg, lo, hi))]


def _build_net(cfg: LearnedFieldCfg, seed: int, lo: np.ndarray, hi: np.ndarray, slots: list):  # noqa: ANN202
    """The model for the workspace box [lo, hi] (m); ``slots`` from :func:`_band_slots`."""
    import torch
    from torch import nn

    from jfto_drake.collision.learned_grid import FeatureGrid

    _check_config(cfg)
    g = torch.Generator().manual_seed(seed)

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.grid = FeatureGrid(lo, hi, list(cfg.cells()), _level_kinds(cfg, lo, hi), cfg.features_per_level,
                                    cfg.block, slots, 2 ** cfg.log2_table, generator=g)
            self.lo_W, self.hi_W = self.grid.lo_W, self.grid.hi_W  # workspace box, m (in config.json)
            self.hashed = [k == "hash" for k in self.grid.kinds]
            dims = [3 + self.grid.out_dim] + [cfg.hidden] * cfg.layers
            mods: list = []
            for a, b in zip(dims[:-1], dims[1:]):
                mods += [nn.Linear(a, b), nn.Softplus(beta=100.0)]
            mods.append(nn.Linear(dims[-1], 1))
            self.mlp = nn.Sequential(*mods)

        def forward(self, p):  # noqa: ANN001, ANN202
            """(N, 3) -> (N,) signed distance, m. Outside the box: d(clamp p) + |p - clamp p|."""
            feat, off = self.grid(p)
            lo_t = torch.as_tensor(self.lo_W, dtype=p.dtype)
            hi_t = torch.as_tensor(self.hi_W, dtype=p.dtype)
            z = torch.cat([2 * (p - off - lo_t) / (hi_t - lo_t) - 1, feat], dim=-1)
            d = self.mlp(z.to(self.mlp[0].weight.dtype)).squeeze(-1).to(p.dtype)
            return d + off.norm(dim=-1)

    torch.manual_seed(seed)
    return Net()


def _training_pool(exact: ExactDistanceField, lo: np.ndarray, hi: np.ndarray, cfg: LearnedFieldCfg,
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

    def __init__(self, net, cfg: LearnedFieldCfg, seed: int = 0) -> None:  # noqa: ANN001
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
        config: LearnedFieldCfg | None = None,
        exact: ExactDistanceField | None = None,
        progress: Callable[[int, int, dict], None] | None = None,
    ) -> "LearnedDistanceField":
        """Train on the scene cloud (float32 training, float64 queries).

        Args:
            points_W: (M, 3) scene cloud in W, m.
            seed: seeds the network and the sampling.
            config: :class:`LearnedFieldCfg` (defaults if None).
            exact: a ready exact field of the same cloud (built if None).
            progress: ``progress(done, total, {"loss": ...})`` every 50 steps.
        """
        import torch

        cfg = config or LearnedFieldCfg()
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
        net = _build_net(cfg, seed, lo, hi, _band_slots(cfg, exact, lo, hi)).float()
        Xt, Yt = torch.as_tensor(X, dtype=torch.float32), torch.as_tensor(Y, dtype=torch.float32)
        opt = torch.optim.Adam([{"params": list(net.grid.tables.parameters()), "eps": 1e-15},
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
            {"format": FIELD_FORMAT, "format_version": FORMAT_VERSION,
             "seed": self.seed, "lo_W": self.net.lo_W.tolist(), "hi_W": self.net.hi_W.tolist(),
             "config": asdict(self.cfg)}, indent=2))

    @classmethod
    def load(cls, directory: str | Path) -> "LearnedDistanceField":
        """Read a field written by :meth:`save`; CheckpointError on a wrong version or shape."""
        d = Path(directory)
        jf, wf = d / "config.json", d / "model.safetensors"
        if not jf.is_file() or not wf.is_file():
            raise CheckpointError(f"learned distance field not found in {d}: expected config.json and model.safetensors")
        todo = "retrain the field"
        meta = fileio.read_json(jf, error=CheckpointError, top=dict, todo=todo)
        if meta.get("format") != FIELD_FORMAT:
            raise fileio.fail(CheckpointError, jf, f"is {meta.get('format')!r}, expected {FIELD_FORMAT!r}",
                              field="format", todo=todo)
        if meta.get("format_version") != FORMAT_VERSION:
            raise CheckpointError(
                f"{jf}: format_version {meta.get('format_version')} is not {FORMAT_VERSION}; retrain the field")
        fileio.check_config(fileio.require(meta, "config", dict, jf, CheckpointError, todo=todo),
                            LearnedFieldCfg, jf, CheckpointError)
        if not isinstance(meta.get("seed", 0), int) or isinstance(meta.get("seed", 0), bool):
            raise fileio.fail(CheckpointError, jf, f"is {meta['seed']!r}, expected an integer", field="seed", todo=todo)
        state = fileio.read_safetensors(wf, error=CheckpointError, framework="pt", todo=todo)
        try:
            cfg = LearnedFieldCfg(**meta["config"])
            lo, hi = np.asarray(meta["lo_W"], dtype=np.float64), np.asarray(meta["hi_W"], dtype=np.float64)
            if lo.shape != (3,) or hi.shape != (3,):
                raise ValueError(f"lo_W, hi_W must be 3 numbers each, got {lo.shape}, {hi.shape}")
            slots = [state.get(f"grid.slots_{i}") for i in range(cfg.levels)]
            slots = [None if t is None else t.numpy() for t in slots]
            kinds = _level_kinds(cfg, lo, hi)
            if any((k == "band") != (t is not None) for k, t in zip(kinds, slots)):
                raise ValueError("the band levels of the config and the saved block slots disagree")
            import torch

            # shapes first, on the meta device (nothing allocated): a config declaring huge
            # grids or layers fails here instead of allocating them
            with torch.device("meta"):
                built = _build_net(cfg, int(meta.get("seed", 0)), lo, hi, slots).state_dict()
                shapes = {k: tuple(v.shape) for k, v in built.items()}
        except (KeyError, TypeError, ValueError, IndexError, RuntimeError, OverflowError, MemoryError) as e:
            raise CheckpointError(f"{d / 'config.json'} is not a valid learned-field config: {e}; {todo}") from e
        wrong = sorted(set(shapes) ^ set(state)) or [k for k in shapes if tuple(state[k].shape) != shapes[k]]
        if not wrong:  # weights are floats, block slots integers, as the field writes them
            floats = [k for k in shapes if state[k].dtype.is_floating_point != built[k].dtype.is_floating_point]
            if floats:
                k = floats[0]
                raise CheckpointError(f"{wf}: tensor {k} is {state[k].dtype}, expected "
                                      f"{'a float' if built[k].dtype.is_floating_point else 'an integer'} tensor; {todo}")
        if wrong:
            k = wrong[0]
            raise CheckpointError(f"{wf} does not match its config: tensor {k} is "
                                  f"{tuple(state[k].shape) if k in state else 'missing'}, the config "
                                  f"in {jf} makes it {shapes.get(k, 'absent')}; {todo}")
        net = _build_net(cfg, int(meta.get("seed", 0)), lo, hi, slots).double()
        try:
            net.load_state_dict(state)
        except (RuntimeError, ValueError, TypeError) as e:
            raise CheckpointError(f"{d / 'model.safetensors'} does not match its config: {e}; {todo}") from e
        return cls(net, cfg, int(meta.get("seed", 0)))
