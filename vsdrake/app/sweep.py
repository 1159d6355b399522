"""``vsdrake sweep``: one task file over a grid of image noise and calibration errors.

Every point of the grid (method x noise x focal error x principal-point error) is one
``vsdrake run`` of the whole task file through the same executor
(:func:`vsdrake.app.executors.run_suite`: local processes, Dask, results streamed, ``resume``),
written to ``OUT/runs/<method>_<point>.json`` (and its ``.jsonl`` stream). The summary of
each point has:

* ``tasks``, ``refused`` (``status: error``: the task was refused at planning or failed),
  ``target_lost``, ``converged`` (the run's tolerances, recorded in each result) and
  ``success_rate`` (= converged / tasks);
* ``within``: for each ``(relative, deg)`` pair, the number of tasks whose final camera is
  within ``relative`` of the goal's distance to the target and ``deg`` of its rotation;
* the final position error relative to the goal's distance and the final rotation error
  [deg] (median and 90th percentile over the runs that were not refused: a refused task has
  no final pose) and the median final depth-estimate error and simulated time.

``sweep.md`` (Markdown table), ``sweep.json`` (the summaries) and ``sweep.png`` (success
rate, position and rotation errors against the noise, one line per method and calibration
error, :func:`vsdrake.plots.sweep_plots.plot_sweep`) are written to ``OUT``.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from vsdrake.app.executors import run_suite
from vsdrake.app.options import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK, EXIT_TASK_FAILED
from vsdrake.app.paths import check_output_dir, write_error
from vsdrake.filenames import number_label
from vsdrake.jsonio import write_json, write_text_atomic
from vsdrake.setup.config import RunConfig
from vsdrake.tasks import TaskSuite

__all__ = ["SweepGrid", "run_sweep", "summarize_point", "sweep_table", "point_label"]

log = logging.getLogger(__name__)


class SweepGrid:
    """The grid of a sweep.

    Parameters
    ----------
    methods : methods to compare (``planned``, ``classical``).
    noise : noise levels, in pixels if ``noise_in_px`` (needs the cameras' ``pixel_size``)
        else in K's image units.
    focal_errors : relative focal-length errors. principal_point_errors : principal-point
        offsets in K's image units (the same for u and v).
    distortion_errors : relative errors of the believed lens's k1 and k2 (cameras with a
        lens).
    within : ``(relative, deg)`` accuracy thresholds counted for each point.
    """

    def __init__(self, methods, noise, *, noise_in_px=True, focal_errors=(0.0,),
                 principal_point_errors=(0.0,), within=((0.005, 0.5), (0.01, 1.0)),
                 distortion_errors=(0.0,)):
        self.methods = tuple(methods)
        self.noise = tuple(float(x) for x in noise)
        self.noise_in_px = bool(noise_in_px)
        self.focal_errors = tuple(float(x) for x in focal_errors)
        self.principal_point_errors = tuple(float(x) for x in principal_point_errors)
        self.distortion_errors = tuple(float(x) for x in distortion_errors)
        self.within = tuple((float(r), float(d)) for r, d in within)
        unit = "--noise-px" if noise_in_px else "--noise"
        if not self.methods or not self.noise:
            raise ValueError(f"sweep: give at least one method and one {unit} level")
        for option, values in (("--methods", self.methods), (unit, self.noise),
                               ("--focal-error", self.focal_errors),
                               ("--principal-point-error", self.principal_point_errors),
                               ("--distortion-error", self.distortion_errors)):
            _refuse_repeats(option, values)
        if any(not (math.isfinite(x) and x >= 0.0) for x in self.noise):
            raise ValueError(f"{unit}: noise levels must be >= 0, got {list(self.noise)}")
        if any(not -0.5 < f < 0.5 for f in self.focal_errors):
            raise ValueError(f"--focal-error: values must be in (-0.5, 0.5), got "
                             f"{list(self.focal_errors)}")
        if any(not -1.0 < k < 1.0 for k in self.distortion_errors):
            raise ValueError(f"--distortion-error: values must be in (-1, 1), got "
                             f"{list(self.distortion_errors)}")

    def points(self):
        """``(method, focal_error, principal_point_error, distortion_error, noise)`` in table
        order."""
        return itertools.product(self.methods, self.focal_errors, self.principal_point_errors,
                                 self.distortion_errors, self.noise)


def _refuse_repeats(option: str, values: tuple) -> None:
    """A grid value given twice would run twice into one file: refused, naming it."""
    seen = set()
    for v in values:
        key = v + 0.0 if isinstance(v, float) else v  # 0 and -0.0 are one grid value
        if key in seen:
            shown = number_label(v) if isinstance(v, float) else repr(v)
            raise ValueError(f"{option}: {shown} is given twice; give each grid value once")
        seen.add(key)


def point_label(method: str, noise: float, focal: float, pp: float, in_px: bool,
                lens: float = 0.0) -> str:
    """File stem of one grid point, e.g. ``planned_n0.5px_f0_c0`` (``_k0.1`` appended for a
    distortion error): each number exact (:func:`vsdrake.filenames.number_label`), so
    distinct points never share a file."""
    unit = "px" if in_px else ""
    label = (f"{method}_n{number_label(noise)}{unit}_f{number_label(focal)}"
             f"_c{number_label(pp)}")
    return label + (f"_k{number_label(lens)}" if lens != 0.0 else "")


def _finite(values) -> np.ndarray:
    a = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    return a[np.isfinite(a)]


def _stat(values, q: float) -> float | None:
    a = _finite(values)
    return float(np.percentile(a, q)) if a.size else None


def summarize_point(results: list[dict], within) -> dict:
    """Summary of one grid point's results (see the module docstring)."""
    ran = [r for r in results if r.get("status") != "error" and "final_position_error_m" in r]
    rel = [r.get("final_position_error_rel") for r in ran]
    rot = [r.get("final_rotation_error_deg") for r in ran]
    counts = []
    for rel_tol, deg_tol in within:
        n = sum(
            1 for r in ran
            if (r.get("final_position_error_rel") is not None
                and r["final_position_error_rel"] <= rel_tol
                and r["final_rotation_error_deg"] <= deg_tol)
        )
        counts.append({"relative": rel_tol, "deg": deg_tol, "tasks": n})
    n = len(results)
    converged = sum(r.get("status") == "converged" for r in results)
    return {
        "tasks": n,
        "refused": sum(r.get("status") == "error" for r in results),
        "target_lost": sum(r.get("status") == "target_lost" for r in results),
        "converged": converged,
        "success_rate": converged / n if n else None,
        "within": counts,
        "position_rel_median": _stat(rel, 50),
        "position_rel_p90": _stat(rel, 90),
        "rotation_deg_median": _stat(rot, 50),
        "rotation_deg_p90": _stat(rot, 90),
        "depth_error_median": _stat([r.get("final_depth_estimate_error") for r in ran], 50),
        "sim_time_median_s": _stat([r.get("sim_time_s") for r in ran], 50),
        "converged_tolerances": next(
            (r["converged_tolerances"] for r in ran if "converged_tolerances" in r), None
        ),
    }


