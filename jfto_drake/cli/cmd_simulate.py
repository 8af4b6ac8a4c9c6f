"""``jfto simulate DIR``: execute the plan in DIR in a Drake simulation (contact grasp)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("simulate", help="run the plan in DIR in a Drake simulation (writes DIR/simulation.json)")
    p.add_argument("dir", help="directory written by `jfto plan` (plan.npz, report.json)")
    p.add_argument("--task", default=None, help="task name or demonstration-set directory (default: from report.json)")
    p.add_argument("--reference", metavar="TASK", default=None,
                   help="first write DIR/plan.npz as TASK's reference IK plan (a demonstration followed with its "
                        "reference grasp; not the optimizer's plan), then simulate it")
    p.add_argument("--grip-force", type=float, default=None,
                   help="force per finger, N (default: SimCfg.grip_force_N, 20)")
    p.add_argument("--mass", type=float, default=None, metavar="KG",
                   help="the object's mass, kg (default: the task's task.json object_mass_kg, else "
                        "SimCfg.object_mass_kg, 0.2); simulation.json says which was used")
    p.add_argument("--time-step", type=float, default=None,
                   help="plant time step, s (default: SimCfg.time_step_s)")
    p.add_argument("--no-html", action="store_true", help="skip simulation.html")
    p.add_argument("--no-figures", action="store_true", help="skip simulation_errors.png")
    p.set_defaults(func=run)


def summary_lines(out: dict) -> list[str]:
    """The human-readable summary of a simulation.json dict."""
    m, mp, md = out["metrics"], out["metrics_plan"], out["metrics_difference"]
    lines = [f"held {out['held']}  dropped {out['dropped']}  slip {out['slip_m'] * 100:.2f} cm / "
             f"{out['slip_rad'] * 57.29578:.2f} deg  peak torque {out['peak_torque_ratio'] * 100:.0f}% of limit",
             f"  {'metric':18s} {'plan':>10s} {'simulated':>10s} {'|diff|':>10s}"]
    for k in ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density"):
        if m.get(k) is not None and mp.get(k) is not None:
            lines.append(f"  {k:18s} {mp[k]:10.4f} {m[k]:10.4f} {md.get(k, float('nan')):10.4f}")
    tr = out["tracking"]
    lines.append(f"  object tracking: max {tr['max_position_diff_m'] * 100:.2f} cm, "
                 f"{tr['max_rotation_diff_rad']:.3f} rad from the planned object")
    g = tr.get("grip")
    if g:
        lines.append(f"  grip: pads {', '.join(f'{f:.1f}' for f in g['normal_force_N'])} N; torque about the closing "
                     f"axis {g['torsion_demand_Nm']:.3f} N m needed (lever {g['lever_m'] * 100:.1f} cm), "
                     f"{g['torsion_capacity_Nm']:.3f} N m the pads resist")
    for e in out.get("intended_contacts") or []:
        lines.append(f"  intended contact {' / '.join(e['bodies'])}: {e['first_t']:.2f}-{e['last_t']:.2f} s, "
                     f"max {e['max_force_N']:.1f} N")
    if out["unexpected_contacts"]:
        lines.append(f"  unexpected contacts: {len(out['unexpected_contacts'])} pairs, first "
                     f"{out['unexpected_contacts'][0]['bodies']} at t={out['unexpected_contacts'][0]['first_t']:.2f} s")
    ph = out.get("object_physics")
    if ph:
        lines.append(f"  object mass {ph['mass_kg']:.3f} kg: {ph['mass_source']}; pad friction mu {ph['friction']:.2f}: "
                     f"{ph['friction_source']}")
    hm = out.get("holding_margin")
    if hm:
        tor = hm.get("max_mass_torsion_kg")
        lines.append(f"  holds up to {hm['max_mass_kg']:.3f} kg, {hm['margin']:.2f}x the object's {hm['mass_kg']:.3f} kg "
                     f"(along the pads 2 mu F / g = {hm['max_mass_shear_kg']:.3f} kg; about the closing axis "
                     + ("n/a, no pad patch measured" if tor is None else
                        f"mu F (s1 + s2) / (weight's torque per kg) = {tor:.3f} kg") + ")")
        lines.append(f"    at F = {hm['grip_force_N']:.1f} N per finger: {hm['grip_force_source']}")
    for f in out["failure_reasons"]:
        lines.append(f"  - {f}")
    return lines


def run(args) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from jfto_drake.sim.config import SimCfg
    from jfto_drake.sim.job import simulate_dir

    cfg = SimCfg()
    grip_source = None
    if args.grip_force is not None:
        if not args.grip_force > 0:
            from jfto_drake.errors import JftoError

            raise JftoError(f"--grip-force must be a positive force per finger in N (e.g. 20), got {args.grip_force}")
        cfg.grip_force_N, grip_source = args.grip_force, "--grip-force"
    if args.time_step is not None:
        if not args.time_step > 0:
            from jfto_drake.errors import JftoError

            raise JftoError(f"--time-step must be a positive number of seconds (e.g. 0.004), got {args.time_step}")
        cfg.time_step_s = args.time_step
    if args.reference:
        from jfto_drake.robot.piper import Piper
        from jfto_drake.bench.reference_plans import write_reference_plan_dir

        rep, _ = write_reference_plan_dir(Piper(), args.reference, args.dir)
        info = rep["reference_plan"]
        print(f"reference plan of {rep['task']}: demonstration {info['demo_index']}, {info['grasp_source']} grasp "
              f"(written to {args.dir}/plan.npz)")
    from jfto_drake.sim.plan_io import load_plan, read_plan_json

    load_plan(args.dir)  # a corrupt plan directory fails here, before the progress bar is drawn
    read_plan_json(Path(args.dir) / "report.json")
    bar = tqdm(desc="simulate", leave=False, mininterval=1.0)

    def progress(done, total, info):
        bar.total = total
        bar.update(done - bar.n)

    try:
        out, res, demos = simulate_dir(args.dir, args.task, cfg, progress=progress, mass_kg=args.mass,
                                       grip_force_source=grip_source)
    finally:
        bar.close()
    d = Path(args.dir)
    written = ["simulation.json"]
    if not args.no_html:
        _html(d, res, demos)
        written.append("simulation.html")
    if not args.no_figures:
        import numpy as np

        from jfto_drake.viz.plots import plot_object_errors

        plot_object_errors(d / "simulation_errors.png", np.asarray(out["phase"]), np.asarray(demos.resample(len(res.waypoint_rows))),
                           int(out["metrics"]["closest_demonstration"]), res.X_WO_plan, res.X_WO[res.waypoint_rows],
                           title=f"{out['task']}: plan and simulation")
        written.append("simulation_errors.png")
    print(f"simulated {out['task']} ({out['timing']['simulated_s']:.1f} s simulated in "
          f"{out['timing']['simulate_s']:.1f} s)")
    for line in summary_lines(out):
        print(line)
    print(f"  wrote {', '.join(str(d / w) for w in written)}")
    return 0


def _html(d, res, demos):
    """simulation.html: the plan's animation, then the recorded execution."""
    from jfto_drake.robot.piper import Piper
    from jfto_drake.sim.plan_io import load_plan
    from jfto_drake.viz import static_plan_html

    plan = load_plan(d)
    return static_plan_html(d / "simulation.html", Piper(), plan.q, plan.t, X_OG=plan.X_OG,
                            object_mesh=demos.object_mesh, object_points_O=demos.object_points_O,
                            scene_points_W=demos.scene_points_W, X_WO_demos=[x.X_WO for x in demos],
                            X_WO_sim=res.X_WO, t_sim=res.t, q_sim=res.q)
