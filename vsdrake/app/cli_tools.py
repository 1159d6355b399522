"""``vsdrake report`` and ``vsdrake bench``: parsers and commands (registered in
:data:`vsdrake.app.cli.SUBCOMMANDS`)."""

from __future__ import annotations

from vsdrake.app.options import EXIT_OK
from vsdrake.app.paths import check_output_dir, check_output_file

__all__ = ["add_report_parser", "add_bench_parser", "cmd_report", "cmd_bench"]


def cmd_report(args) -> int:
    from vsdrake.app.report import write_report

    def edges(text: str, what: str) -> list[float]:
        try:
            return [float(x) for x in text.split(",")]
        except ValueError:
            raise ValueError(f"{what}: expected comma-separated numbers, got {text!r}") from None

    check_output_dir(args.out, "--out")
    paths = write_report(args.results, args.out, task_files=args.tasks or (),
                         rotation_bins=edges(args.rotation_bins, "--rotation-bins"),
                         distance_bins=edges(args.distance_bins, "--distance-bins"))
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

    check_output_file(args.out, "--out")
    result = run_bench(args.out, repeats=args.repeats, t_end=args.sim_time,
                       samples=args.samples, throughput_tasks=args.throughput_tasks,
                       workers=args.workers, render_frames=args.render_frames)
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
    b.add_argument("--throughput-tasks", type=int, default=0,
                   help="also time `run` on a random suite of this many tasks (0: skip)")
    b.add_argument("--workers", type=int, default=2, help="workers for the throughput figure")
    b.add_argument("--render-frames", type=int, default=60,
                   help="frames for the rendered camera's render + detect figure (0: skip)")
    b.set_defaults(func=cmd_bench)
