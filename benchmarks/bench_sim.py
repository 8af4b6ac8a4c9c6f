"""Execution-simulation speed and outcome: the self-made box plan, reference plans, plan directories.

Run::

    .venv/bin/python benchmarks/bench_sim.py --reference            # all 8 tasks, reference IK plans
    .venv/bin/python benchmarks/bench_sim.py --reference cup drill  # some tasks
    .venv/bin/python benchmarks/bench_sim.py --plans out/plans/*    # `jfto plan` outputs
    .venv/bin/python benchmarks/bench_sim.py --no-box --set time_step_s=0.001 --plans ...  # SimCfg overrides

``--plans`` writes each directory's ``simulation.json`` into it (copy the plans first to
keep the results of two settings apart). The table has, per plan: held, slip, the
simulated-minus-planned metric differences, within target, peak torque ratio,
unexpected and intended contacts (``contact_phases``), the grip's torsion demand and
capacity (``sim.grip``) and the failure reasons.

Simulates (unless ``--no-box``) the plan of ``jfto_drake.bench.selfplan.simple_box_plan`` (lift 10 cm,
carry 10 cm, turn 0.4 rad; SimCfg defaults). ``--reference`` builds, per task, the
*reference plan* of ``jfto_drake.bench.reference_plans`` (IK along a demonstration with the
task's reference grasp, or a clear candidate grasp: NOT the optimizer's plan) into
``OUT/reference_plans/<task>/`` and simulates it with ``simulate_dir``; each ``--plans``
directory (``jfto plan`` output) is simulated the same way. Prints a markdown table per
group (held, slip, simulated-vs-planned metric differences, peak torque ratio,
unexpected contacts, reasons) and writes ``bench_sim.json`` and ``bench_sim.md`` with
machine info (load average before and after), versions, the git commit, wall times and
real-time factors.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _summary(out: dict) -> dict:
    keys = ("held", "dropped", "slip_m", "slip_rad", "peak_torque_ratio", "tracking", "timing",
            "metrics", "metrics_plan", "metrics_difference", "failure_reasons", "within_target")
    grip = (out.get("tracking") or {}).get("grip") or {}
    return {k: out.get(k) for k in keys} | {
        "unexpected_contacts": len(out.get("unexpected_contacts", [])),
        "unexpected_contact_list": [f"{' / '.join(e['bodies'])} at {e['first_t']:.2f} s"
                                    for e in out.get("unexpected_contacts", [])],
        "intended_contacts": [f"{' / '.join(e['bodies'])} {e['first_t']:.2f}-{e['last_t']:.2f} s, max "
                              f"{e['max_force_N']:.1f} N" for e in out.get("intended_contacts", [])],
        "grip_torsion_Nm": [grip.get("torsion_demand_Nm"), grip.get("torsion_capacity_Nm")]}


def lift_task(piper, name: str, lift_m: float = 0.08, n_grasps: int = 300) -> dict:
    """Grasp a task's object where its demonstration 0 starts (first GPG grasp whose lift
    path is IK-reachable) and lift it ``lift_m``; simulate with the object's mesh."""
    from jfto_drake import geometry as G
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.grasp import sample_gpg_grasps
    from jfto_drake.task_models import grasp_gripper
    from jfto_drake.sim.plan_io import PlanData
    from jfto_drake.sim.run import simulate_plan

    demos = DemoSet.load(resolve_task(name))
    X_WO0 = demos[0].X_WO[0]
    X_OG_all = np.asarray(sample_gpg_grasps(demos.object_points_O, grasp_gripper(piper), seed=0))[:n_grasps]
    s = np.linspace(0.0, 1.0, 6)
    X_WO = np.stack([G.make_pose(X_WO0[:3, :3], X_WO0[:3, 3] + np.array([0, 0, lift_m * (3 * x**2 - 2 * x**3)]))
                     for x in s])
    # fingers (y_G = +-0.038, z_G in [-0.06, 0.01]) must stay 1 cm above the table at the grasp
    fing_G = np.array([[0.0, y, z] for y in (-0.038, 0.038) for z in np.linspace(-0.06, 0.01, 5)])
    tried = 0
    for X_OG in X_OG_all:
        X_WG0 = X_WO[0] @ X_OG
        if (fing_G @ X_WG0[:3, :3].T + X_WG0[:3, 3])[:, 2].min() < 0.01:
            continue
        tried += 1
        q, ok = piper.ik(X_WO[0] @ X_OG, restarts=1)
        if not ok:
            continue
        qs = [q]
        for X in X_WO[1:]:
            q, ok = piper.ik(X @ X_OG, q_init=q, restarts=0)
            if not ok:
                break
            qs.append(q)
        if len(qs) == len(X_WO) and not piper.self_collisions(qs[0], 0.0):
            break
    else:
        return {"task": name, "error": f"no IK-reachable lift among {tried} GPG grasps"}
    q = np.stack(qs)
    plan = PlanData(q=q, X_OG=X_OG, X_WO=np.stack([piper.X_WG(x) for x in q]) @ G.se3_inverse(X_OG),
                    t=np.linspace(0, 1.5, len(q)))
    mesh = demos.object_mesh
    res = simulate_plan(piper, plan, np.asarray(mesh[0]) if mesh is not None else demos.object_points_O,
                        demos.scene_points_W, None)
    return {"task": name, "grasps_tried": tried, **_summary(res.to_json())}


