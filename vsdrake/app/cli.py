"""The ``vsdrake`` command: ``plan``, ``run``, ``tasks``, ``report`` (see ``vsdrake --help``)."""

from __future__ import annotations

import argparse
import logging
import os
import sys

from vsdrake.app.cli_noise import (
    add_image_model_arguments,
    add_settle_arguments,
    check_noise_px,
    noise_from_args,
    settle_options_from_args,
)
from vsdrake.app.runner import CAMERAS, METHODS, PLANTS, RunConfig, plan_task
from vsdrake.jsonio import write_json
from vsdrake.math.servo import DEPTH_MODES, ControllerConfig
from vsdrake.sim.simulate import RunOptions
from vsdrake.tasks import TaskFileError, load_tasks

log = logging.getLogger("vsdrake")


def add_controller_arguments(p: argparse.ArgumentParser, calibration: bool = True) -> None:
    """Options shared by ``plan``, ``run`` and ``sweep`` (``sweep`` takes grids of the noise
    and calibration errors instead: ``calibration=False``)."""
    d = ControllerConfig()
    g = p.add_argument_group("controller and plan")
    g.add_argument("--rate", type=float, default=1.0 / d.period_s, help="camera/control rate [Hz]")
    g.add_argument("--gain", type=float, default=d.gain, help="feedback gain k [1/s]")
    g.add_argument("--no-feedforward", action="store_true", help="disable the x_d_dot feedforward")
    g.add_argument("--max-linear-speed", type=float, default=d.max_linear_speed_mps, help="[m/s]")
    g.add_argument("--max-angular-speed", type=float, default=d.max_angular_speed_radps,
                   help="[rad/s]")
    g.add_argument("--depth-mode", choices=DEPTH_MODES, default=d.depth_mode,
                   help="plane (L2, default), point (L1), true (oracle), constant")
    g.add_argument("--distance-guess", type=float, default=d.distance_guess_m,
                   help="prior guess of the distance d_i from the initial camera to the target "
                        "plane [m]")
    g.add_argument("--duration", type=float, default=None,
                   help="fix the plan duration [s] (default: from the velocity bounds)")
    g.add_argument("--policy", choices=("margin", "paper"), default="margin",
                   help="plan candidate choice")
    if not calibration:
        g.add_argument("--seed", type=int, default=0, help="noise seed")
        add_image_model_arguments(g)
        return
    g.add_argument("--noise", type=float, default=None,
                   help="image noise std in K's image units (default: the camera's noise_px "
                        "times its pixel_size, 0 when the task file gives none)")
    g.add_argument("--noise-px", type=float, default=None,
                   help="image noise std in pixels (needs the camera's pixel_size in the task "
                        "file)")
    g.add_argument("--seed", type=int, default=0, help="noise seed")
    add_image_model_arguments(g)
    g.add_argument("--focal-error", type=float, default=0.0,
                   help="relative error of the focal length the controller believes")
    g.add_argument("--principal-point-error", type=float, nargs="+", default=None,
                   metavar=("DU", "DV"),
                   help="offset of the principal point the planner and controller believe, in "
                        "K's image units (one number: the same for u and v)")


def config_from_args(args, method: str = "planned") -> RunConfig:
    """Build (and validate) a :class:`RunConfig` from parsed arguments."""
    if not args.rate > 0.0:
        raise ValueError(f"--rate must be > 0, got {args.rate}")
    ctrl = ControllerConfig(
        period_s=1.0 / args.rate,
        gain=args.gain,
        feedforward=not args.no_feedforward,
        max_linear_speed_mps=args.max_linear_speed,
        max_angular_speed_radps=args.max_angular_speed,
        depth_mode=args.depth_mode,
        distance_guess_m=args.distance_guess,
    )
    opts = RunOptions()
    if hasattr(args, "settle_time"):
        opts = RunOptions(settle_time_s=args.settle_time,
                          on_leave_image=args.on_leave_image,
                          max_time_s=args.max_time,
                          image_tolerance=args.image_tolerance,
                          **settle_options_from_args(args))
    return RunConfig(
        method=method,
        controller=ctrl,
        options=opts,
        plant=getattr(args, "plant", "free"),
        **noise_from_args(args),
        seed=args.seed,
        desired_image=args.desired_image,
        still_frames=args.still_frames,
        focal_error=args.focal_error,
        duration_s=args.duration,
        policy=args.policy,
        save_logs=getattr(args, "save_logs", None),
        plots=getattr(args, "plots", None),
        meshcat=getattr(args, "meshcat", None),
        camera=getattr(args, "camera", "pinhole"),
        save_frames=getattr(args, "save_frames", None),
        frame_every=getattr(args, "frame_every", 10),
    )


