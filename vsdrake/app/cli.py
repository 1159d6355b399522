"""The ``vsdrake`` command: ``plan``, ``run``, ``tasks``, ``report``, ``bench`` (see ``vsdrake
--help``).

Every command checks its options (:mod:`vsdrake.app.options`) and output paths
(:mod:`vsdrake.app.paths`) before any work starts, and ends with one of the exit codes of
:data:`vsdrake.app.options.EXIT_CODES_HELP`.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading

from vsdrake import __version__
from vsdrake.app.cli_arm import add_arm_arguments, arm_spec_from_args, check_arm_options
from vsdrake.app.cli_noise import (
    add_image_model_arguments,
    add_settle_arguments,
    check_noise_px,
    noise_from_args,
    settle_options_from_args,
)
from vsdrake.app.cli_tools import (
    add_bench_parser,
    add_camera_info_argument,
    add_figure_format_argument,
    add_report_parser,
    add_tasks_parser,
    with_camera_info,
)
from vsdrake.app.detect import add_detect_parser
from vsdrake.app.executors import LOG_FORMAT
from vsdrake.app.help_format import use_defaults_formatter
from vsdrake.app.options import (
    EXIT_BAD_INPUT,
    EXIT_CODES_HELP,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TASK_FAILED,
    document_bounds,
    validate_numeric_options,
)
from vsdrake.app.outputs import RunOutputs, check_task_files
from vsdrake.app.paths import (
    OutputWriteError,
    check_output_dir,
    check_output_file,
    task_output_path,
    write_output_json,
)
from vsdrake.app.photos import add_photo_arguments, check_photo_options, cmd_plan_photos
from vsdrake.app.run import plan_task
from vsdrake.app.unit_checks import print_unit_warnings
from vsdrake.control.servo import DEPTH_MODES, ControllerConfig
from vsdrake.planning.plan import DEFAULT_SAFETY_MARGIN, POLICIES
from vsdrake.setup.config import CAMERAS, METHODS, PLANTS, RunConfig
from vsdrake.sim.run_options import RunOptions
from vsdrake.tasks import TaskFileError, load_tasks
from vsdrake.tasks.units import task_scale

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
                   help="plane (L2), point (L1), true (oracle), constant")
    g.add_argument("--distance-guess", type=float, default=d.distance_guess_m,
                   help="prior guess of the distance d_i from the initial camera to the target "
                        "plane [m]")
    g.add_argument("--duration", type=float, default=None,
                   help="fix the plan duration [s] (default: from the velocity bounds)")
    g.add_argument("--policy", choices=POLICIES, default="margin",
                   help="plan candidate choice: margin/paper (analytic candidates, optimised "
                        "path when none keeps --safety-margin), analytic (never optimise), "
                        "optimized (always optimise)")
    g.add_argument("--safety-margin", type=float, default=DEFAULT_SAFETY_MARGIN,
                   help="image margin, as a fraction of the image half-size, below which the "
                        "planner optimises a path")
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
    g.add_argument("--distortion-error", type=float, default=0.0,
                   help="relative error of the lens's k1 and k2 the estimation side believes "
                        "when it undistorts the images (a camera with distortion)")
    g.add_argument("--principal-point-error", type=float, nargs="+", default=None,
                   metavar=("DU", "DV"),
                   help="offset of the principal point the planner and controller believe, in "
                        "K's image units (one number: the same for u and v)")


def add_delay_arguments(g, camera_delay: bool = True) -> None:
    """``--camera-delay-frames`` (the simulated loop's camera delay; ``run``) and
    ``--no-delay-compensation`` (``run``, ``serve``)."""
    if camera_delay:
        g.add_argument("--camera-delay-frames", type=int, default=0, metavar="N",
                       help="the camera delivers each frame N frames late, with its capture "
                            "time (a real camera's 50-150 ms latency)")
    g.add_argument("--no-delay-compensation", action="store_true",
                   help="do not predict late images to the present from the twists commanded "
                        "since capture (on by default whenever the image's age is known)")


#: The help of ``--batch`` (``run`` and ``sweep``).
BATCH_HELP = ("tasks simulated together, at most M per batch (one job on a worker; its results "
              "arrive together; a batch that fails is retried task by task); tasks of similar "
              "expected duration share a batch. Default: about 2 batches per worker of equal "
              "expected cost, at most 1000 tasks each, for the free-flying pinhole camera; "
              "always 1 with --plant arm, --camera rendered or --meshcat. Results do not depend "
              "on it (--resume ignores it)")


def add_batch_argument(p: argparse.ArgumentParser) -> None:
    """``--batch M`` of ``run`` and ``sweep``."""
    p.add_argument("--batch", type=int, default=None, metavar="M", help=BATCH_HELP)


def config_from_args(args, method: str = "planned") -> RunConfig:
    """The :class:`~vsdrake.setup.config.RunConfig` (what changes results) of parsed (and
    validated) arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``plan``, ``run`` or ``sweep``.
    method : str
        The method.

    Returns
    -------
    RunConfig
    """
    ctrl = ControllerConfig(
        period_s=1.0 / args.rate,
        gain=args.gain,
        feedforward=not args.no_feedforward,
        max_linear_speed_mps=args.max_linear_speed,
        max_angular_speed_radps=args.max_angular_speed,
        depth_mode=args.depth_mode,
        distance_guess_m=args.distance_guess,
        delay_compensation=not getattr(args, "no_delay_compensation", False),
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
        distortion_error=getattr(args, "distortion_error", 0.0),
        duration_s=args.duration,
        policy=args.policy,
        safety_margin=args.safety_margin,
        camera=getattr(args, "camera", "pinhole"),
        camera_delay_frames=getattr(args, "camera_delay_frames", 0),
        arm=arm_spec_from_args(args),
    )


def outputs_from_args(args) -> RunOutputs:
    """Where ``vsdrake run`` writes its outputs (:class:`~vsdrake.app.outputs.RunOutputs`).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    RunOutputs
    """
    return RunOutputs(
        save_logs=getattr(args, "save_logs", None),
        plots=getattr(args, "plots", None),
        figure_format=getattr(args, "figure_format", "png"),
        meshcat=getattr(args, "meshcat", None),
        save_frames=getattr(args, "save_frames", None),
        frame_every=getattr(args, "frame_every", 10),
    )


def load_run_tasks(args):
    """The task file of ``run`` or ``sweep``, with ``--camera-info``'s camera if given
    (:func:`~vsdrake.app.cli_tools.with_camera_info`)."""
    suite = load_tasks(args.tasks)
    if getattr(args, "camera_info", None) is not None:
        check = getattr(args, "on_leave_image", "stop") != "continue"
        suite = with_camera_info(suite, args.camera_info, check_image=check)
    return suite


def _refuse_views_outside_image(args, suite) -> None:
    """Refuse up front the tasks that start or end with points outside the image."""
    if getattr(args, "on_leave_image", "stop") != "continue":
        from vsdrake.tasks.visibility import check_views_inside_image

        check_views_inside_image(suite)


def cmd_plan(args) -> int:
    check_photo_options(args)
    if args.images is not None:  # teach by showing with a real camera: vsdrake.app.photos
        return cmd_plan_photos(args, config_from_args(args))
    check_output_file(args.out, "--out", {"--tasks": args.tasks})
    if args.figures:
        check_output_dir(args.figures, "--figures")
    suite = load_tasks(args.tasks)
    print_unit_warnings(args, suite, "plan")
    _refuse_views_outside_image(args, suite)
    config = config_from_args(args)
    check_noise_px(suite, config)
    if args.figures:  # the figures are named after the tasks
        for name in suite.names:
            task_output_path(args.figures, f"{name}_plan.png")
    plans = []
    for task in suite.tasks:
        try:
            plans.append(plan_task(suite, task, config, args.samples))
        except ValueError as err:
            log.error("task %s: %s", task.name, err)
            plans.append({"name": task.name, "error": str(err), "warnings": [str(err)]})
    write_output_json(args.out, {"plans": plans})
    print(f"wrote {len(plans)} plan(s) to {args.out}")
    for task, p in zip(suite.tasks, plans, strict=True):
        line = p.get("variant", "error")
        duration = p.get("duration_s")
        print(f"  {p['name']}: {line} " + ("-" if duration is None else f"{duration:.2f} s")
              + f"; {scale_text(task_scale(suite, task))}"
              + (f"  warnings: {p['warnings']}" if p["warnings"] else ""))
    if args.figures:
        from vsdrake.plots.figure_sets import save_plan_figures

        for path in save_plan_figures(suite, plans, args.figures, args.figure_format):
            print(f"  figure {path}")
    return EXIT_OK if all("error" not in p for p in plans) else EXIT_TASK_FAILED


def scale_text(s) -> str:
    """A task's size as ``vsdrake plan`` prints it (so that a unit mistake shows).

    Parameters
    ----------
    s : vsdrake.tasks.units.TaskScale
        The task's scale.

    Returns
    -------
    str
        E.g. ``rotation 160.0 deg, distance 1.00 m -> 0.600 m (travel 0.5 m)``.
    """
    return (f"rotation {s.rotation_deg:.1f} deg, distance {s.initial_distance_m:.3g} m -> "
            f"{s.desired_distance_m:.3g} m (travel {s.travel_m:.3g} m)")


def check_run_outputs(args) -> None:
    """The output paths of ``vsdrake run`` (and commands like it), before anything runs
    (nothing is created: a refused run leaves no folder)."""
    from vsdrake.app.stream import stream_path

    inputs = {"--tasks": args.tasks}
    check_output_file(args.out, "--out", inputs)
    check_output_file(stream_path(args.out), "--out (its stream)", inputs)
    for option, value in (("--save-logs", args.save_logs), ("--plots", args.plots),
                          ("--save-frames", getattr(args, "save_frames", None))):
        if value:
            check_output_dir(value, option)
    if args.meshcat:
        check_output_file(args.meshcat, "--meshcat", inputs)


def check_run_task_files(args, suite, config: RunConfig, outputs: RunOutputs) -> None:
    """Every per-task file of ``vsdrake run`` (``--save-logs``, ``--plots``, ``--meshcat``)
    against the task file, ``--out``, its stream and lock, and each other, before work
    (:func:`~vsdrake.app.outputs.check_task_files`)."""
    from vsdrake.app.stream import lock_path, stream_path

    stream = stream_path(args.out)
    check_task_files(suite.names, config, outputs,
                     {"--tasks": args.tasks, "--out": args.out, "--out (its stream)": stream,
                      "--out (its lock)": lock_path(stream)})


def cmd_run(args) -> int:
    from vsdrake.app.executors import batch_note, run_suite
    from vsdrake.app.progress import Progress, summary_lines
    from vsdrake.app.stream import stream_path

    if args.resume and args.overwrite:
        raise ValueError("--resume and --overwrite exclude each other (keep or drop the "
                         "results in the stream?)")
    check_run_outputs(args)
    suite = load_run_tasks(args)
    print_unit_warnings(args, suite, "run")
    _refuse_views_outside_image(args, suite)
    config = config_from_args(args, args.method)
    outputs = outputs_from_args(args)
    outputs.check_for(config)
    check_run_task_files(args, suite, config, outputs)
    check_noise_px(suite, config)
    check_arm_options(suite, config)
    if config.camera == "rendered":
        from vsdrake.setup.settings import check_rendered_camera

        try:
            check_rendered_camera(suite)
        except RuntimeError as err:  # this machine cannot render
            print(f"vsdrake run: error: {err}", file=sys.stderr)
            return EXIT_BAD_INPUT

    progress = Progress(quiet=args.quiet)
    workers = args.workers
    if workers is None:  # local processes by default: one per core, at most one per task
        workers = max(1, min(os.cpu_count() or 1, len(suite.tasks)))
    note = batch_note(config, args.batch, outputs)
    if note:
        print(f"vsdrake run: note: {note}", file=sys.stderr)
    try:
        results = run_suite(suite, config, args.out, outputs=outputs, workers=workers,
                            scheduler=args.scheduler, resume=args.resume,
                            overwrite=args.overwrite, on_start=progress.start,
                            on_result=progress.result, batch=args.batch,
                            task_timeout=args.task_timeout)
    except ImportError as err:  # no dask
        print(f"vsdrake run: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        progress.close()
        print(f"vsdrake run: interrupted; finished results are kept in {stream_path(args.out)} "
              f"({args.out} is written only by a run that finishes); rerun with --resume to "
              "run the rest", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OutputWriteError:
        progress.close()
        raise
    progress.close()
    print(f"wrote {len(results)} result(s) to {args.out} (stream {stream_path(args.out)})")
    for line in summary_lines(results, quiet=args.quiet):
        print(line)
    failed = any(r.get("status") == "error" or r.get("output_errors") for r in results)
    return EXIT_TASK_FAILED if failed else EXIT_OK


def add_plan_parser(sub) -> None:
    """``vsdrake plan``."""
    p = sub.add_parser("plan", help="plan reference image trajectories for a task file or "
                       "from three photos of an AprilTag")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--tasks", help="task file (JSON or YAML)")
    add_photo_arguments(p, source)
    p.add_argument("--out", required=True, help="plans JSON file to write")
    p.add_argument("--samples", type=int, default=200, help="samples per plan")
    p.add_argument("--figures", default=None, help="directory for image/3D path figures")
    add_figure_format_argument(p)
    p.add_argument("--on-leave-image", choices=("stop", "continue"), default="stop",
                   help="stop: refuse tasks whose initial or desired view has points outside "
                        "the image; continue: treat the sensor as unbounded")
    add_controller_arguments(p)
    p.set_defaults(func=cmd_plan)


def add_run_parser(sub) -> None:
    """``vsdrake run``."""
    r = sub.add_parser("run", help="simulate the closed loop on every task of a task file",
                       description="Simulate every task; results stream to OUT.jsonl as they "
                       "finish, then OUT is written in task order. A worker process that dies "
                       "gets its in-flight tasks resubmitted once on a fresh pool.")
    r.add_argument("--tasks", required=True, help="task file (JSON or YAML)")
    r.add_argument("--method", choices=METHODS, default="planned",
                   help="planned: track the planned image trajectories; classical: IBVS "
                        "straight to the desired image")
    r.add_argument("--out", required=True, help="results JSON file to write")
    r.add_argument("--plant", choices=PLANTS, default="free", help="camera plant")
    r.add_argument("--image-tolerance", type=float, default=RunOptions().image_tolerance,
                   help="stop once every point is this close to its reference after the plan "
                        "(normalised image units, i.e. rad)")
    r.add_argument("--settle-time", type=float, default=RunOptions().settle_time_s,
                   help="simulated time after the plan [s]")
    r.add_argument("--max-time", type=float, default=None, help="hard limit of simulated time")
    r.add_argument("--on-leave-image", choices=("stop", "continue"), default="stop",
                   help="stop (target lost) or continue when a point leaves the image; with "
                        "stop, tasks that start or end outside the image are refused up front")
    r.add_argument("--save-logs", default=None, help="directory for .npz records")
    r.add_argument("--plots", default=None, help="directory for figures")
    add_figure_format_argument(r)
    r.add_argument("--meshcat", default=None, metavar="FILE",
                   help="save a 3D replay (Drake Meshcat) of each run as a self-contained "
                        "HTML file, one per task: FILE with '_<task>' inserted before the "
                        "suffix, or with '{name}' replaced by the task name")
    r.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per CPU core, at most one per "
                        "task; 0: run in this process)")
    r.add_argument("--scheduler", default=None,
                   help="Dask scheduler address, e.g. tcp://host:8786, or the path of a "
                        "scheduler file (dask scheduler --scheduler-file; needs vsdrake[dask]); "
                        "--workers is then ignored")
    add_batch_argument(r)
    r.add_argument("--task-timeout", type=float, default=None, metavar="S",
                   help="wall-clock seconds a task may run on a local worker (a batch: S "
                        "times its tasks) before its worker is taken as hung (stopped) and "
                        "its tasks run again, each alone; default: automatic, at least 600 s "
                        "per job and 10 times its expected time at the slowest speed measured "
                        "in the run; 0: no timeout. A job sent to a fresh pool gets 300 s more "
                        "(its worker's start-up)")
    r.add_argument("--resume", action="store_true",
                   help="keep the results in OUT.jsonl made by the same task content and "
                        "settings; run the others (it says how many and why)")
    r.add_argument("--overwrite", action="store_true",
                   help="start OUT.jsonl afresh even if it holds results of an earlier run "
                        "(without --resume or --overwrite such a stream is refused)")
    r.add_argument("-q", "--quiet", action="store_true",
                   help="nothing per task: no progress, only the summary at the end")
    cam = r.add_argument_group("camera")
    cam.add_argument("--camera", choices=CAMERAS, default="pinhole",
                     help="pinhole: exact projection; rendered: Drake RgbdSensor images and a "
                          "disc detector (needs camera.pixel_size in the task file)")
    add_camera_info_argument(cam)
    cam.add_argument("--save-frames", default=None, metavar="DIR",
                     help="write every --frame-every-th camera frame as a PNG with the detected "
                          "(+), exact (x) and reference (square) points (--camera rendered)")
    cam.add_argument("--frame-every", type=int, default=10, metavar="K",
                     help="frame interval of --save-frames")
    add_delay_arguments(cam)
    add_arm_arguments(r)
    add_controller_arguments(r)
    add_settle_arguments(r)
    r.set_defaults(func=cmd_run)


def add_sweep_parser(sub) -> None:
    """``vsdrake sweep`` (see :mod:`vsdrake.app.sweep`)."""
    from vsdrake.app.sweep import add_parser

    add_parser(sub, sys.modules[__name__])


def add_lcm_parsers(sub) -> None:
    """``vsdrake serve`` and ``vsdrake station`` (:mod:`vsdrake.app.serve`,
    :mod:`vsdrake.app.station`)."""
    from vsdrake.app.serve import add_serve_parser
    from vsdrake.app.station import add_station_parser

    add_serve_parser(sub, sys.modules[__name__])
    add_station_parser(sub, sys.modules[__name__])


#: Adds one subcommand each; extend with another ``add_*_parser(sub)``.
SUBCOMMANDS = [add_plan_parser, add_run_parser, add_tasks_parser, add_report_parser,
               add_bench_parser, add_sweep_parser,  # report and bench: vsdrake.app.cli_tools
               add_detect_parser,  # vsdrake.app.detect
               add_lcm_parsers]  # serve and station


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vsdrake", description="Planned image-based visual servoing on Drake: plan, run, "
        "tasks, report, bench, serve and station.", epilog=EXIT_CODES_HELP)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}",
                        help="print the version of vsdrake and exit")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log what each step does (level INFO)")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    _add_epilog(parser, EXIT_CODES_HELP)  # the exit codes in every command's -h
    use_defaults_formatter(parser)  # every option's default in every command's -h
    document_bounds(parser)  # each numeric option's allowed values in its -h
    return parser


def _add_epilog(parser: argparse.ArgumentParser, text: str) -> None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                command.epilog = command.epilog or text
                _add_epilog(command, text)


#: Signals that interrupt a command like Ctrl-C: finished results are kept, exit code 130.
#: SIGHUP is what a closed terminal or a lost ssh session sends.
INTERRUPT_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _interrupt_on_sigterm(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format=LOG_FORMAT)
    in_main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, _interrupt_on_sigterm) for s in INTERRUPT_SIGNALS
                } if in_main else {}
    try:
        validate_numeric_options(args)
        return args.func(args)
    except OutputWriteError as err:  # after work: disk full; what was kept is said
        print(f"vsdrake {args.command}: error: {err}", file=sys.stderr)
        return EXIT_TASK_FAILED
    except (TaskFileError, ValueError, OSError) as err:  # options, task file, paths, lock
        print(f"vsdrake {args.command}: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as err:
        print(f"vsdrake {args.command}: interrupted{f' ({err})' if str(err) else ''}",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
