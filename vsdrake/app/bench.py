"""``vsdrake bench``: the cost per control step of the Drake closed loop against a plain
numpy loop of the same method, and the planner's cost per plan, measured in one run; with
the batched figures of :mod:`vsdrake.app.bench_batch` (per task-step at M = 1, 10, 100,
1000 tasks per loop, and a random suite end to end, with the waste ratio of its batches:
task-frames stepped per task-frame needed, 1.0 being none).

Timings on shared machines are noisy: every figure is the median of several repetitions,
and the ratios compare numbers measured in the same run, interleaved.
"""

from __future__ import annotations

import functools
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from vsdrake.app.bench_batch import (
    BATCH_SIZES,
    batched_drake_loop_cost,
    batched_loop_figures,
    batched_numpy_loop_cost,
    format_batched,
    suite_wall_time,
)
from vsdrake.app.paths import write_output_json
from vsdrake.control.servo import ControllerConfig
from vsdrake.sim.run_options import RunOptions
from vsdrake.sim.simulate import simulate
from vsdrake.tasks.builtin import builtin_suite
from vsdrake.tasks.scenario import scenario_from_task

__all__ = ["run_bench", "machine_description"]


def machine_description() -> dict:
    """What the numbers were measured on."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        drake_version = version("drake")
    except PackageNotFoundError:
        drake_version = "unknown"
    info = {"python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "numpy": np.__version__, "drake": drake_version}
    try:
        model = [ln for ln in Path("/proc/cpuinfo").read_text().splitlines()
                 if ln.startswith("model name")]
        info["cpu_model"] = model[0].split(":", 1)[1].strip() if model else ""
    except OSError:
        pass
    try:
        info["load_average"] = os.getloadavg()
    except OSError:
        pass
    return info


def _planner_cost(scenario, samples: int, repeats: int) -> list[float]:
    from vsdrake.optim import plan_from_images_optimized  # analytic unless it is needed

    meas = scenario.measurements
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan, _ = plan_from_images_optimized(meas.K, meas.p_initial, meas.p_desired,
                                             meas.p_auxiliary, image_bounds=meas.image_bounds)
        plan.sample(np.linspace(0.0, plan.duration_s, samples))
        out.append(time.perf_counter() - t0)
    return out


#: The suite of the optimised-planner figure: the target near the border of both views.
BORDER_SUITE = {"n": 100, "seed": 5, "cone_deg": 70.0, "tilt_min_deg": 10.0, "tilt_deg": 22.0}


def _optimized_planner_cost(repeats: int) -> dict:
    """Plan time [ms] (analytic candidates, then the Drake optimiser) of the tasks of a
    near-border suite (:data:`BORDER_SUITE`, the paper's 10 mm sensor) on which no analytic
    candidate keeps the safety margin: median over tasks of each task's median."""
    from vsdrake.optim import plan_from_images_optimized
    from vsdrake.planning.from_images import plan_from_images
    from vsdrake.planning.plan import DEFAULT_SAFETY_MARGIN
    from vsdrake.tasks.suites import PAPER_CAMERA, random_suite

    suite = random_suite(camera=PAPER_CAMERA, **BORDER_SUITE)
    per_task, cpu, margins = [], [], []
    for task in suite.tasks:
        m = scenario_from_task(suite, task).measurements
        args = (m.K, m.p_initial, m.p_desired, m.p_auxiliary)
        plan, _ = plan_from_images(*args, image_bounds=m.image_bounds, policy="analytic")
        half = 0.5 * float(np.min(np.diff(m.image_bounds, axis=1)))
        best = max(c.image_margin for c in plan.candidates if c.feasible)
        if best >= DEFAULT_SAFETY_MARGIN * half:
            continue
        times, cpu_times = [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            plan, _ = plan_from_images_optimized(*args, image_bounds=m.image_bounds)
            times.append(time.perf_counter() - t0)
            cpu_times.append(time.process_time() - c0)
        per_task.append(statistics.median(times))
        cpu.append(statistics.median(cpu_times))
        margins.append(plan.candidates[-1].image_margin / half)
    return {"median": 1e3 * statistics.median(per_task) if per_task else None,
            "max": 1e3 * max(per_task) if per_task else None, "tasks": len(per_task),
            "cpu_median": 1e3 * statistics.median(cpu) if cpu else None,
            "suite": dict(BORDER_SUITE, camera="paper"), "target_ms": 200.0,
            "margins_over_half_size": margins}


def _loop_costs(build, t_end, repeats, factory):
    """Seconds per step of the loop ``build(camera_plant_factory=factory)`` and of its numpy
    baseline, ``repeats`` times each (interleaved)."""
    from vsdrake.sim.baseline import numpy_loop_for

    drake, numpy_ = [], []
    for _ in range(repeats):  # interleaved so both see the same machine load
        loop = build(camera_plant_factory=factory)
        options = RunOptions(max_time_s=t_end, image_tolerance=1e-300)  # no early stop
        record = simulate(loop, options)
        drake.append(record.info.wall_time_s / len(record.t))
        base = numpy_loop_for(loop, options)
        numpy_.append(base.wall_time_s / base.task_steps)
    return drake, numpy_


def _render_cost(frames: int) -> dict:
    """Render + detection time per 800x800 frame (f = 800 px, 0.2 m target at ~1 m, the
    camera moving and rolling between frames so that every frame is rendered anew)."""
    import numpy as np
    from pydrake.math import RigidTransform

    from vsdrake.diagrams.rendered_camera import RenderedCameraSpec, make_rendered_camera
    from vsdrake.geometry.se3 import pose, rotation_z
    from vsdrake.tasks.suites import square_target

    K = np.array([[800.0, 0.0, 400.0], [0.0, 800.0, 400.0], [0.0, 0.0, 1.0]])
    spec = RenderedCameraSpec(K, np.array([[0.0, 800.0], [0.0, 800.0]]), 1.0,
                              square_target(0.2), np.eye(4))
    camera = make_rendered_camera(spec)
    context = camera.CreateDefaultContext()
    detector = camera.GetSubsystemByName("detector")
    for k in range(frames + 1):  # the first frame (renderer warm-up) is not counted
        s = k / max(frames, 1)
        X_WC = pose(rotation_z(np.pi * s), np.array([0.05 * s, 0.0, -1.0 + 0.3 * s]))
        camera.GetInputPort("X_WC").FixValue(context, RigidTransform(X_WC))
        camera.GetOutputPort("features").Eval(context)
    times = np.asarray(detector.frame_times_s[1:])
    return {"frames": int(len(times)), "resolution": [800, 800],
            "render_ms_median": float(1e3 * np.median(times[:, 0])),
            "detect_ms_median": float(1e3 * np.median(times[:, 1])),
            "render_detect_ms_median": float(1e3 * np.median(times.sum(axis=1)))}


def _render_tag_cost(frames: int) -> dict:
    """Render + detection time per 1280x960 frame of the AprilTag camera (f = 900 px, a 12 cm
    tag36h11 from 0.9 m to 0.35 m, rolling by 180 degrees and tilting 20 degrees over the
    frames, so that every frame is rendered anew; the detector searches the region around
    the previous corners, as in the loop). Wall times per frame, and the process's CPU time
    per frame (the renderer's threads included: less sensitive to other processes' load)."""
    import time

    import numpy as np
    from pydrake.math import RigidTransform

    from vsdrake.diagrams.rendered_camera import RenderedCameraSpec, make_rendered_camera
    from vsdrake.geometry.se3 import pose, rotation_x, rotation_z
    from vsdrake.tasks.target import AprilTagTarget

    tag = AprilTagTarget("tag36h11", 7, 0.12)
    K = np.array([[900.0, 0.0, 640.0], [0.0, 900.0, 480.0], [0.0, 0.0, 1.0]])
    spec = RenderedCameraSpec(K, np.array([[0.0, 1280.0], [0.0, 960.0]]), 1.0,
                              tag.points_O(), np.eye(4), tag=tag)
    camera = make_rendered_camera(spec)
    context = camera.CreateDefaultContext()
    detector = camera.GetSubsystemByName("detector")
    visible, cpu0 = 0, 0.0
    for k in range(frames + 1):  # the first frame (renderer warm-up) is not counted
        if k == 1:
            cpu0 = time.process_time()
        s = k / max(frames, 1)
        R = rotation_z(np.pi * s) @ rotation_x(np.radians(20.0) * s)
        X_WC = pose(R, -R @ np.array([0.0, 0.0, 0.9 - 0.55 * s]))
        camera.GetInputPort("X_WC").FixValue(context, RigidTransform(X_WC))
        visible += int(camera.GetOutputPort("visible").Eval(context).all() and k > 0)
    cpu = time.process_time() - cpu0
    times = np.asarray(detector.frame_times_s[1:])
    return {"frames": int(len(times)), "resolution": [1280, 960], "visible_frames": visible,
            "roi_misses": int(detector.roi_misses),
            "render_ms_median": float(1e3 * np.median(times[:, 0])),
            "detect_ms_median": float(1e3 * np.median(times[:, 1])),
            "render_detect_ms_median": float(1e3 * np.median(times.sum(axis=1))),
            "cpu_ms_per_frame": float(1e3 * cpu / max(len(times), 1))}


def run_bench(out: str | Path | None = None, *, repeats: int = 7, t_end: float = 8.0,
              samples: int = 1000, task: str = "paper_sim1", throughput_tasks: int | None = None,
              workers: int = 2, render_frames: int = 60, batch_sizes=BATCH_SIZES,
              suite_tasks: int = 1000) -> dict:
    """Measure and return (and write to ``out`` as JSON) the benchmark figures.

    Parameters
    ----------
    out : JSON file to write (None: not written).
    repeats : repetitions per figure (medians are reported).
    t_end : simulated seconds per closed-loop run (the early stop is disabled).
    samples : plan samples for the planner figure.
    task : built-in paper task to use.
    throughput_tasks : the old name of ``suite_tasks`` (if given, it wins).
    workers : worker processes of the suite figure.
    batch_sizes : tasks per loop of the batched figures (``batched_loops``; empty: skip).
    suite_tasks : if > 0, the wall time of ``vsdrake run`` (planned, default batches) of a
        random suite of this many tasks with ``workers`` processes (``suite_end_to_end``),
        with the waste ratio of the same run's batches (``suite_end_to_end.waste_ratio``:
        :func:`~vsdrake.app.bench_batch.waste_figures`).
    render_frames : if > 0, the rendered cameras' render + detection time per frame (discs,
        800x800: ``render_camera``; AprilTag, 1280x960: ``render_tag_camera``)
        over this many frames (``render_camera``; target <= 40 ms median).
    """
    from vsdrake.diagrams.camera_plants import (
        make_free_flying_camera,
        make_symbolic_free_flying_camera,
    )
    from vsdrake.diagrams.servo_loops import build_classical_ibvs, build_planned_ibvs
    from vsdrake.setup.planning import decompose_scenario, plan_scenario

    suite = builtin_suite("paper")
    scenario = scenario_from_task(suite, suite.task(task))
    config = ControllerConfig()
    result = {"machine": machine_description(), "task": task, "repeats": repeats,
              "simulated_time_s": t_end, "control_rate_hz": 1.0 / config.period_s}
    planner = _planner_cost(scenario, samples, 5 * repeats)
    result["planner_ms_per_plan"] = {"median": 1e3 * statistics.median(planner),
                                     "samples": samples}
    result["optimized_planner_ms_per_plan"] = _optimized_planner_cost(min(repeats, 3))
    builds = (("planned", functools.partial(build_planned_ibvs, scenario,
                                             *plan_scenario(scenario, config), config)),
              ("classical", functools.partial(build_classical_ibvs, scenario,
                                              decompose_scenario(scenario), config)))
    for label, build in builds:
        for plant, factory in (("python_kinematics", make_free_flying_camera),
                               ("cxx_kinematics", make_symbolic_free_flying_camera)):
            drake, base = _loop_costs(build, t_end, repeats, factory)
            ratios = [d / b for d, b in zip(drake, base, strict=True)]
            result[f"{label}_{plant}"] = {
                "drake_us_per_step": 1e6 * statistics.median(drake),
                "numpy_us_per_step": 1e6 * statistics.median(base),
                "ratio_drake_over_numpy": statistics.median(ratios),
            }
    if render_frames > 0:
        try:
            result["render_camera"] = _render_cost(render_frames)
            result["render_tag_camera"] = _render_tag_cost(render_frames)
        except RuntimeError as err:  # this machine cannot render
            result["render_camera"] = {"unavailable": str(err)}
    if batch_sizes:  # M copies of the same task, the same simulated time
        result["batched_loops"] = batched_loop_figures(
            batch_sizes, repeats=repeats, t_end=t_end,
            drake_cost=functools.partial(batched_drake_loop_cost, task=task),
            numpy_cost=functools.partial(batched_numpy_loop_cost, task=task))
    n_suite = suite_tasks if throughput_tasks is None else throughput_tasks
    if n_suite > 0:
        result["suite_end_to_end"] = suite_wall_time(n_suite, workers, "planned")
    if out is not None:
        write_output_json(out, result)
    return result


def format_bench(result: dict) -> str:
    """A few human-readable lines of :func:`run_bench`'s result."""
    lines = [f"planner: {result['planner_ms_per_plan']['median']:.3f} ms per plan "
             f"({result['planner_ms_per_plan']['samples']} samples; target <= 2 ms)"]
    opt = result.get("optimized_planner_ms_per_plan")
    if opt and opt["tasks"]:
        lines.append(f"optimised planner: {opt['median']:.0f} ms per plan (median of "
                     f"{opt['tasks']} near-border tasks needing it, max {opt['max']:.0f} ms, "
                     f"CPU {opt['cpu_median']:.0f} ms; target <= 200 ms)")
    for key, r in result.items():
        if isinstance(r, dict) and "drake_us_per_step" in r:
            lines.append(f"{key:28s} drake {r['drake_us_per_step']:7.1f} us/step   numpy "
                         f"{r['numpy_us_per_step']:7.1f} us/step   ratio "
                         f"{r['ratio_drake_over_numpy']:.2f} (target <= 1.0)")
    r = result.get("render_camera")
    if r and "render_detect_ms_median" in r:
        lines.append(f"rendered camera 800x800: render + detect {r['render_detect_ms_median']:.1f} "
                     f"ms/frame median (render {r['render_ms_median']:.1f}, detect "
                     f"{r['detect_ms_median']:.1f}; {r['frames']} frames; target <= 40 ms)")
    elif r:
        lines.append(f"rendered camera: {r['unavailable']}")
    r = result.get("render_tag_camera")
    if r:
        lines.append(f"AprilTag camera 1280x960: render + detect "
                     f"{r['render_detect_ms_median']:.1f} ms/frame median (render "
                     f"{r['render_ms_median']:.1f}, detect {r['detect_ms_median']:.1f}; CPU "
                     f"{r['cpu_ms_per_frame']:.1f} ms/frame; {r['visible_frames']}/{r['frames']}"
                     " frames with the tag; target <= 40 ms)")
    lines += format_batched(result.get("batched_loops"), result.get("suite_end_to_end"))
    return "\n".join(lines)
