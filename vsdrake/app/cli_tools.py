"""``vsdrake tasks``, ``vsdrake report`` and ``vsdrake bench``: parsers and commands
(registered in :data:`vsdrake.app.cli.SUBCOMMANDS`)."""

from __future__ import annotations

import argparse

import numpy as np

from vsdrake.app.options import EXIT_OK, OptionError
from vsdrake.app.paths import OutputPathError, check_output_dir, check_output_file
from vsdrake.filenames import FIGURE_FORMATS

__all__ = ["add_tasks_parser", "add_report_parser", "add_bench_parser",
           "add_figure_format_argument", "add_camera_info_argument", "with_camera_info",
           "cmd_tasks", "cmd_report", "cmd_bench"]


def add_figure_format_argument(p: argparse.ArgumentParser) -> None:
    """Add ``--figure-format png|pdf|svg`` to a command that writes figures.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The parser of ``run`` (``--plots``), ``plan`` (``--figures``), ``report`` or
        ``sweep``.
    """
    p.add_argument("--figure-format", choices=FIGURE_FORMATS, default=FIGURE_FORMATS[0],
                   help="file format of the figures: png (raster) or pdf/svg (vector)")


def cmd_report(args) -> int:
    from vsdrake.app.report import check_bin_edges, write_report

    def edges(text: str, what: str) -> list[float]:
        try:
            values = [float(x) for x in text.split(",")]
        except ValueError:
            raise OptionError(f"{what}: expected comma-separated numbers, got {text!r}"
                              ) from None
        try:
            return check_bin_edges(values, what)
        except ValueError as err:
            raise OptionError(str(err)) from None

    bins = {"rotation_bins": edges(args.rotation_bins, "--rotation-bins"),
            "distance_bins": edges(args.distance_bins, "--distance-bins")}
    check_output_dir(args.out, "--out")
    try:
        paths = write_report(args.results, args.out, task_files=args.tasks or (), **bins,
                             figure_format=args.figure_format)
    except OSError as err:  # the inputs' errors are ValueErrors naming them: this is --out
        where = f" {err.filename}" if getattr(err, "filename", None) else ""
        raise OutputPathError(f"--out {args.out}: cannot write{where}: {err.strerror or err}"
                              ) from None
    print(paths["markdown"].read_text(encoding="utf-8"))
    for kind, path in paths.items():
        print(f"  {kind}: {path}")
    return EXIT_OK


def add_report_parser(sub) -> None:
    """``vsdrake report``."""
    from vsdrake.app.report import DISTANCE_RATIO_BINS, ROTATION_BINS_DEG

    def csv(edges) -> str:
        return ",".join(f"{e:g}" for e in edges)

    p = sub.add_parser("report", help="success rates per method and difficulty; table, plots",
                       description="Summarise results files (.json or .jsonl streams) of any "
                       "methods: report.md, summary.json and success plots in --out.")
    p.add_argument("results", nargs="+",
                   help="results files of vsdrake run (.json, or its .jsonl stream), or the "
                        "--out directory of vsdrake sweep; results made with different "
                        "settings are reported in separate tables, labelled by the settings "
                        "that differ")
    p.add_argument("--out", required=True, help="directory to write the report into")
    p.add_argument("--tasks", nargs="*", default=None,
                   help="task file(s) giving the geometry of results that lack it")
    p.add_argument("--rotation-bins", default=csv(ROTATION_BINS_DEG),
                   help="bin edges of the rotation angle [deg]")
    p.add_argument("--distance-bins", default=csv(DISTANCE_RATIO_BINS),
                   help="bin edges of the distance ratio")
    add_figure_format_argument(p)
    p.set_defaults(func=cmd_report)


def cmd_bench(args) -> int:
    from vsdrake.app.bench import format_bench, run_bench

    check_output_file(args.out, "--out")
    sizes = [int(float(x)) for x in args.batch_sizes.split(",") if x.strip()]
    result = run_bench(args.out, repeats=args.repeats, t_end=args.sim_time,
                       samples=args.samples, throughput_tasks=args.throughput_tasks,
                       workers=args.workers, render_frames=args.render_frames,
                       batch_sizes=sizes, suite_tasks=args.suite_tasks)
    print(format_bench(result))
    print(f"wrote {args.out}")
    return EXIT_OK


