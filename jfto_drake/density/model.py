"""``FlowDensity``: the phase-conditioned SE(3) density S_T of the paper (Section IV-C).

``log p(X_WO | s)`` is a density with respect to Lebesgue(R^3) x Haar(SO(3)) (Haar of
total mass 1), built from a flow-matching model in the chart of :mod:`.chart`.

* exact path (``exact=True``): the instantaneous change of variables integrated with
  RK4 (:func:`.flow.exact_log_prob_z`), gradients by autograd through the solver;
* fast path (default): the distilled network of :mod:`.fast` in numpy with an
  analytic backward pass (``log_prob``, ``grad_log_prob``, ``log_prob_and_grad``) or in
  torch with autograd (``log_prob_torch``).

Gradient convention: ``grad_log_prob`` returns d/deps log p(X exp(eps) | s) at eps = 0,
eps = (rho, phi) in the body frame of X (right perturbation, as
:func:`jfto_drake.geometry.perturb`).
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np
import torch

from jfto_drake.errors import JftoError

from . import chart as C
from . import smoothing as SM
from .fast import calibrate_guard, distillation_points, exact_targets, fit_scalar_net, guard_whitening, initial_curvature
from .flow import exact_log_prob_z, integrate_forward, train_flow_matching
from .networks import ScalarNet, VelocityNet, phase_features, phase_features_np, scalar_net_np


class DensityInputError(JftoError, ValueError):
    """Poses or phases handed to the density have the wrong shape or values."""


@dataclass
class FlowDensityCfg:
    """Options of :meth:`FlowDensity.fit` (one place for the defaults)."""

    n_phase: int = 64  #: phase grid the demonstrations are resampled on (fit_arrays: the arrays' frame count)
    #: kernel noise added to demonstrations, isotropic [m]; None: chosen from the data (:mod:`.smoothing`)
    bandwidth_t: float | None = None
    bandwidth_r: float | None = None  #: the same in rotation [rad]
    #: tracking noise of the demonstrations [m] / [rad], the smallest chosen kernel; None: the
    #: data set's declaration (``extra.tracking_noise``) or ``smoothing_floor_frac`` of the spread
    tracking_noise_t: float | None = None
    tracking_noise_r: float | None = None
    smoothing_floor_frac: float = 0.05  #: kernel floor as a fraction of each chart dimension's spread
    smoothing_window: float = 0.05  #: phase half-width of the frames pooled when choosing the kernel
    interpolate_phase: bool = True  #: train at continuous phases (each draw takes a neighbouring grid frame)
    hidden: int = 128  #: velocity MLP width
    n_layers: int = 3  #: velocity MLP hidden layers
    n_freq: int = 4  #: phase Fourier frequencies
    n_iters: int = 2500  #: flow-matching iterations
    batch_size: int = 512
    lr: float = 2e-3
    sigma_min: float = 1e-3
    exact_steps: int = 8  #: RK4 steps of the exact likelihood (4 network passes each)
    sample_steps: int = 16  #: RK4 steps for sampling
    fast: bool = True  #: distil the fast path after training
    fast_hidden: int = 64
    fast_layers: int = 2
    fast_points: int = 8192
    fast_steps: int = 8  #: RK4 steps of the exact targets used for distillation
    fast_iters: int = 4000
    fast_batch: int = 1024  #: distillation minibatch
    fast_lr: float = 3e-3
    fast_far_radius: float = 25.0  #: outer radius of the far distillation shell [chart units]
    fast_over_penalty: float = 4.0
    #: outer radius of the near distillation shell [chart units]: the support moved 0.5 to this far,
    #: where the exact density falls off within a few kernel widths of the demonstrations
    fast_near_radius: float = 6.0
    #: share of the distillation points in the near shell (taken from the middle shell); the
    #: fast net is penalised ``fast_over_penalty`` times for exceeding the exact value there as far out
    fast_near_frac: float = 0.25
    fast_grad_weight: float = 0.2
    #: the guard starts this many of the data's standard deviations from the nearest demonstration
    #: (:func:`.fast.calibrate_guard`)
    fast_guard_start: float = 3.0
    #: nats the fast value may exceed the exact one on distillation points beyond the guard's start
    fast_guard_tol: float = 0.5


_CHART_FLOOR_T = 1e-3  #: floor of the chart's translation scale [m] (normalisation only)
_CHART_FLOOR_R = 1e-2  #: floor of the chart's rotation scale [rad]
_ABS_FLOOR_T = 1e-4  #: smallest chosen kernel in translation [m]
_ABS_FLOOR_R = 1e-3  #: smallest chosen kernel in rotation [rad]


def _smoothing_floor(cfg: FlowDensityConfig, ref: C.PhaseReference, Z: np.ndarray) -> np.ndarray:
    """Smallest kernel standard deviation per chart dimension (6,): the declared tracking
    noise, else ``smoothing_floor_frac`` of the data's spread, and never below 0.1 mm / 1 mrad."""
    st, sr = float(np.median(ref.sigma_t)), float(np.median(ref.sigma_r))
    spread = np.sqrt(np.diag(SM.pooled_covariance(Z)))
    floor = np.maximum(cfg.smoothing_floor_frac * spread, np.r_[[_ABS_FLOOR_T / st] * 3, [_ABS_FLOOR_R / sr] * 3])
    if cfg.tracking_noise_t is not None:
        floor[:3] = np.maximum(floor[:3], cfg.tracking_noise_t / st)
    if cfg.tracking_noise_r is not None:
        floor[3:] = np.maximum(floor[3:], cfg.tracking_noise_r / sr)
    return floor


