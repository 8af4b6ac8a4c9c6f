"""The density's accuracy on analytic laws, at the default settings (``tests/_density_laws.py``).

    PYTHONPATH=. .venv/bin/python benchmarks/density_laws.py [--laws abcd] [--out FILE] [--seed 0]
        [--set KEY=VALUE ...]

``--set`` passes a setting of ``FlowDensityCfg`` to the fit (a JSON value), e.g.
``--set fast_near_frac=0.25``; without it the defaults are measured.

For each law: fit ``FlowDensity.fit_arrays`` with defaults to 100 demonstrations x 16
independent frames, then measure on fresh poses at continuous phases

* ``gap_exact`` / ``gap_fast``: held-out mean log p, model minus truth [nats];
* ``spearman_exact`` / ``spearman_fast``: rank correlation model vs truth on held-out poses plus
  poses right-perturbed by one standard deviation of the law per axis;
* ``cond_ratio`` (law b): model log p(phi = B u | u) - log p(phi = 0 | u) over the true value;
* ``mean_err`` / ``cov_err``: samples' local mean and covariance against the truth, the worst
  entry in units of the law's standard deviations, ``|dmu_k| / sd_k`` and ``|dC_ij| / (sd_i sd_j)``;
* ``fast_over_exact_1nat``: fraction of held-out poses moved 3 cm and 0.3 rad (random
  directions) where the fast log p exceeds the exact one by more than 1 nat;
* ``fast_ms_256`` / ``exact_ms_256``: log p and gradient of 256 poses, fast and exact path [ms];
* the smoothing the model chose (``smoothing``, when the code records one) and the fit time.

Whatever ``FlowDensity`` is on ``PYTHONPATH`` is measured, so one script compares two commits.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from scipy.stats import spearmanr

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

import _density_laws as DL  # noqa: E402


def fixed_distance(rng, X: np.ndarray, d_t: float, d_r: float) -> np.ndarray:
    """Poses X (N,4,4) moved by exactly d_t [m] and d_r [rad] in random directions."""
    from jfto_drake import geometry as G

    n = len(X)
    a = rng.normal(size=(n, 3))
    b = rng.normal(size=(n, 3))
    a *= (d_t / np.linalg.norm(a, axis=1))[:, None]
    b *= (d_r / np.linalg.norm(b, axis=1))[:, None]
    return G.make_pose(X[:, :3, :3] @ G.so3_exp(b), X[:, :3, 3] + a)


def evaluate(model, law: DL.Law, seed: int = 1, n_held: int = 1500) -> dict:
    from jfto_drake import geometry as G

    rng = np.random.default_rng(seed)
    s = rng.random(n_held)
    Xh = DL.sample(law, rng, s)
    Xp = G.perturb(Xh, rng.normal(size=(n_held, 6)) * law.std())
    lt, ltp = DL.log_density(law, Xh, s), DL.log_density(law, Xp, s)
    out = {}
    for path, exact in (("exact", True), ("fast", False)):
        le, lep = model.log_prob(Xh, s, exact=exact), model.log_prob(Xp, s, exact=exact)
        out[f"gap_{path}"] = float(le.mean() - lt.mean())
        out[f"spearman_{path}"] = float(spearmanr(np.r_[lt, ltp], np.r_[le, lep]).correlation)
    if hasattr(law, "B"):
        v1, v2 = DL.conditional_pairs(law)
        ph = np.repeat(np.linspace(0.05, 0.95, 5), len(v1))
        V1, V2 = np.tile(v1, (5, 1)), np.tile(v2, (5, 1))
        X1, X2 = DL.to_poses(V1, ph), DL.to_poses(V2, ph)
        true = DL.log_density(law, X1, ph) - DL.log_density(law, X2, ph)
        for path, exact in (("exact", True), ("fast", False)):
            mod = model.log_prob(X1, ph, exact=exact) - model.log_prob(X2, ph, exact=exact)
            out[f"cond_ratio_{path}"] = float(mod.mean() / true.mean())
        out["cond_true_log_ratio"] = float(true.mean())
    phs = np.linspace(0.05, 0.95, 5)
    V = np.concatenate([DL.to_local(model.sample(p, 800, seed=int(100 * p)), np.full(800, p)) for p in phs])
    sd = law.std()
    out["mean_err"] = float(np.max(np.abs(V.mean(0) - law.mean()) / sd))
    out["cov_err"] = float(np.max(np.abs(np.cov(V.T) - law.cov()) / np.outer(sd, sd)))
    Xf = fixed_distance(rng, Xh[:1000], 0.03, 0.3)
    d = model.log_prob(Xf, s[:1000]) - model.log_prob(Xf, s[:1000], exact=True)
    out["fast_over_exact_1nat"] = float((d > 1.0).mean())
    out["fast_minus_exact_max"] = float(d.max())
    Xt, st = Xf[:256], s[:256]
    out["fast_ms_256"] = _best_ms(lambda: model.log_prob_and_grad(Xt, st), 20)
    out["exact_ms_256"] = _best_ms(lambda: model.log_prob_and_grad(Xt, st, exact=True), 2)
    return out


def _best_ms(fn, reps: int) -> float:
    """Fastest of ``reps`` calls [ms] (the least disturbed by other load on the machine)."""
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--laws", default="abcd")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None)
    ap.add_argument("--save", default=None, help="directory to save each law's checkpoint in (DIR/<law>)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a FlowDensityCfg setting for the fit, VALUE in JSON (repeatable)")
    args = ap.parse_args()
    options = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set {item!r}: write KEY=VALUE, e.g. --set fast_near_frac=0.25")
        try:
            options[key] = json.loads(value)
        except ValueError:
            ap.error(f"--set {item!r}: VALUE must be JSON (a number, true/false, null or a quoted string)")
    torch.set_num_threads(args.threads)
    import jfto_drake
    from jfto_drake.density import FlowDensity

    print("measuring", jfto_drake.__file__, "settings", options or "default", flush=True)
    res = {}
    for key in args.laws:
        law = DL.LAWS[key]
        X, ph = DL.demos(law, np.random.default_rng(args.seed))
        t = time.perf_counter()
        m = FlowDensity.fit_arrays(X, ph, seed=args.seed, **options)
        r = {"fit_s": time.perf_counter() - t, **evaluate(m, law)}
        if args.save:
            m.save(Path(args.save) / law.name)
        if hasattr(m, "smoothing"):
            r["smoothing"] = m.smoothing
        res[law.name] = r
        print(law.name, json.dumps(r), flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