def add_bench_parser(sub) -> None:
    b = sub.add_parser("bench", help="per-step cost of the Drake loop vs a numpy loop, planner "
                                     "cost, suite throughput (medians and ratios, one run)")
    b.add_argument("--out", default="out/bench.json", help="JSON file to write")
    b.add_argument("--repeats", type=int, default=7, help="repetitions per figure")
    b.add_argument("--sim-time", type=float, default=8.0, help="simulated seconds per loop run")
    b.add_argument("--samples", type=int, default=1000, help="plan samples for the planner cost")
    b.add_argument("--batch-sizes", default="1,10,100,200,1000", metavar="M1,M2,...",
                   help="tasks per closed loop of the batched figures: us per task-step of "
                        "the Drake and numpy loops carrying M copies of the paper task, "
                        "planned and classical")
    b.add_argument("--suite-tasks", type=int, default=1000,
                   help="wall time of `run` (planned, --workers, default --batch) on a random "
                        "suite of this many tasks, and the waste ratio of its batches "
                        "(task-frames stepped per task-frame needed); 0: skip "
                        "(default %(default)s)")
    b.add_argument("--throughput-tasks", type=int, default=None,
                   help="the old name of --suite-tasks")
    b.add_argument("--workers", type=int, default=2,
                   help="workers for the suite figure")
    b.add_argument("--render-frames", type=int, default=60,
                   help="frames for the rendered camera's render + detect figure (0: skip)")
    b.set_defaults(func=cmd_bench)


def _tag_option(text: str):
    """``--tag FAMILY:ID:SIZE_M`` as an AprilTagTarget (OptionError otherwise)."""
    from vsdrake.tasks.target import parse_tag_spec

    try:
        return parse_tag_spec(text)
    except ValueError as err:
        raise OptionError(f"--tag {text}: {err}") from None


def _with_focal_px(camera, focal_px: float, name: str):
    """``camera`` with both focal lengths ``focal_px`` (a pixel camera only)."""
    from dataclasses import replace

    if name == "paper":
        raise OptionError("--focal-px: the paper camera's K is in metres (use --camera "
                          "default)")
    if not (np.isfinite(focal_px) and focal_px > 0.0):
        raise OptionError(f"--focal-px: must be > 0, got {focal_px}")
    K = np.array(camera.K, dtype=float)
    K[0, 0] = K[1, 1] = float(focal_px)
    try:
        return replace(camera, K=K)
    except ValueError as err:
        raise OptionError(f"--focal-px {focal_px}: {err}") from None


def _distortion_option(values: list[float]) -> np.ndarray:
    """``--distortion K1 K2 P1 P2 [K3]`` as 5 coefficients (OptionError otherwise)."""
    from vsdrake.geometry.distortion import as_coefficients

    try:
        return as_coefficients(values, "--distortion")
    except ValueError as err:
        raise OptionError(f"{err} (e.g. --distortion -0.28 0.09 0.001 -0.0005)") from None


def _random_camera(args):
    """The camera of ``vsdrake tasks random``: ``--camera-info``, else ``--camera`` with
    ``--focal-px``; then ``--pixel-size``, ``--camera-noise-px`` and ``--distortion``."""
    from dataclasses import replace

    from vsdrake.tasks.suites import DEFAULT_CAMERA, PAPER_CAMERA

    if args.camera_info is not None:
        if args.camera != "default" or args.focal_px is not None or args.pixel_size is not None:
            raise OptionError("--camera-info: the calibration file gives the camera; drop "
                              "--camera, --focal-px and --pixel-size")
        camera = _camera_info_option(args.camera_info).camera_model()
    else:
        camera = PAPER_CAMERA if args.camera == "paper" else DEFAULT_CAMERA
        if args.focal_px is not None:
            camera = _with_focal_px(camera, args.focal_px, args.camera)
    fields = {}
    if args.pixel_size is not None or args.camera_noise_px:
        fields.update(pixel_size=args.pixel_size if args.pixel_size is not None
                      else camera.pixel_size, noise_px=args.camera_noise_px)
    if args.distortion is not None:
        fields["distortion"] = _distortion_option(args.distortion)
    try:  # validated by CameraModel
        return replace(camera, **fields) if fields else camera
    except ValueError as err:
        given = " ".join(f"--{k.replace('_', '-')} {getattr(args, k)}" for k in
                         ("pixel_size", "camera_noise_px", "distortion")
                         if getattr(args, k) not in (None, 0.0))
        raise OptionError(f"{given} (camera {args.camera}): {err}") from None