def _declared_tracking_noise(cfg: FlowDensityConfig, demos) -> None:
    """Fill ``cfg.tracking_noise_t/_r`` (where not given) from the data set's optional
    ``extra.tracking_noise = {"position_m": .., "rotation_rad": ..}``."""
    extra = getattr(getattr(demos, "metadata", None), "extra", None) or {}
    tn = extra.get("tracking_noise")
    if tn is None:
        return
    if not isinstance(tn, dict) or not set(tn) <= {"position_m", "rotation_rad"}:
        raise DensityInputError('extra.tracking_noise must be {"position_m": float, "rotation_rad": float} (either key optional)')
    for key, attr in (("position_m", "tracking_noise_t"), ("rotation_rad", "tracking_noise_r")):
        if key in tn and getattr(cfg, attr) is None:
            v = tn[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise DensityInputError(f"extra.tracking_noise.{key} must be a finite number >= 0, got {v!r}")
            setattr(cfg, attr, float(v))


class _TrainingDraws:
    """Training draws of the flow: ``z = m_i + A (Z_di - m_i + L_i e)``, e ~ N(0, I), at phase s.

    ``Z`` (n_demos, T, 6) demonstration chart coordinates on the grid ``phase`` (T,), ``L``
    (T, 6, 6) the kernel's Cholesky factor per grid point, ``A`` (6, 6) the variance correction
    and ``m`` (T, 6) the per-phase mean (:mod:`.smoothing`). With ``interpolate``, s is uniform
    on [0, 1] and the draw takes one of its two neighbouring grid frames, chosen with the linear
    interpolation weights: the draws at s are a mixture of the two frames' laws and keep their
    spread (a weighted average of two independent frames would have (1-a)^2 + a^2 of it, half
    at mid-interval). Without, s is a grid phase.
    """

    def __init__(self, Z, phase, L, A, m, interpolate: bool):
        self.Z = torch.as_tensor(Z, dtype=torch.float32)
        self.phase = torch.as_tensor(phase, dtype=torch.float32)
        self.L = torch.as_tensor(np.ascontiguousarray(L), dtype=torch.float32)
        self.A = torch.as_tensor(np.asarray(A), dtype=torch.float32)
        self.m = torch.as_tensor(np.asarray(m), dtype=torch.float32)
        self.interpolate = interpolate
        AL = self.A @ self.L
        #: (T, 6) standard deviation of the blob around each frame, per chart dimension
        self.blob_std = torch.sqrt((AL * AL).sum(-1))

    def __call__(self, n: int, g: torch.Generator):
        n_demos, T = self.Z.shape[:2]
        d = torch.randint(0, n_demos, (n,), generator=g)
        if self.interpolate:
            s = torch.rand(n, generator=g)
            u = s * (T - 1)
            i0 = torch.clamp(u.floor().long(), max=T - 2)
            i = i0 + (torch.rand(n, generator=g) < (u - i0)).long()
        else:
            i = torch.randint(0, T, (n,), generator=g)
            s = self.phase[i]
        e = (self.L[i] @ torch.randn(n, 6, 1, generator=g))[:, :, 0]
        z = self.m[i] + (self.Z[d, i] - self.m[i] + e) @ self.A.T
        return z, s


def _as_poses(X_WO: Any, name: str = "X_WO") -> np.ndarray:
    X = np.asarray(X_WO, dtype=float)
    if X.ndim != 3 or X.shape[1:] != (4, 4):
        raise DensityInputError(f"{name} must have shape (N, 4, 4), got {X.shape}; stack poses with np.stack")
    if not np.all(np.isfinite(X)):
        raise DensityInputError(f"{name} contains NaN or inf")
    return X


def _as_phase(phase: Any, n: int) -> np.ndarray:
    s = np.asarray(phase, dtype=float)
    if s.ndim == 0:
        s = np.full(n, float(s))
    if s.shape != (n,):
        raise DensityInputError(f"phase must be a scalar or have shape ({n},), got {s.shape}")
    if not np.all(np.isfinite(s)) or s.min() < -1e-9 or s.max() > 1 + 1e-9:
        raise DensityInputError("phase must lie in [0, 1] (the demonstration phase grid)")
    return np.clip(s, 0.0, 1.0)


class FlowDensity:
    """Phase-conditioned density over object poses (see the module docstring)."""

    def __init__(self, config: FlowDensityCfg, ref: C.PhaseReference, vnet: VelocityNet, fnet: ScalarNet | None):
        self.config = config
        self.ref = ref
        self.vnet = vnet.float().eval()
        self.fnet = fnet.eval() if fnet is not None else None
        self.info: dict = {}
        #: the training kernel (see :mod:`.smoothing`): ``mode`` ("chosen" or "fixed"), standard
        #: deviations ``std_t_m`` / ``std_r_rad`` per axis, and for "chosen" the chart-unit
        #: covariance, multipliers, floor and leave-one-demonstration-out score; {} when unknown
        self.smoothing: dict = {}
        self._refresh()

    def _refresh(self) -> None:
        self._vnet64 = copy.deepcopy(self.vnet).double().eval()
        for p in self._vnet64.parameters():
            p.requires_grad_(False)
        if self.fnet is not None:
            self._fnet64 = copy.deepcopy(self.fnet).double().eval()
            for p in self._fnet64.parameters():
                p.requires_grad_(False)
            # from the float64 copy: the curvature and guard are then computed in float64 as in
            # log_prob_torch (from the float32 net they differed by ~1e-7 relative)
            self._fw = self._fnet64.numpy_weights()

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(cls, demos, seed: int = 0, progress: Callable[[int, int, dict], None] | None = None, **options) -> "FlowDensity":
        """Fit to a demonstration set (anything with ``resample(n)`` and ``phase_grid(n)``)."""
        cfg = FlowDensityCfg(**options)
        if not hasattr(demos, "resample"):
            raise DensityInputError("demos must be a DemoSet (with .resample(n_phase)); for arrays use FlowDensity.fit_arrays")
        _declared_tracking_noise(cfg, demos)
        X = np.asarray(demos.resample(cfg.n_phase), float)
        phase = np.asarray(demos.phase_grid(cfg.n_phase), float) if hasattr(demos, "phase_grid") else np.linspace(0, 1, cfg.n_phase)
        return cls.fit_arrays(X, phase, seed=seed, progress=progress, **asdict(cfg))

    @classmethod
    def fit_arrays(cls, X_WO: np.ndarray, phase: np.ndarray, seed: int = 0, progress=None, **options) -> "FlowDensity":
        """Fit to demonstrations on a common phase grid: X_WO (n_demos, T, 4, 4), phase (T,) uniform on [0, 1].

        Deterministic for a given ``seed``; torch's global RNG state is restored afterwards.
        """
        with torch.random.fork_rng(devices=[]):
            return cls._fit_arrays(X_WO, phase, seed, progress, **options)

    @classmethod
    def _fit_arrays(cls, X_WO, phase, seed, progress, **options) -> "FlowDensity":
        cfg = FlowDensityCfg(**options)
        X = np.asarray(X_WO, float)
        phase = np.asarray(phase, float)
        if X.ndim != 4 or X.shape[2:] != (4, 4):
            raise DensityInputError(f"X_WO must have shape (n_demos, T, 4, 4), got {X.shape}")
        n_demos, T = X.shape[:2]
        if n_demos < 2 or T < 2:
            raise DensityInputError(f"need at least 2 demonstrations and 2 phases, got {n_demos} x {T}")
        if phase.shape != (T,) or not np.allclose(phase, np.linspace(0, 1, T), atol=1e-6):
            raise DensityInputError(f"phase must be linspace(0, 1, {T}) (resample the demonstrations first)")
        if not np.all(np.isfinite(X)):
            raise DensityInputError("X_WO contains NaN or inf")
        if (cfg.bandwidth_t is None) != (cfg.bandwidth_r is None):
            raise DensityInputError("give both bandwidth_t and bandwidth_r (fixed smoothing) or neither (chosen from the data)")
        cfg.n_phase = T  # the grid of the reference (and of the checkpoint)
        gen = torch.Generator().manual_seed(seed)
        torch.manual_seed(seed)
        fixed = cfg.bandwidth_t is not None
        if fixed:
            ref = C.PhaseReference.from_grid(X, cfg.bandwidth_t, cfg.bandwidth_r)
        else:
            ref = C.PhaseReference.from_grid(X, _CHART_FLOOR_T, _CHART_FLOOR_R)
        s_flat = np.tile(phase, n_demos)
        z_np, _ = C.chart_np(ref, X.reshape(-1, 4, 4), s_flat)
        Z = z_np.reshape(n_demos, T, 6)
        if fixed:
            bw = np.stack([cfg.bandwidth_t / ref.sigma_t] * 3 + [cfg.bandwidth_r / ref.sigma_r] * 3, -1)  # (T, 6)
            L_np, A_np, m_np = bw[:, :, None] * np.eye(6), np.eye(6), np.zeros((T, 6))
            smoothing = {"mode": "fixed", "std_t_m": [cfg.bandwidth_t] * 3, "std_r_rad": [cfg.bandwidth_r] * 3}
        else:
            floor = _smoothing_floor(cfg, ref, Z)
            window = max(1, int(round(cfg.smoothing_window * (T - 1))))
            sel = SM.choose_kernel(Z, floor, window=window, seed=seed)
            L_np, A_np, m_np = np.broadcast_to(np.linalg.cholesky(sel["K"]), (T, 6, 6)), sel["A"], sel["m"]
            smoothing = {"mode": "chosen", **SM.describe(sel["K"], sel["A"], ref.sigma_t, ref.sigma_r),
                         "kernel_chart": sel["K"].tolist(), "correction": sel["A"].tolist(),
                         "multipliers": sel["multipliers"].tolist(), "floor_chart": floor.tolist(),
                         "no_spread_dims": [int(k) for k in np.flatnonzero(sel["flat"])],
                         "loo_log_lik": sel["loo_log_lik"], "window_frames": window}
        draws = _TrainingDraws(Z, phase, L_np, A_np, m_np, cfg.interpolate_phase)
        total = cfg.n_iters + (cfg.fast_iters if cfg.fast else 0)

        def sample_batch(n: int, g: torch.Generator):
            z, s = draws(n, g)
            return z, phase_features(s, cfg.n_freq)

        vnet = VelocityNet(cfg.hidden, cfg.n_layers, cfg.n_freq)
        losses = train_flow_matching(
            vnet, sample_batch, n_iters=cfg.n_iters, batch_size=cfg.batch_size, lr=cfg.lr,
            sigma_min=cfg.sigma_min, generator=gen, progress=progress, progress_total=total,
        )
        model = cls(cfg, ref, vnet, None)
        model.smoothing = smoothing
        model.info["flow_losses"] = losses
        if cfg.fast:
            model._distil(torch.as_tensor(Z), torch.as_tensor(s_flat), draws, gen, progress, total)
        return model

    def _distil(self, Z, s_sup, draws, gen, progress, total) -> None:
        """Fit the fast net to the exact density; ``Z`` (n_demos, T, 6) the demonstrations'
        chart coordinates, ``s_sup`` their phases (n_demos T,), ``draws`` the training draws."""
        cfg = self.config
        z_sup, bw_z = Z.reshape(-1, 6), draws.blob_std.double().repeat(Z.shape[0], 1)
        z, s, shell = distillation_points(z_sup, s_sup, bw_z, cfg.fast_points, cfg.fast_far_radius, gen,
                                          near_radius=cfg.fast_near_radius, near_frac=cfg.fast_near_frac)
        z, s = z.float(), s.float()
        feat = phase_features(s, cfg.n_freq)
        y, g = exact_targets(self.vnet, z, feat, cfg.fast_steps)
        fnet = ScalarNet(cfg.fast_hidden, cfg.fast_layers, cfg.n_freq)
        with torch.no_grad():
            fnet.curv.copy_(initial_curvature(z_sup))
        loss = fit_scalar_net(
            fnet, z, feat, shell, y, g, n_iters=cfg.fast_iters, lr=cfg.fast_lr,
            over_penalty=cfg.fast_over_penalty, grad_weight=cfg.fast_grad_weight,
            batch_size=cfg.fast_batch, generator=gen,
            progress=progress, progress_offset=cfg.n_iters, progress_total=total,
        )
        Gw = guard_whitening(z_sup)
        rho0 = cfg.fast_guard_start
        kappa = calibrate_guard(fnet, z, feat, y, rho0, Gw, Z, tol=cfg.fast_guard_tol)
        self.fnet = fnet.eval()
        self.info["distill_loss"] = loss
        self.info["guard_kappa"], self.info["guard_rho0"] = kappa, rho0
        self._refresh()

    # ------------------------------------------------------------------ evaluation
    def _phase_features(self, s: np.ndarray) -> np.ndarray:
        """``phase_features_np(s, n_freq)`` (read-only), remembered by the phases' value like
        :meth:`PhaseReference.at <jfto_drake.density.chart.PhaseReference.at>` (a solver asks on one grid
        hundreds of times); at most 8 grids are kept."""
        key = (s.shape, s.tobytes())
        cache = self.__dict__.setdefault("_feature_cache", {})
        f = cache.get(key)
        if f is None:
            f = phase_features_np(s, self.config.n_freq)
            f.flags.writeable = False
            if len(cache) >= 8:
                cache.clear()
            cache[key] = f
        return f

    def _need_fast(self) -> None:
        if self.fnet is None:
            raise JftoError("this density was fitted with fast=False; pass exact=True or refit with fast=True")

    def log_prob(self, X_WO: np.ndarray, phase: np.ndarray, exact: bool = False, n_steps: int | None = None) -> np.ndarray:
        """log p(X_WO | phase) w.r.t. Lebesgue x normalised Haar: X_WO (N,4,4), phase (N,) -> (N,)."""
        X = _as_poses(X_WO)
        s = _as_phase(phase, len(X))
        z, logjac = C.chart_np(self.ref, X, s)
        if exact:
            with torch.no_grad():
                lq = self._exact_z(torch.as_tensor(z), s, n_steps).numpy()
            return lq + logjac
        self._need_fast()
        f, _ = scalar_net_np(self._fw, z, self._phase_features(s), need_grad=False)
        return f + logjac

    def log_prob_and_grad(self, X_WO: np.ndarray, phase: np.ndarray, exact: bool = False, n_steps: int | None = None):
        """(log p (N,), d log p / d eps (N,6)) with right perturbations X exp(eps), eps = (rho, phi)."""
        X = _as_poses(X_WO)
        s = _as_phase(phase, len(X))
        z, logjac, Jz, dlogjac = C.chart_np(self.ref, X, s, with_jacobian=True)
        if exact:
            zt = torch.as_tensor(z).requires_grad_(True)
            lq = self._exact_z(zt, s, n_steps)
            (gz,) = torch.autograd.grad(lq.sum(), zt)
            f, gz = lq.detach().numpy(), gz.numpy()
        else:
            self._need_fast()
            f, gz = scalar_net_np(self._fw, z, self._phase_features(s))
        return f + logjac, np.einsum("ni,nij->nj", gz, Jz) + dlogjac

    def grad_log_prob(self, X_WO: np.ndarray, phase: np.ndarray, exact: bool = False, n_steps: int | None = None) -> np.ndarray:
        """Tangent gradient (N,6) of log p, right/body-frame convention (see the module docstring)."""
        return self.log_prob_and_grad(X_WO, phase, exact=exact, n_steps=n_steps)[1]

    def _exact_z(self, z: torch.Tensor, s: np.ndarray, n_steps: int | None) -> torch.Tensor:
        n_steps = n_steps or self.config.exact_steps
        # with a graph kept for gradients, memory grows ~ chunk * 4 n_steps * hidden * 6 * 8 bytes * layers
        chunk = 512 if torch.is_grad_enabled() and z.requires_grad else 4096
        feat = phase_features(torch.as_tensor(s, dtype=torch.float64), self.config.n_freq)
        out = [exact_log_prob_z(self._vnet64, z[a : a + chunk], feat[a : a + chunk], n_steps) for a in range(0, len(z), chunk)]
        return torch.cat(out)

    def log_prob_torch(self, X_WO: torch.Tensor, phase, exact: bool = False, n_steps: int | None = None) -> torch.Tensor:
        """Differentiable log p: X_WO (..., 4, 4) tensor, phase (...) tensor/array -> (...) float64.

        Gradients flow to ``X_WO`` (not to the phase). Any leading shape, e.g. (B, T+1)
        for a batch of trajectories with per-waypoint phases.
        """
        if not isinstance(X_WO, torch.Tensor) or X_WO.shape[-2:] != (4, 4):
            raise DensityInputError(f"X_WO must be a tensor of shape (..., 4, 4), got {type(X_WO).__name__} {getattr(X_WO, 'shape', None)}")
        lead = X_WO.shape[:-2]
        X = X_WO.reshape(-1, 4, 4).to(torch.float64)
        s_np = phase.detach().cpu().numpy() if isinstance(phase, torch.Tensor) else np.asarray(phase, float)
        s = _as_phase(np.broadcast_to(s_np, lead).reshape(-1), X.shape[0])
        z, logjac = C.chart_torch(self.ref, X, s)
        if exact:
            lq = self._exact_z(z, s, n_steps)
        else:
            self._need_fast()
            lq = self._fnet64(z, phase_features(torch.as_tensor(s), self.config.n_freq))
        return (lq + logjac).reshape(lead)

    def sample(self, phase, n: int | None = None, seed: int = 0, n_steps: int | None = None) -> np.ndarray:
        """Poses (N,4,4) drawn from p(. | phase): a scalar phase with ``n`` samples, or phases (N,)."""
        s = np.asarray(phase, float)
        if s.ndim == 0:
            if n is None or n < 1:
                raise DensityInputError("sample(phase_scalar, n) needs n >= 1")
            s = np.full(n, float(s))
        s = _as_phase(s, len(s))
        gen = torch.Generator().manual_seed(seed)
        z0 = torch.randn(len(s), 6, generator=gen, dtype=torch.float64)
        feat = phase_features(torch.as_tensor(s), self.config.n_freq)
        z1 = integrate_forward(self._vnet64, z0, feat, n_steps or self.config.sample_steps).numpy()
        return C.chart_inverse_np(self.ref, z1, s)

    # ------------------------------------------------------------------ persistence
    def save(self, directory) -> None:
        """Write ``density.safetensors`` and ``density.json`` into ``directory``."""
        from .checkpoint import save_density

        save_density(self, directory)

    @classmethod
    def load(cls, directory) -> "FlowDensity":
        """Load what :meth:`save` wrote; raises CheckpointError on a bad version or shape."""
        from .checkpoint import load_density

        return load_density(cls, directory)