def cmd_plan(args) -> int:
    suite = load_tasks(args.tasks)
    config = config_from_args(args)
    check_noise_px(suite, config)
    if args.samples < 2:
        raise ValueError(f"--samples must be >= 2, got {args.samples}")
    plans = []
    for task in suite.tasks:
        try:
            plans.append(plan_task(suite, task, config, args.samples))
        except ValueError as err:
            log.error("task %s: %s", task.name, err)
            plans.append({"name": task.name, "error": str(err), "warnings": [str(err)]})
    write_json(args.out, {"plans": plans})
    print(f"wrote {len(plans)} plan(s) to {args.out}")
    for p in plans:
        line = p.get("variant", "error")
        print(f"  {p['name']}: {line} {p.get('duration_s', float('nan')):.2f} s"
              + (f"  warnings: {p['warnings']}" if p["warnings"] else ""))
    if args.figures:
        from vsdrake.plots.figure_sets import save_plan_figures

        for path in save_plan_figures(suite, plans, args.figures):
            print(f"  figure {path}")
    return 0 if all("error" not in p for p in plans) else 1


def cmd_run(args) -> int:
    from vsdrake.app.batch import run_suite, stream_path

    suite = load_tasks(args.tasks)
    config = config_from_args(args, args.method)
    check_noise_px(suite, config)
    if config.camera == "rendered":
        from vsdrake.app.runner import check_rendered_camera

        try:
            check_rendered_camera(suite)
        except RuntimeError as err:  # this machine cannot render
            print(f"vsdrake run: error: {err}", file=sys.stderr)
            return 2

    def progress(done: int, total: int, r: dict) -> None:
        print(f"[{done}/{total}] {r['name']}: {r['status']}", flush=True)

    workers = args.workers
    if workers is None:  # local processes by default: one per core, at most one per task
        workers = max(1, min(os.cpu_count() or 1, len(suite.tasks)))
    try:
        results = run_suite(suite, config, args.out, workers=workers,
                            scheduler=args.scheduler, resume=args.resume,
                            on_result=None if args.quiet else progress)
    except (ImportError, OSError) as err:  # no dask; scheduler unreachable
        print(f"vsdrake run: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vsdrake run: interrupted; finished results are kept in {stream_path(args.out)}; "
              "rerun with --resume to run the rest", file=sys.stderr)
        return 130
    n_conv = sum(r["status"] == "converged" for r in results)
    print(f"wrote {len(results)} result(s) to {args.out} (stream {stream_path(args.out)}): "
          f"{n_conv} converged")
    for r in results:
        print(f"  {r['name']}: {r['status']}"
              + (f" ({r['final_position_error_m']:.2e} m, {r['final_rotation_error_deg']:.2e} deg)"
                 if "final_position_error_m" in r else f" {r.get('message', '')}"))
    return 0


def cmd_tasks(args) -> int:
    from vsdrake.tasks import save_tasks
    from vsdrake.tasks.builtin import builtin_suite
    from vsdrake.tasks.suites import random_suite

    if args.kind == "random":
        from dataclasses import replace as _replace

        from vsdrake.tasks.suites import DEFAULT_CAMERA, PAPER_CAMERA

        camera = PAPER_CAMERA if args.camera == "paper" else DEFAULT_CAMERA
        if args.pixel_size is not None or args.camera_noise_px:
            camera = _replace(camera, pixel_size=args.pixel_size,
                              noise_px=args.camera_noise_px)  # validated by CameraModel
        suite = random_suite(args.n, args.seed, camera=camera,
                             distance_m=(args.distance_min, args.distance_max),
                             cone_deg=args.cone_deg, roll_deg=args.roll_deg,
                             tilt_deg=args.tilt_deg, margin_fraction=args.margin,
                             max_tries=args.max_tries)
    else:
        suite = builtin_suite(args.name)
    path = save_tasks(suite, args.out)
    print(f"wrote {len(suite)} task(s) to {path}")
    return 0


def cmd_report(args) -> int:
    from vsdrake.app.report import write_report

    def edges(text: str, what: str) -> list[float]:
        try:
            return [float(x) for x in text.split(",")]
        except ValueError:
            raise ValueError(f"{what}: expected comma-separated numbers, got {text!r}") from None

    paths = write_report(args.results, args.out, task_files=args.tasks or (),
                         rotation_bins=edges(args.rotation_bins, "--rotation-bins"),
                         distance_bins=edges(args.distance_bins, "--distance-bins"))
    print(paths["markdown"].read_text(encoding="utf-8"))
    for kind, path in paths.items():
        print(f"  {kind}: {path}")
    return 0