def _camera_info_option(path: str):
    """``--camera-info FILE`` read (OptionError naming the file and key otherwise)."""
    from vsdrake.tasks.calibration import CalibrationFileError, load_camera_info

    try:
        return load_camera_info(path)
    except CalibrationFileError as err:
        raise OptionError(f"--camera-info: {err}") from None


#: The help of ``--camera-info`` on ``run`` and ``sweep``.
CAMERA_INFO_RUN_HELP = (
    "the camera of every task from a calibration file (ROS camera_info YAML, OpenCV YAML/JSON): "
    "its K, image size (pixel_size 1) and lens replace the task file's camera and every "
    "per-task camera; the task file's noise_px is kept (a calibration has no noise); a task "
    "whose views do not fit the file's image is refused (exit 2)")


def add_camera_info_argument(p) -> None:
    """``--camera-info FILE`` of ``vsdrake run`` and ``vsdrake sweep``.

    Parameters
    ----------
    p : argparse.ArgumentParser or argparse._ArgumentGroup
        Where to add it.
    """
    p.add_argument("--camera-info", default=None, metavar="FILE", help=CAMERA_INFO_RUN_HELP)


def with_camera_info(suite, path, check_image: bool = True):
    """``suite`` with every task's camera that of the calibration file ``path``.

    The file's K, image bounds (pixel_size 1) and lens replace the suite's camera and every
    per-task override; each camera keeps its ``noise_px`` (a calibration holds none). The
    suite is rebuilt, so every view is checked again (in front of the camera, no three points
    collinear), and with ``check_image`` the initial and desired views must be inside the
    file's image (:func:`~vsdrake.tasks.visibility.check_views_inside_image`).

    Parameters
    ----------
    suite : vsdrake.tasks.TaskSuite
        The tasks as read.
    path : str or os.PathLike
        The ``--camera-info`` file.
    check_image : bool
        Refuse tasks whose views leave the file's image (False: ``--on-leave-image
        continue``).

    Returns
    -------
    vsdrake.tasks.TaskSuite
        The tasks with the file's camera; a per-task camera remains only where its noise_px
        differs from the file camera's.

    Raises
    ------
    OptionError
        The file cannot be used, or a task does not fit it (the file and task named).
    """
    from dataclasses import replace

    from vsdrake.tasks.model import TaskFileError
    from vsdrake.tasks.visibility import check_views_inside_image

    calibration = _camera_info_option(str(path))
    camera = calibration.camera_model(noise_px=suite.camera.noise_px)
    tasks = []
    for task in suite.tasks:
        own = task.camera
        if own is not None and own.noise_px != camera.noise_px:
            own = calibration.camera_model(noise_px=own.noise_px)
        else:
            own = None
        tasks.append(replace(task, camera=own))
    w, h = calibration.image_size
    what = f"--camera-info {path} ({w}x{h} px)"
    try:
        out = replace(suite, camera=camera, tasks=tuple(tasks))
        if check_image:
            check_views_inside_image(out)
    except (TaskFileError, ValueError) as err:
        raise OptionError(f"{what}: the tasks do not fit this camera: {err}") from None
    return out