def _fmt(x, spec: str, scale: float = 1.0) -> str:
    return "–" if x is None else format(scale * x, spec)


def sweep_table(rows: list[dict], in_px: bool) -> str:
    """The Markdown table of a sweep (one line per grid point)."""
    within = rows[0]["summary"]["within"] if rows else []
    unit = "noise [px]" if in_px else "noise [K units]"
    lens = any(row.get("distortion_error", 0.0) for row in rows)
    head = ["method", unit, "focal err", "pp err"] + ["lens err"] * lens
    head += ["refused", "converged"]
    head += [f"≤ {100 * w['relative']:g}% & {w['deg']:g}°" for w in within]
    head += ["pos. median", "pos. p90", "rot. median", "rot. p90", "depth err. median",
             "sim. time median"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        s, n = row["summary"], row["summary"]["tasks"]
        cells = [row["method"], number_label(row["noise"]), number_label(row["focal_error"]),
                 number_label(row["principal_point_error"])]
        cells += [number_label(row.get("distortion_error", 0.0))] * lens
        cells += [f"{s['refused']}/{n}", f"{s['converged']}/{n}"]
        cells += [f"{w['tasks']}/{n}" for w in s["within"]]
        cells += [_fmt(s["position_rel_median"], ".3f", 100) + "%",
                  _fmt(s["position_rel_p90"], ".3f", 100) + "%",
                  _fmt(s["rotation_deg_median"], ".3f") + "°",
                  _fmt(s["rotation_deg_p90"], ".3f") + "°",
                  _fmt(s["depth_error_median"], ".2f", 100) + "%",
                  _fmt(s["sim_time_median_s"], ".1f") + " s"]
        lines.append("| " + " | ".join(cells) + " |")
    tol = next((r["summary"]["converged_tolerances"] for r in rows
                if r["summary"]["converged_tolerances"]), None)
    notes = ["", "Position errors are relative to the goal's distance to the target; medians "
             "and 90th percentiles over the runs that were not refused."]
    if tol:
        notes.append(f"converged: within max({tol['position_m']:g} m, "
                     f"{100 * tol['relative']:g}% of the distance) and "
                     f"{tol['rotation_deg']:g}°.")
    return "\n".join(lines + notes) + "\n"


def run_sweep(suite: TaskSuite, base: RunConfig, grid: SweepGrid, out: str | os.PathLike, *,
              workers: int = 1, scheduler: str | None = None, resume: bool = False,
              overwrite: bool = False, on_result=None, on_point=None,
              batch: int | None = None, figure_format: str = "png") -> dict:
    """Run every grid point on ``suite`` and write the table, summary and plot into ``out``.

    Parameters
    ----------
    suite : the tasks. base : run settings shared by every point (its method, noise and
        calibration errors are replaced by the grid's).
    grid : the :class:`SweepGrid`. out : output directory.
    workers, scheduler, resume, overwrite, batch : as for
        :func:`~vsdrake.app.executors.run_suite` (each point's tasks in batches of at most
        ``batch``; ``overwrite`` starts every point's stream afresh).
    on_result : ``on_result(n_done, n_total, result)`` per finished task.
    on_point : ``on_point(label, summary)`` after each grid point.
    figure_format : file format of the plot (``"png"``, ``"pdf"`` or ``"svg"``).

    Returns
    -------
    dict with ``rows`` (one per point: the point and its ``summary``) and the written
    ``markdown``, ``json`` and ``plot`` paths.
    """
    from vsdrake.plots.sweep_plots import plot_sweep

    out = Path(out)
    rows = []
    pools = _SharedPool(workers if scheduler is None and workers > 0 else 0)
    kw = {"scheduler": scheduler, "resume": resume, "overwrite": overwrite, "batch": batch,
          "workers": workers, "on_result": on_result, "on_point": on_point}
    try:
        for point in grid.points():  # (measured: running the points at once on the shared
            # pool gains nothing; the workers are busy either way)
            rows.append(_run_point(suite, base, grid, out, point, pools.get(), **kw))
    except BaseException:
        pools.terminate()
        raise
    finally:
        pools.close()
    md, js, plot = out / "sweep.md", out / "sweep.json", out / f"sweep.{figure_format}"
    for path, write in (
            (md, lambda: write_text_atomic(md, sweep_table(rows, grid.noise_in_px))),
            (js, lambda: write_json(js, {"noise_unit": "px" if grid.noise_in_px else "K",
                                         "tasks": len(suite), "rows": rows})),
            (plot, lambda: plot_sweep(rows, plot, noise_in_px=grid.noise_in_px))):
        try:
            write()
        except OSError as err:  # disk full: exit code 1, the runs are kept
            raise write_error(path, err, f"every run is in {out / 'runs'}: rerun with "
                              "--resume to write the summaries") from err
    return {"rows": rows, "markdown": md, "json": js, "plot": plot}


class _SharedPool:
    """One local process pool for every grid point (a new pool per point would pay the
    workers' start-up, about a second each, at every point); replaced if it breaks."""

    def __init__(self, workers: int):
        self.workers, self.pool = workers, None

    def get(self):
        if not self.workers:
            return None
        if self.pool is None or getattr(self.pool, "_broken", False):
            from vsdrake.app.executors import TASKS_PER_WORKER_PROCESS, process_pool

            if self.pool is not None:
                self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = process_pool(self.workers, TASKS_PER_WORKER_PROCESS)
        return self.pool

    def terminate(self):
        if self.pool is not None:
            from vsdrake.app.executors import terminate_workers

            terminate_workers(self.pool)

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


def _run_point(suite, base, grid, out, point, executor, *, scheduler, resume, overwrite,
               on_result, on_point, batch, workers) -> dict:
    """Run one grid point (a ``run`` of the suite on ``executor``, or its own executor if
    None) and return its row."""
    method, focal, pp, lens, noise = point
    config = replace(
        base, method=method, focal_error=focal, principal_point_error=(pp, pp),
        distortion_error=lens,
        noise_std=None if grid.noise_in_px else noise,
        noise_px=noise if grid.noise_in_px else None,
    )
    label = point_label(method, noise, focal, pp, grid.noise_in_px, lens)
    path = out / "runs" / f"{label}.json"
    results = run_suite(suite, config, path, workers=workers, scheduler=scheduler,
                        resume=resume, overwrite=overwrite, on_result=on_result, batch=batch,
                        executor=executor)
    summary = summarize_point(results, grid.within)
    log.info("%s: %d/%d converged", label, summary["converged"], summary["tasks"])
    if on_point is not None:
        on_point(label, summary)
    return {"method": method, "noise": noise, "focal_error": focal, "distortion_error": lens,
            "principal_point_error": pp, "results": str(path), "summary": summary}


# --- the subcommand --------------------------------------------------------------------------


def _numbers(text: str, option: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise ValueError(f"{option}: expected at least one number, got {text!r}")
    return values


def _within(texts) -> list[tuple[float, float]]:
    pairs = []
    for text in texts:
        values = _numbers(text, "--within")
        if len(values) != 2 or min(values) <= 0.0:
            raise ValueError(f"--within: expected RELATIVE,DEG (two positive numbers), got "
                             f"{text!r}")
        pairs.append((values[0], values[1]))
    return pairs


def cmd_sweep(args, cli) -> int:
    """``vsdrake sweep``: run the grid, print the table (``cli``: the ``vsdrake.app.cli``
    module, for its shared option handling; passed in so that imports go one way).

    Every option, grid value, the task file and ``--out`` are checked before a task runs.
    Exit code 0 if no task of any grid point ended with status error, 1 if some did, 2 for
    bad input, 130 when interrupted (see :data:`vsdrake.app.options.EXIT_CODES_HELP`).
    """
    import sys

    from vsdrake.setup.config import METHODS

    if (args.noise is None) == (args.noise_px is None):
        raise ValueError("give the noise grid as --noise-px P1,P2,... (pixels) or --noise "
                         "S1,S2,... (K's image units), one of them")
    if args.resume and args.overwrite:
        raise ValueError("--resume and --overwrite exclude each other (keep or drop the "
                         "results in the streams?)")
    in_px = args.noise_px is not None
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"--methods: {m!r} is not one of {', '.join(METHODS)}")
    grid = SweepGrid(
        methods,
        _numbers(args.noise_px if in_px else args.noise, "--noise-px" if in_px else "--noise"),
        noise_in_px=in_px,
        focal_errors=_numbers(args.focal_error, "--focal-error"),
        principal_point_errors=_numbers(args.principal_point_error, "--principal-point-error"),
        within=_within(args.within),
        distortion_errors=_numbers(args.distortion_error, "--distortion-error"),
    )
    suite = cli.load_run_tasks(args)
    ns = argparse.Namespace(**vars(args))
    ns.noise, ns.noise_px, ns.focal_error, ns.principal_point_error = None, None, 0.0, None
    ns.distortion_error = 0.0
    base = cli.config_from_args(ns, methods[0])
    _check_grid_against_images(suite, base, grid)
    check_output_dir(args.out, "--out")
    workers = args.workers
    if workers is None:
        workers = max(1, min(os.cpu_count() or 1, len(suite.tasks)))

    def point(label, s):
        print(f"{label}: {s['converged']}/{s['tasks']} converged, {s['refused']} refused",
              flush=True)

    try:
        out = run_sweep(suite, base, grid, args.out, workers=workers, scheduler=args.scheduler,
                        resume=args.resume, overwrite=args.overwrite,
                        on_point=None if args.quiet else point, batch=args.batch,
                        figure_format=args.figure_format)
    except (ImportError, OSError) as err:  # no dask, a busy stream, no scheduler: nothing ran
        print(f"vsdrake sweep: error: {err}", file=sys.stderr)  # (a write that fails after
        return EXIT_BAD_INPUT  # work is an OutputWriteError: exit code 1, by vsdrake.app.cli)
    except KeyboardInterrupt:
        print("vsdrake sweep: interrupted; rerun with --resume to run the rest",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    print(out["markdown"].read_text(encoding="utf-8"))
    for kind in ("markdown", "json", "plot"):
        print(f"  {kind}: {out[kind]}")
    refused = sum(row["summary"]["refused"] for row in out["rows"])
    if refused:
        print(f"vsdrake sweep: {refused} task run(s) ended with status error (see their "
              "messages in OUT/runs/*.json)", file=sys.stderr)
    return EXIT_TASK_FAILED if refused else EXIT_OK


def _check_grid_against_images(suite, base: RunConfig, grid: SweepGrid) -> None:
    """Every grid value against every camera, as ``vsdrake run`` checks its one value."""
    from vsdrake.app.cli_noise import check_image_errors, check_noise_px

    for noise in grid.noise:
        check_noise_px(suite, replace(base, noise_px=noise if grid.noise_in_px else None,
                                      noise_std=None if grid.noise_in_px else noise))
    for pp in grid.principal_point_errors:
        check_image_errors(suite, replace(base, principal_point_error=(pp, pp)))
    for lens in grid.distortion_errors:
        check_image_errors(suite, replace(base, distortion_error=lens))


def add_parser(sub, cli) -> None:
    """Register ``vsdrake sweep`` on the ``vsdrake`` subparsers ``sub`` (``cli``: the
    ``vsdrake.app.cli`` module, whose shared options it adds)."""
    from vsdrake.sim.run_options import RunOptions

    d = RunOptions()
    p = sub.add_parser(
        "sweep", help="one task file over a grid of noise levels (and calibration errors), "
        "planned against classical: table and plots",
        description=__doc__.split("\n\n")[0] + " Each grid point is a `vsdrake run` (results "
        "streamed to OUT/runs/*.jsonl, --resume runs only what is missing); OUT/sweep.md, "
        "sweep.json and sweep.png summarise them.")
    p.add_argument("--tasks", required=True, help="task file (JSON or YAML)")
    cli.add_camera_info_argument(p)
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--methods", default="planned,classical",
                   help="comma-separated methods (default %(default)s)")
    p.add_argument("--noise-px", default=None,
                   help="noise levels [px], comma-separated (needs the camera's pixel_size)")
    p.add_argument("--noise", default=None,
                   help="noise levels in K's image units, comma-separated")
    p.add_argument("--focal-error", default="0",
                   help="relative focal-length errors, comma-separated (default 0)")
    p.add_argument("--principal-point-error", default="0",
                   help="principal-point offsets in K's image units (u and v), comma-separated "
                        "(default 0)")
    p.add_argument("--distortion-error", default="0",
                   help="relative errors of the lens's k1 and k2 the estimation side believes "
                        "(a camera with distortion), comma-separated (default 0)")
    p.add_argument("--within", nargs="+", default=["0.005,0.5", "0.01,1"],
                   metavar="REL,DEG",
                   help="count the tasks ending within REL of the distance and DEG degrees "
                        "(default: 0.005,0.5 0.01,1)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per core; 0: in this process)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address")
    cli.add_batch_argument(p)
    cli.add_figure_format_argument(p)
    p.add_argument("--resume", action="store_true",
                   help="keep the results already streamed; run only the missing tasks")
    p.add_argument("--overwrite", action="store_true",
                   help="start every grid point's stream afresh even if it holds results of "
                        "an earlier sweep (without --resume or --overwrite such a stream is "
                        "refused)")
    p.add_argument("-q", "--quiet", action="store_true", help="no line per grid point")
    p.add_argument("--settle-time", type=float, default=d.settle_time_s,
                   help="simulated time after the plan [s]")
    p.add_argument("--max-time", type=float, default=None, help="hard limit of simulated time")
    p.add_argument("--image-tolerance", type=float, default=d.image_tolerance,
                   help="noise-free stop tolerance (rad)")
    p.add_argument("--on-leave-image", choices=("stop", "continue"), default="stop",
                   help="stop (target lost) or continue when a point leaves the image")
    cli.add_controller_arguments(p, calibration=False)
    cli.add_settle_arguments(p)
    p.set_defaults(func=lambda args: cmd_sweep(args, cli))