def add_plan_parser(sub) -> None:
    """``vsdrake plan``."""
    p = sub.add_parser("plan", help="plan reference image trajectories for a task file")
    p.add_argument("--tasks", required=True, help="task file (JSON or YAML)")
    p.add_argument("--out", required=True, help="plans JSON file to write")
    p.add_argument("--samples", type=int, default=200, help="samples per plan")
    p.add_argument("--figures", default=None, help="directory for image/3D path figures")
    add_controller_arguments(p)
    p.set_defaults(func=cmd_plan)


def add_run_parser(sub) -> None:
    """``vsdrake run``."""
    r = sub.add_parser("run", help="simulate the closed loop on every task of a task file",
                       description="Simulate every task; results stream to OUT.jsonl as they "
                       "finish, then OUT is written in task order. A worker process that dies "
                       "gets its in-flight tasks resubmitted once on a fresh pool.")
    r.add_argument("--tasks", required=True, help="task file (JSON or YAML)")
    r.add_argument("--method", choices=METHODS, default="planned")
    r.add_argument("--out", required=True, help="results JSON file to write")
    r.add_argument("--plant", choices=PLANTS, default="free", help="camera plant")
    r.add_argument("--image-tolerance", type=float, default=RunOptions().image_tolerance,
                   help="stop once every point is this close to its reference after the plan "
                        "(normalised image units, i.e. rad)")
    r.add_argument("--settle-time", type=float, default=RunOptions().settle_time_s,
                   help="simulated time after the plan [s]")
    r.add_argument("--max-time", type=float, default=None, help="hard limit of simulated time")
    r.add_argument("--on-leave-image", choices=("stop", "continue"), default="stop",
                   help="stop (target lost) or continue when a point leaves the image")
    r.add_argument("--save-logs", default=None, help="directory for .npz records")
    r.add_argument("--plots", default=None, help="directory for figures")
    r.add_argument("--meshcat", default=None, metavar="FILE",
                   help="save a 3D replay (Drake Meshcat) of each run as a self-contained "
                        "HTML file, one per task: FILE with '_<task>' inserted before the "
                        "suffix, or with '{name}' replaced by the task name")
    r.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per CPU core, at most one per "
                        "task; 0: run in this process)")
    r.add_argument("--scheduler", default=None,
                   help="Dask scheduler address, e.g. tcp://host:8786 (needs vsdrake[dask]); "
                        "--workers is then ignored")
    r.add_argument("--resume", action="store_true",
                   help="keep the results in OUT.jsonl and run only the missing tasks")
    r.add_argument("-q", "--quiet", action="store_true", help="no line per finished task")
    cam = r.add_argument_group("camera")
    cam.add_argument("--camera", choices=CAMERAS, default="pinhole",
                     help="pinhole: exact projection; rendered: Drake RgbdSensor images and a "
                          "disc detector (needs camera.pixel_size in the task file)")
    cam.add_argument("--save-frames", default=None, metavar="DIR",
                     help="write every --frame-every-th camera frame as a PNG with the detected "
                          "(+), exact (x) and reference (square) points (--camera rendered)")
    cam.add_argument("--frame-every", type=int, default=10, metavar="K",
                     help="frame interval of --save-frames (default 10)")
    add_controller_arguments(r)
    add_settle_arguments(r)
    r.set_defaults(func=cmd_run)