def cmd_tasks(args) -> int:
    from vsdrake.tasks import save_tasks
    from vsdrake.tasks.builtin import builtin_suite
    from vsdrake.tasks.suites import random_suite

    check_output_file(args.out, "--out")
    if args.kind == "random":
        from dataclasses import replace as _replace

        camera = _random_camera(args)
        tag = None if args.tag is None else _tag_option(args.tag)
        suite = random_suite(args.n, args.seed, camera=camera,
                             distance_m=(args.distance_min, args.distance_max),
                             cone_deg=args.cone_deg, roll_deg=args.roll_deg,
                             tilt_deg=args.tilt_deg, margin_fraction=args.margin,
                             max_tries=args.max_tries, tilt_min_deg=args.tilt_min_deg,
                             points_O=None if tag is None else tag.points_O())
        if tag is not None:
            suite = _replace(suite, tag=tag)
    else:
        suite = builtin_suite(args.name)
    try:
        path = save_tasks(suite, args.out)
    except OSError as err:
        raise OutputPathError(f"--out {args.out}: cannot write: {err.strerror or err}") from None
    print(f"wrote {len(suite)} task(s) to {path}")
    return 0


def add_tasks_parser(sub) -> None:
    """``vsdrake tasks random|arm-random|builtin``."""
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
    rnd.add_argument("--distance-min", type=float, default=0.5, help="[m]")
    rnd.add_argument("--distance-max", type=float, default=3.0, help="[m]")
    rnd.add_argument("--cone-deg", type=float, default=60.0,
                     help="half-angle of the viewing cone about the target normal [deg]")
    rnd.add_argument("--roll-deg", type=float, default=180.0,
                     help="roll about the optical axis up to +-this [deg] (<= 180)")
    rnd.add_argument("--tilt-deg", type=float, default=10.0,
                     help="largest angle of the target centroid off the optical axis [deg]")
    rnd.add_argument("--tilt-min-deg", type=float, default=0.0,
                     help="smallest tilt of the target centroid off the optical axis [deg] "
                          "(e.g. 10 with --tilt-deg 22: target near the border of the view)")
    rnd.add_argument("--margin", type=float, default=0.02,
                     help="reject views with a point within this fraction of the image size "
                          "of the border")
    rnd.add_argument("--max-tries", type=int, default=1000, help="draws per view before failing")
    rnd.add_argument("--camera", choices=("default", "pixel", "paper"), default="default",
                     help="default/pixel: 1280 x 960 px, f = 800 px; paper: the paper's camera "
                          "(f = 10 mm, 10 mm sensor, K in metres)")
    rnd.add_argument("--focal-px", type=float, default=None,
                     help="both focal lengths of the pixel camera [px] (default: 800)")
    rnd.add_argument("--tag", default=None, metavar="FAMILY:ID:SIZE_M",
                     help="the target is this AprilTag (e.g. tag36h11:7:0.12; SIZE_M the "
                          "edge of the black square [m]) instead of the 0.2 m square of points")
    rnd.add_argument("--pixel-size", type=float, default=None,
                     help="camera.pixel_size: one pixel in K's image units (1e-5 for a 10 um "
                          "pixel with --camera paper; 1 with K in pixels)")
    rnd.add_argument("--camera-noise-px", type=float, default=0.0,
                     help="camera.noise_px: the camera's image noise std [px] (needs "
                          "--pixel-size)")
    rnd.add_argument("--distortion", type=float, nargs="+", default=None, metavar="K",
                     help="camera.distortion K1 K2 P1 P2 [K3]: the lens, OpenCV's plumb_bob "
                          "coefficients (e.g. -0.28 0.09 0.001 -0.0005); the views must be "
                          "inside the distorted image")
    rnd.add_argument("--camera-info", default=None, metavar="FILE",
                     help="the camera from a calibration file (ROS camera_info YAML, OpenCV "
                          "YAML/JSON): K, image size, pixel_size 1 and the lens")
    rnd.set_defaults(func=cmd_tasks)
    from vsdrake.app.cli_arm import add_arm_random_parser

    add_arm_random_parser(kinds)
    blt = kinds.add_parser("builtin", help="a shipped suite: " + ", ".join(BUILTIN_SUITES))
    blt.add_argument("name", choices=BUILTIN_SUITES, help="the suite to write")
    blt.add_argument("--out", required=True, help="task file to write (.json, .yaml)")
    blt.set_defaults(func=cmd_tasks)
