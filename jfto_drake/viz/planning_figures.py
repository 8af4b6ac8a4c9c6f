"""Figures of the planning benchmark (matplotlib; only the CLI and notebooks call these)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def multimodality_figure(result: dict, path: str | Path) -> Path:
    """Top view (x, y) like the paper's Fig. 7: demonstrations (by mode), flow plans, distance
    plans (each coloured by the mode it ends in, grey: in none), the obstacle's box, the scene.

    ``result`` is :func:`jfto_drake.bench.harness.run_multimodality`'s dict (rows that failed
    to run have no path and are left out). Writes a PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharex=True, sharey=True)
    scene = np.asarray(result.get("scene_points_W") or np.zeros((0, 3)))
    demos = np.asarray(result["X_WO_demos"])
    labels = result.get("demo_labels") or ["demo"] * len(demos)
    modes = sorted(set(labels))
    dcol = {m: c for m, c in zip(modes, ("tab:red", "tab:purple", "tab:brown", "tab:pink"))}
    pcol = {m: c for m, c in zip(modes, ("tab:orange", "tab:blue", "tab:olive", "tab:cyan"))}
    box = result.get("obstacle_box_W")
    for ax, (m, title) in zip(axes, (("joint", "flow-based (JFTO)"), ("distance", "distance-based"))):
        if len(scene):
            ax.scatter(scene[:, 0], scene[:, 1], s=1, c="0.85", label="scene")
        if box is not None:
            (x0, y0, _), (x1, y1, _) = box
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="k", alpha=0.6, label="obstacle"))
        seen = set()
        for d, lab in zip(demos, labels):
            ax.plot(d[:, 0], d[:, 1], "-", color=dcol[lab], lw=2.5, alpha=0.5,
                    label=f"demo: {lab}" if lab not in seen else None)
            seen.add(lab)
        d = result["methods"].get(m, {"plans": [], "in_mode_share": float("nan"), "collision_share": float("nan")})
        seen = set()
        for r in d["plans"]:
            if "p_WO" not in r:
                continue
            p = np.asarray(r["p_WO"])
            lab = r.get("mode_label")
            key = lab if lab is not None else "none"
            ax.plot(p[:, 0], p[:, 1], "-", color=pcol.get(lab, "0.3"), lw=1.2, alpha=0.8,
                    label=f"plan in {key}" if key not in seen else None)
            seen.add(key)
        ax.set_title(f"{title}: {100 * d['in_mode_share']:.0f}% in a mode, "
                     f"{100 * d.get('through_obstacle_share', float('nan')):.0f}% through the obstacle",
                     fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_aspect("equal", adjustable="box")
        ax.legend(loc="lower left", fontsize=7)
    if len(demos):
        lo, hi = demos[..., :2].reshape(-1, 2).min(0), demos[..., :2].reshape(-1, 2).max(0)
        pad = 0.15
        axes[0].set_xlim(lo[0] - pad, hi[0] + pad)
        axes[0].set_ylim(lo[1] - pad, hi[1] + pad)
    axes[0].set_ylabel("y (m)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def performance_profile_figure(summary: dict, path: str | Path) -> Path:
    """The solver comparison's performance profile: per solver the share of problems solved within tau
    times the fastest solver's time, tau from 1 to 16 on a log axis (``summary["profile_curve"]``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = summary["profile_curve"]
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, v in c.items():
        if k.startswith("rho_"):
            ax.step(c["tau"], v, where="post", label=k[4:])
    ax.set_xscale("log", base=2)
    ax.set_xlim(1, 16)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("tau (times the fastest solver's time)")
    ax.text(1.05, 0.02, f"solved: a verified objective within {100 * summary.get('solved_rel', 0.01):g}% "
            "of the best any solver verified", fontsize=7, alpha=0.7)
    ax.set_ylabel("share of problems solved")
    ax.set_title(f"performance profile, {summary.get('n_problems', '?')} problems")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