def add_tasks_parser(sub) -> None:
    """``vsdrake tasks random|builtin``."""
    from vsdrake.tasks.builtin import BUILTIN_SUITES

    t = sub.add_parser("tasks", help="write a task file: random or built-in suite")
    kinds = t.add_subparsers(dest="kind", required=True)
    rnd = kinds.add_parser(
        "random", help="seeded random positioning tasks",
        description="N random tasks; initial and desired views drawn independently: distance "
        "to the target centroid ~ U(min, max), viewing direction uniform on the cap of "
        "--cone-deg about the target normal, roll about the optical axis ~ U(-r, r), tilt of "
        "the optical axis off the centroid ~ U(0, --tilt-deg). Views with a point behind the "
        "camera or within --margin of the image border are redrawn. Same arguments, same "
        "file (see vsdrake.tasks.suites.random_suite).")
    rnd.add_argument("--n", type=int, required=True, help="number of tasks")
    rnd.add_argument("--seed", type=int, default=0, help="random seed")
    rnd.add_argument("--out", required=True, help="task file to write (.json, .yaml)")
    rnd.add_argument("--distance-min", type=float, default=0.5, help="[m] (default 0.5)")
    rnd.add_argument("--distance-max", type=float, default=3.0, help="[m] (default 3.0)")
    rnd.add_argument("--cone-deg", type=float, default=60.0,
                     help="half-angle of the viewing cone about the target normal [deg]")
    rnd.add_argument("--roll-deg", type=float, default=180.0,
                     help="roll about the optical axis up to +-this [deg] (<= 180)")
    rnd.add_argument("--tilt-deg", type=float, default=10.0,
                     help="largest angle of the target centroid off the optical axis [deg]")
    rnd.add_argument("--margin", type=float, default=0.02,
                     help="reject views with a point within this fraction of the image size "
                          "of the border")
    rnd.add_argument("--max-tries", type=int, default=1000, help="draws per view before failing")
    rnd.add_argument("--camera", choices=("default", "pixel", "paper"), default="default",
                     help="default/pixel: 1280 x 960 px, f = 800 px; paper: the paper's camera "
                          "(f = 10 mm, 10 mm sensor, K in metres)")
    rnd.add_argument("--pixel-size", type=float, default=None,
                     help="camera.pixel_size: one pixel in K's image units (1e-5 for a 10 um "
                          "pixel with --camera paper; 1 with K in pixels)")
    rnd.add_argument("--camera-noise-px", type=float, default=0.0,
                     help="camera.noise_px: the camera's image noise std [px] (needs "
                          "--pixel-size)")
    rnd.set_defaults(func=cmd_tasks)
    blt = kinds.add_parser("builtin", help="a shipped suite: " + ", ".join(BUILTIN_SUITES))
    blt.add_argument("name", choices=BUILTIN_SUITES)
    blt.add_argument("--out", required=True, help="task file to write (.json, .yaml)")
    blt.set_defaults(func=cmd_tasks)


def add_report_parser(sub) -> None:
    """``vsdrake report``."""
    from vsdrake.app.report import DISTANCE_RATIO_BINS, ROTATION_BINS_DEG

    def csv(edges) -> str:
        return ",".join(f"{e:g}" for e in edges)

    p = sub.add_parser("report", help="success rates per method and difficulty; table, plots",
                       description="Summarise results files (.json or .jsonl streams) of any "
                       "methods: report.md, summary.json and success plots in --out.")
    p.add_argument("results", nargs="+", help="results files of vsdrake run")
    p.add_argument("--out", required=True, help="directory to write the report into")
    p.add_argument("--tasks", nargs="*", default=None,
                   help="task file(s) giving the geometry of results that lack it")
    p.add_argument("--rotation-bins", default=csv(ROTATION_BINS_DEG),
                   help="bin edges of the rotation angle [deg] (default %(default)s)")
    p.add_argument("--distance-bins", default=csv(DISTANCE_RATIO_BINS),
                   help="bin edges of the distance ratio (default %(default)s)")
    p.set_defaults(func=cmd_report)


def cmd_bench(args) -> int:
    from vsdrake.app.bench import format_bench, run_bench

    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    result = run_bench(args.out, repeats=args.repeats, t_end=args.sim_time,
                       samples=args.samples, throughput_tasks=args.throughput_tasks,
                       workers=args.workers, render_frames=args.render_frames)
    print(format_bench(result))
    print(f"wrote {args.out}")
    return 0


def add_bench_parser(sub) -> None:
    b = sub.add_parser("bench", help="per-step cost of the Drake loop vs a numpy loop, planner "
                                     "cost, suite throughput (medians and ratios, one run)")
    b.add_argument("--out", default="out/bench.json", help="JSON file to write")
    b.add_argument("--repeats", type=int, default=7, help="repetitions per figure")
    b.add_argument("--sim-time", type=float, default=8.0, help="simulated seconds per loop run")
    b.add_argument("--samples", type=int, default=1000, help="plan samples for the planner cost")
    b.add_argument("--throughput-tasks", type=int, default=0,
                   help="also time `run` on a random suite of this many tasks (0: skip)")
    b.add_argument("--workers", type=int, default=2, help="workers for the throughput figure")
    b.add_argument("--render-frames", type=int, default=60,
                   help="frames for the rendered camera's render + detect figure (0: skip)")
    b.set_defaults(func=cmd_bench)


def add_sweep_parser(sub) -> None:
    """``vsdrake sweep`` (see :mod:`vsdrake.app.sweep`)."""
    from vsdrake.app.sweep import add_parser

    add_parser(sub, sys.modules[__name__])


#: Adds one subcommand each; extend with another ``add_*_parser(sub)``.
SUBCOMMANDS = [add_plan_parser, add_run_parser, add_tasks_parser, add_report_parser,
               add_bench_parser, add_sweep_parser]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vsdrake", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except (TaskFileError, ValueError, FileNotFoundError) as err:
        print(f"vsdrake {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
