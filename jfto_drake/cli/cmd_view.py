"""``jfto view DIR``: serve the plan in DIR (and its simulation) live in Meshcat on localhost."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("view", help="show a plan directory live in Meshcat (localhost)")
    p.add_argument("dir", help="directory written by `jfto plan` (plan.npz, report.json, simulation.json)")
    p.add_argument("--task", default=None, help="task name or directory (default: from report.json)")
    p.add_argument("--port", type=int, default=None, help="Meshcat port (default: the first free one from 7000)")
    p.add_argument("--seconds", type=float, default=None,
                   help="serve this long, then exit (default: until Ctrl-C)")
    p.add_argument("--density-samples", type=int, default=300, help="flow samples drawn (0: none)")
    p.add_argument("--grasps", type=int, default=40, help="GPG grasp candidates drawn (0: none)")
    p.add_argument("--screenshot", default=None, metavar="PNG",
                   help="instead of serving: render DIR/scene.html in headless chromium to PNG and exit")
    p.add_argument("--seek", type=float, default=1.0, help="animation time of the screenshot, s")
    p.set_defaults(func=run)


def run(args) -> int:
    import time

    if args.screenshot:
        from pathlib import Path

        from jfto_drake.viz.browser import render_html

        html = Path(args.dir) / "scene.html"
        shot = render_html(html, args.screenshot, seek_s=args.seek, width=960, height=640)
        print(f"wrote {args.screenshot} ({shot.n_meshes} robot meshes drawn, {len(shot.errors)} page errors)")
        return 0 if not shot.errors else 1

    from pathlib import Path

    from jfto_drake.sim.plan_io import load_plan, read_plan_json
    from jfto_drake.viz.meshcat_scene import new_meshcat
    from jfto_drake.viz.plan_dir import draw_plan_dir

    # the plan directory's files are checked before Meshcat starts: a corrupt one is a
    # one-line error, not a server left serving an empty scene
    load_plan(args.dir)
    for name in ("report.json", "simulation.json"):
        read_plan_json(Path(args.dir) / name)
    meshcat = new_meshcat(args.port)
    info = draw_plan_dir(meshcat, args.dir, task=args.task, n_density_samples=args.density_samples,
                         n_grasps=args.grasps)
    print(f"Meshcat (localhost only): {meshcat.web_url()}")
    print(f"  task {info['task']}: plan animation {info['duration_s']:.1f} s "
          f"({'with' if info['simulation'] else 'without'} the simulated execution); "
          "open Controls > Animations to play, pause or scrub")
    for k, why in info["skipped"].items():
        print(f"  not drawn: {k} ({why})")
    try:
        if args.seconds is not None:
            time.sleep(max(args.seconds, 0.0))
        else:
            print("  Ctrl-C to stop")
            while True:
                time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    return 0