def _pair(v) -> str:
    if not v or v[0] is None or v[1] is None:
        return "-"
    return f"{v[0]:.3f} / {v[1]:.3f}"


def _table(title: str, rows: list[dict]) -> list[str]:
    """Markdown table of simulated runs (``_summary`` rows with name/task)."""
    out = [f"### {title}", "",
           "| run | held | slip cm / deg | sim-plan avg dist mm / rot rad | within target | peak torque | "
           "unexpected contacts | intended contacts | grip torsion demand / capacity N m | reasons |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['name']} | - | - | - | no | - | - | - | - | {r['error']} |")
            continue
        md = r.get("metrics_difference") or {}
        reasons = "; ".join(r.get("failure_reasons") or []) or "-"
        out.append(f"| {r['name']} | {'yes' if r['held'] else 'no'} | {r['slip_m'] * 100:.2f} / "
                   f"{np.rad2deg(r['slip_rad']):.2f} | {md.get('avg_dist_diff_m', float('nan')) * 1000:.1f} / "
                   f"{md.get('avg_rot_diff_rad', float('nan')):.3f} | {'yes' if r.get('within_target') else 'no'} | "
                   f"{r['peak_torque_ratio'] * 100:.0f}% | {r['unexpected_contacts']} | "
                   f"{len(r.get('intended_contacts') or [])} | {_pair(r.get('grip_torsion_Nm'))} | {reasons} |")
    n_ok = sum(bool(r.get("within_target")) for r in rows)
    n_held = sum(bool(r.get("held")) for r in rows)
    out += ["", f"held {n_held}/{len(rows)}; held and within 1 cm / 0.05 rad of the plan's metrics: {n_ok}/{len(rows)}", ""]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", nargs="*", default=[], help="plan directories to simulate")
    ap.add_argument("--lift-tasks", nargs="*", default=[],
                    help="benchmark tasks whose object is grasped (first IK-reachable GPG grasp) and lifted 8 cm")
    ap.add_argument("--reference", nargs="*", default=None,
                    help="tasks (default all 8) to simulate with reference IK plans (not the optimizer's)")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="SimCfg overrides, VALUE as JSON (e.g. time_step_s=0.002 max_sagitta_m=null)")
    ap.add_argument("--no-box", action="store_true", help="skip the self-made box plan")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from jfto_drake.robot.piper import Piper
    from jfto_drake.sim.job import simulate_dir
    from jfto_drake.sim.run import simulate_plan
    from jfto_drake.bench.selfplan import box_points_O, simple_box_plan

    from jfto_drake.sim.config import SimCfg

    overrides = {}
    for kv in args.set:
        key, _, val = kv.partition("=")
        if not hasattr(SimCfg(), key):
            ap.error(f"--set {kv}: SimCfg has no field {key!r}")
        overrides[key] = json.loads(val)

    def cfg() -> SimCfg:
        return SimCfg(**overrides)

    load_before = os.getloadavg()
    piper = Piper()
    runs = []
    if not args.no_box:
        t0 = time.perf_counter()
        plan = simple_box_plan(piper)
        t_plan = time.perf_counter() - t0
        res = simulate_plan(piper, plan, box_points_O(), cfg=cfg())
        runs.append({"name": "simple_box", "ik_plan_s": t_plan, **_summary(res.to_json())})
    for name in args.lift_tasks:
        t0 = time.perf_counter()
        try:
            runs.append({"name": f"lift:{name}", **lift_task(piper, name), "wall_s": time.perf_counter() - t0})
        except Exception as err:  # noqa: BLE001
            runs.append({"name": f"lift:{name}", "error": f"{type(err).__name__}: {err}"})
    ref_rows = []
    if args.reference is not None:
        from jfto_drake.data.registry import TASK_NAMES
        from jfto_drake.bench.reference_plans import write_reference_plan_dir

        for name in args.reference or list(TASK_NAMES):
            d = args.out / "reference_plans" / name
            t0 = time.perf_counter()
            try:
                rep, _ = write_reference_plan_dir(piper, name, d)
                t_ik = time.perf_counter() - t0
                out, _, _ = simulate_dir(d, piper=piper, cfg=cfg())
                info = rep["reference_plan"]
                ref_rows.append({"name": f"reference:{name}", "task": name, "ik_plan_s": t_ik,
                                 "wall_s": time.perf_counter() - t0, "demo_index": info["demo_index"],
                                 "grasp_source": info["grasp_source"], "reference_skipped": info["skipped"],
                                 "loadavg": os.getloadavg(), **_summary(out)})
            except Exception as err:  # noqa: BLE001 - a benchmark reports, it does not stop
                ref_rows.append({"name": f"reference:{name}", "task": name, "error": f"{type(err).__name__}: {err}"})
            print(f"reference:{name} done ({time.perf_counter() - t0:.0f} s, load {os.getloadavg()})", flush=True)
    runs += ref_rows
    plan_rows = []
    for d in args.plans:
        t0 = time.perf_counter()
        try:
            out, _, _ = simulate_dir(d, piper=piper, cfg=cfg())
            plan_rows.append({"name": str(d), "wall_s": time.perf_counter() - t0, "task": out.get("task"),
                              "loadavg": os.getloadavg(), **_summary(out)})
            print(f"{d} done ({time.perf_counter() - t0:.0f} s, load {os.getloadavg()})", flush=True)
        except Exception as err:  # noqa: BLE001 - a benchmark reports, it does not stop
            plan_rows.append({"name": str(d), "error": f"{type(err).__name__}: {err}"})
    runs += plan_rows
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = None
    result = {
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(), "loadavg_before": load_before,
                    "loadavg_after": os.getloadavg()},
        "versions": {p: version(p) for p in ("drake", "torch", "numpy")},
        "commit": commit,
        "sim_overrides": overrides,
        "runs": runs,
    }
    for r in runs:
        if "error" in r:
            print(f"{r['name']}: ERROR {r['error']}")
            continue
        if r.get("failure_reasons"):
            print(f"{r['name']}: failures {r['failure_reasons']}")
        if "timing" not in r:
            continue
        tm = r["timing"]
        print(f"{r['name']}: held {r['held']} slip {r['slip_m'] * 100:.2f} cm / {np.rad2deg(r['slip_rad']):.2f} deg, "
              f"tracking max {r['tracking']['max_position_diff_m'] * 100:.2f} cm, "
              f"{tm['simulated_s']:.2f} s simulated in {tm['simulate_s']:.2f} s "
              f"(real-time factor {tm['realtime_factor']:.2f}); load {load_before}")
    md = [f"# bench_sim (commit {commit}, load before {load_before}, after {os.getloadavg()})", ""]
    if ref_rows:
        md += _table("Reference IK plans (bench.reference_plans: NOT the optimizer's plans)", ref_rows)
    if plan_rows:
        md += _table("Plan directories (--plans)", plan_rows)
    print("\n".join(md))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench_sim.json"
    path.write_text(json.dumps(result, indent=2, default=float) + "\n")
    (args.out / "bench_sim.md").write_text("\n".join(md) + "\n")
    print(f"wrote {path} and {args.out / 'bench_sim.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
