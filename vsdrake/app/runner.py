"""Run one task end to end (scenario -> diagram -> simulation -> metrics), never raising.

:func:`run_task` is what ``vsdrake run`` executes for each task; it is a plain picklable
function of picklable arguments, so any ``concurrent.futures.Executor`` can run it.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from vsdrake.filenames import check_name
from vsdrake.math.servo import ControllerConfig
from vsdrake.sim.simulate import RunOptions
from vsdrake.tasks import Task, TaskSuite

__all__ = ["RunConfig", "run_task", "plan_task", "replay_path", "task_noise_std", "believed_K",
           "controller_for", "METHODS", "PLANTS", "CAMERAS"]

log = logging.getLogger(__name__)
METHODS = ("planned", "classical")
PLANTS = ("free", "arm")
CAMERAS = ("pinhole", "rendered")


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines a run besides the task.

    Attributes
    ----------
    method : ``"planned"`` or ``"classical"``.
    controller : controller settings (rate, gains, bounds, depth mode, ``d^_i`` guess).
    options : simulation options (settling time, field-of-view policy, integrator).
    plant : ``"free"`` (free-flying camera) or ``"arm"`` (camera on a 6-joint arm).
    noise_std : image noise std in K's image units (None: from ``noise_px``, else the
        camera's ``noise_px``, else 0; see :func:`task_noise_std`); seed : its seed.
    noise_px : image noise std in pixels (needs the camera's ``pixel_size``; None: unused).
    focal_error : relative error of the believed focal lengths (calibration error).
    principal_point_error : ``(du, dv)`` offset of the believed principal point, in K's image
        units (calibration error).
    desired_image : ``"exact"`` (the true camera's noise-free image at the goal) or
        ``"measured"`` (a noisy still image); still_frames : the still images (taken at rest
        before the motion) are the mean of this many frames (default 25: 1 s at 25 Hz; see
        :func:`~vsdrake.tasks.scenario.scenario_from_task`).
    duration_s : fixes the plan duration (None: from the velocity bounds).
    policy : plan candidate choice (:data:`vsdrake.math.planning.POLICIES`).
    safety_margin : image margin (fraction of the half-size) below which the optimised path
        is planned (None: the planner's default).
    save_logs : directory for the ``.npz`` records (None: not saved).
    plots : directory for figures (None: none).
    meshcat : HTML file for a 3D replay of each run (Drake ``Meshcat``, see
        :mod:`diagrams.replay`; None: no replay), one file per task: the task name is
        inserted before the suffix, or replaces ``{name}`` (:func:`replay_path`).
    camera : ``"pinhole"`` (exact projection) or ``"rendered"`` (Drake ``RgbdSensor`` and the
        disc detector, :mod:`diagrams.rendered_camera`; needs ``camera.pixel_size``).
    save_frames : directory for every ``frame_every``-th annotated camera frame (rendered
        camera only; None: none). frame_every : that k.
    """

    method: str = "planned"
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    options: RunOptions = field(default_factory=RunOptions)
    plant: str = "free"
    noise_std: float | None = None
    seed: int = 0
    focal_error: float = 0.0
    noise_px: float | None = None
    principal_point_error: tuple[float, float] = (0.0, 0.0)
    desired_image: str = "exact"
    still_frames: int = 25
    duration_s: float | None = None
    policy: str = "margin"
    safety_margin: float | None = None
    save_logs: str | None = None
    plots: str | None = None
    meshcat: str | None = None
    camera: str = "pinhole"
    save_frames: str | None = None
    frame_every: int = 10

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {PLANTS}, got {self.plant!r}")
        for key in ("noise_std", "noise_px"):
            value = getattr(self, key)
            if value is not None and (not np.isfinite(value) or value < 0.0):
                raise ValueError(f"{key} must be >= 0, got {value}")
        if self.noise_std is not None and self.noise_px is not None:
            raise ValueError("give the image noise either in K's units or in pixels, not both")
        pp = tuple(float(x) for x in self.principal_point_error)
        if len(pp) != 2 or not np.all(np.isfinite(pp)):
            raise ValueError(f"principal_point_error must be two numbers, got {pp}")
        object.__setattr__(self, "principal_point_error", pp)
        if self.desired_image not in ("exact", "measured"):
            raise ValueError(f"desired_image must be 'exact' or 'measured', got "
                             f"{self.desired_image!r}")
        if not (isinstance(self.still_frames, int) and self.still_frames >= 1):
            raise ValueError(f"still_frames must be an integer >= 1, got {self.still_frames!r}")
        if not -0.5 < self.focal_error < 0.5:
            raise ValueError(f"focal_error must be in (-0.5, 0.5), got {self.focal_error}")
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {self.camera!r}")
        if self.save_frames and self.camera != "rendered":
            raise ValueError("--save-frames needs --camera rendered")
        if int(self.frame_every) < 1:
            raise ValueError(f"--frame-every must be >= 1, got {self.frame_every}")


def _believed_K(K: np.ndarray, focal_error: float, pp_error=(0.0, 0.0)) -> np.ndarray | None:
    if focal_error == 0.0 and not any(pp_error):
        return None
    K = np.array(K, dtype=float)
    K[0, 0] *= 1.0 + focal_error
    K[1, 1] *= 1.0 + focal_error
    K[0, 2] += pp_error[0]
    K[1, 2] += pp_error[1]
    return K


def believed_K(suite: TaskSuite, task: Task, config: RunConfig) -> np.ndarray | None:
    """The intrinsics the planner and controller believe for ``task`` (None: the true ones):
    the camera's K with ``config.focal_error`` and ``config.principal_point_error``."""
    return _believed_K(suite.camera_for(task).K, config.focal_error,
                       config.principal_point_error)


def task_noise_std(suite: TaskSuite, task: Task, config: RunConfig) -> float:
    """The image noise std of ``task`` in K's image units.

    ``config.noise_std`` if given (not None; 0 means exact images); else
    ``config.noise_px`` times the camera's ``pixel_size`` (``ValueError`` naming the task if
    the camera has none); else the camera's own ``noise_px`` (``camera.noise_std``, 0 if none).
    """
    camera = suite.camera_for(task)
    if config.noise_std is not None:
        return float(config.noise_std)
    if config.noise_px is not None:
        if camera.pixel_size is None:
            raise ValueError(
                f"task {task.name!r}: --noise-px needs the camera's pixel_size (the size of "
                "one pixel in K's image units) in the task file; give --noise in K's units "
                "instead"
            )
        return float(config.noise_px) * camera.pixel_size
    return float(camera.noise_std)


#: Image noise the planner and controller assume for the rendered camera's detected features
#: when no noise level is given [px] (measured detection errors: 0.03-0.1 px RMS per point).
RENDERED_NOISE_PX = 0.1


def controller_for(suite: TaskSuite, task: Task, config: RunConfig) -> ControllerConfig:
    """The controller settings of ``task``: ``config.controller`` with the task's noise level
    (what the controller assumes; 0 for exact images). With the rendered camera the images are
    never exact: a level given (``--noise``, ``--noise-px``, the camera's ``noise_px``) is the
    detection noise assumed, else :data:`RENDERED_NOISE_PX` pixels."""
    noise = task_noise_std(suite, task, config)
    pixel_size = suite.camera_for(task).pixel_size
    if config.camera == "rendered" and noise == 0.0 and pixel_size is not None:
        noise = RENDERED_NOISE_PX * pixel_size
    return replace(config.controller, noise_std=noise)


def replay_path(template: str | Path, task_name: str) -> Path:
    """The replay file of one task: ``{name}`` in ``template`` replaced by the task name, or
    (no ``{name}``) ``_<task_name>`` inserted before the suffix (``run.html`` ->
    ``run_arm_roll_180.html``). Always per task: the batch runner hands :func:`run_task` a
    one-task copy of the suite, so the suite size is unknown here."""
    from vsdrake.app.paths import OutputPathError, task_output_path

    text = str(template)
    try:
        name = check_name(task_name, "task name")  # a safe name adds no directory level
    except ValueError as err:
        raise OutputPathError(f"--meshcat {template}: {err}") from err
    if "{name}" in text:
        head, tail = Path(text).parent, Path(text).name
        if "{name}" in str(head):
            raise ValueError(f"--meshcat {template}: put {{name}} in the file name only")
        return task_output_path(head, tail.replace("{name}", name))
    template = Path(text)
    return task_output_path(
        template.parent, f"{template.stem}_{name}{template.suffix or '.html'}"
    )


def _planned_path_O(
    suite: TaskSuite, task: Task, config: RunConfig, samples: int = 12
) -> list[np.ndarray] | None:
    """Camera poses ``X_OC`` along the task's planned path at the true scale (None if the
    planning fails; the loop builder then reports why). Used only to place the target in the
    arm's world when the task has no ``X_WO`` (a set-up decision, so ground truth is fine)."""
    from diagrams.servo_loops import plan_scenario
    from vsdrake.math.se3 import pose
    from vsdrake.sim.metrics import plane_distance
    from vsdrake.tasks.scenario import scenario_from_task

    try:
        plan, _ = plan_scenario(scenario_from_task(suite, task),
                                controller_for(suite, task, config),
                                duration_s=config.duration_s, policy=config.policy,
                                safety_margin=config.safety_margin)
    except ValueError:
        return None
    ref = plan.sample(np.linspace(0.0, plan.duration_s, samples + 2)[1:-1])
    d_i = plane_distance(task.X_OC_initial, suite.points_O)
    return [
        task.X_OC_initial @ pose(R, d_i * p) for R, p in zip(ref.R_d, ref.p_d_scaled, strict=True)
    ]


def plant_setup(suite: TaskSuite, task: Task, config: RunConfig, meshcat=None):
    """``(camera_plant_factory, X_WO)`` of the task's plant: ``(None, None)`` for the free
    camera; for the arm, its factory (drawn in ``meshcat`` if given) and the target pose."""
    if config.plant != "arm":
        return None, None
    from diagrams.arm_plant import arm_task_setup

    path = None
    if task.X_WO is None and config.method == "planned":
        path = _planned_path_O(suite, task, config)
    return arm_task_setup(task, meshcat=meshcat, path_O=path)


def _build(suite: TaskSuite, task: Task, config: RunConfig, factory, X_WO, wrap=None):
    """The closed loop of one task on the plant ``factory`` (None: the free-flying camera);
    ``wrap`` (e.g. a replay's ``wrap``) is applied to the plant factory last."""
    from diagrams.servo_loops import build_classical_ibvs, build_planned_ibvs
    from vsdrake.tasks.scenario import scenario_from_task

    controller = controller_for(suite, task, config)
    sc = scenario_from_task(
        suite,
        task,
        X_WO=X_WO,
        K_believed=believed_K(suite, task, config),
        noise_std=controller.noise_std,
        seed=config.seed,
        desired_image=config.desired_image,
        still_frames=config.still_frames,
    )
    kw = {}
    if config.camera == "rendered":
        sc, factory, kw = _rendered_setup(suite, task, config, sc, factory)
    if wrap is not None:
        factory = wrap(factory)
    if factory is not None:
        kw["camera_plant_factory"] = factory
    if config.method == "planned":
        return build_planned_ibvs(
            sc, controller, duration_s=config.duration_s, policy=config.policy,
            safety_margin=config.safety_margin, **kw
        )
    return build_classical_ibvs(sc, controller, **kw)


def build_loop(suite: TaskSuite, task: Task, config: RunConfig, replay=None):
    """Scenario and closed loop of one task (raises on bad input).

    ``replay`` (a :class:`diagrams.replay.ServoReplay`, optional) gets the camera frustum
    animated along the real path and, with the arm, the arm drawn by ``MeshcatVisualizer``.
    """
    factory, X_WO = plant_setup(suite, task, config, None if replay is None else replay.meshcat)
    return _build(suite, task, config, factory, X_WO, None if replay is None else replay.wrap)


def check_rendered_camera(suite: TaskSuite) -> None:
    """Before a run with ``--camera rendered``: every task's camera has a ``pixel_size`` and a
    whole number of pixels (ValueError naming the task), and this machine can render
    (:class:`diagrams.rendered_camera.RenderUnavailableError`, checked once)."""
    from diagrams.rendered_camera import check_rendering
    from vsdrake.math.detection import pixel_camera

    for task in suite.tasks:
        camera = suite.camera_for(task)
        if camera.pixel_size is None:
            raise ValueError(
                f"task {task.name!r}: camera.pixel_size is needed by --camera rendered (K's "
                "image units per pixel: 1 when K is in pixels, 1e-5 for 10 um pixels)")
        try:
            pixel_camera(camera.K, camera.image_bounds, camera.pixel_size)
        except ValueError as err:
            raise ValueError(f"task {task.name!r}: {err}") from None
    check_rendering()


def frames_directory(config: RunConfig, task_name: str) -> str | None:
    """Where a task's annotated frames go: ``--save-frames DIR`` (or, with ``--plots`` and the
    rendered camera, ``PLOTS/frames``), in a per-task sub-directory."""
    root = config.save_frames
    if root is None and config.plots and config.camera == "rendered":
        root = str(Path(config.plots) / "frames")
    return None if root is None else str(Path(root) / f"{task_name}_{config.method}")


def _rendered_setup(suite, task, config, sc, factory):
    """Teach by showing with the rendered camera: the three planning images rendered and
    detected; the camera factory (on the arm: the sensor in the arm's SceneGraph)."""
    import functools

    from diagrams.rendered_camera import (
        RenderedCameraSpec,
        render_measurements,
        rendered_camera_factory,
    )
    from vsdrake.systems.frame_recorder import FrameSaving

    spec = RenderedCameraSpec.from_scenario(sc, suite.camera_for(task).pixel_size)
    sc = render_measurements(sc, spec, task.auxiliary_offset_C)
    on_arm = config.plant == "arm"
    if on_arm:
        factory = functools.partial(factory, render=spec)
    kw = {"camera_factory": rendered_camera_factory(spec, with_scene=not on_arm)}
    frames = frames_directory(config, task.name)
    if frames is not None:
        kw["save_frames"] = FrameSaving(frames, config.frame_every, "frame")
    return sc, factory, kw


def _error_result(task: Task, config: RunConfig, err: BaseException, wall: float) -> dict:
    kind = "Drake failure" if isinstance(err, SystemExit) else type(err).__name__
    return {
        "name": task.name,
        "method": config.method,
        "status": "error",
        "message": f"{kind}: {err}",
        "converged": False,
        "wall_time_s": wall,
    }


def run_task(suite: TaskSuite, task: Task | str, config: RunConfig) -> dict:
    """Simulate one task and return its result entry (``status: error`` on any failure).

    Besides the metrics of :func:`~vsdrake.sim.metrics.compute_metrics`, every entry (errors
    too) has the task's difficulty ``task_rotation_deg`` and ``task_distance_ratio``
    (:func:`~vsdrake.sim.metrics.task_geometry`), computed from the task's true poses. An
    output that cannot be written after a good simulation (log, plots, replay) keeps the
    metrics and adds ``output_errors`` (a list of ``"what: Error: message"``).
    """
    from vsdrake.sim.metrics import task_geometry

    task = suite.task(task) if isinstance(task, str) else task
    result = _run_task(suite, task, config)
    result.update(task_geometry(task.X_OC_initial, task.X_OC_desired, suite.points_O))
    return result


def _simulate(suite: TaskSuite, task: Task, config: RunConfig):
    """``(loop, record, replay)``: the task simulated, with a Meshcat replay if asked."""
    from vsdrake.sim.simulate import simulate, simulate_with_replay

    if not config.meshcat:
        loop = build_loop(suite, task, config)
        return loop, simulate(loop, config.options), None
    from diagrams.replay import ServoReplay

    replay = ServoReplay()
    factory, X_WO = plant_setup(suite, task, config, replay.meshcat)
    built = []

    def build(_wrapped_factory):  # wrapped in _build, after the rendered camera's setup
        built.append(_build(suite, task, config, factory, X_WO, replay.wrap))
        return built[-1]

    record, _ = simulate_with_replay(build, config.options, None, factory, replay=replay,
                                     include_arm=config.plant == "arm")
    return built[-1], record, replay


def _write_outputs(task: Task, config: RunConfig, record, replay, result: dict,
                   frames: tuple = ()) -> None:
    """Save the log, figures (with a contact sheet of the saved camera ``frames``) and replay
    the config asks for; a failure is recorded in ``result["output_errors"]`` and the others
    are still written."""
    from vsdrake.app.paths import task_output_path
    from vsdrake.sim.record import save_record

    def save_replay():
        result["replay_file"] = str(replay.save_html(replay_path(config.meshcat, task.name)))

    def save_log():
        path = task_output_path(config.save_logs, f"{task.name}_{config.method}.npz")
        result["log_file"] = str(save_record(record, path))

    def save_plots():
        from vsdrake.plots.figure_sets import save_run_figures

        task_output_path(config.plots, f"{task.name}_{config.method}.png")  # names them so
        result["plot_files"] = [str(p) for p in save_run_figures(record, config.plots)]
        if frames:
            from vsdrake.plots.frame_sheet import save_contact_sheet

            sheet = save_contact_sheet(
                frames, task_output_path(config.plots, f"{task.name}_{config.method}_frames.png"),
                title=f"{task.name}: rendered camera")
            if sheet is not None:
                result["plot_files"].append(str(sheet))

    errors = []
    for what, wanted, write in (("replay", replay is not None, save_replay),
                                ("log", config.save_logs, save_log),
                                ("plots", config.plots, save_plots)):
        if not wanted:
            continue
        try:
            write()
        except Exception as err:  # noqa: BLE001 - the metrics are kept, the failure recorded
            errors.append(f"{what}: {type(err).__name__}: {err}")
            log.warning("task %s: %s could not be written: %s", task.name, what, err)
    if errors:
        result["output_errors"] = errors


def _run_task(suite: TaskSuite, task: Task, config: RunConfig) -> dict:
    from vsdrake.sim.metrics import compute_metrics

    wall0 = time.perf_counter()
    try:
        loop, record, replay = _simulate(suite, task, config)
        result = compute_metrics(record)
        if config.plant == "arm":
            from vsdrake.sim.arm_metrics import record_joint_metrics

            result.update(record_joint_metrics(record))
        extra = getattr(loop, "extra_metrics", None)
        if callable(extra):
            result.update(extra(record))
    except (Exception, SystemExit) as err:  # noqa: BLE001 - recorded, the other tasks run
        if isinstance(err, SystemExit) and not isinstance(err.code, str):
            raise  # a real exit request, not a failed Drake condition
        log.warning("task %s failed: %s", task.name, err)
        return _error_result(task, config, err, time.perf_counter() - wall0)
    result["wall_time_s"] = time.perf_counter() - wall0
    recorder = loop.systems.get("frame_recorder")
    frames = tuple(recorder.written) if recorder is not None else ()
    if recorder is not None:
        result["frame_files"] = len(frames)
    _write_outputs(task, config, record, replay, result, frames)
    return result


def plan_task(suite: TaskSuite, task: Task, config: RunConfig, samples: int = 200) -> dict:
    """Plan one task from its synthesised images; the ``plans`` entry of ``vsdrake plan``."""
    from diagrams.servo_loops import plan_scenario
    from vsdrake.tasks.scenario import scenario_from_task

    controller = controller_for(suite, task, config)
    sc = scenario_from_task(
        suite,
        task,
        noise_std=controller.noise_std,
        seed=config.seed,
        desired_image=config.desired_image,
        still_frames=config.still_frames,
        K_believed=believed_K(suite, task, config),
    )
    plan, dec = plan_scenario(
        sc, controller, duration_s=config.duration_s, policy=config.policy,
        safety_margin=config.safety_margin,
    )
    ref = plan.sample(np.linspace(0.0, plan.duration_s, samples))
    return {
        "name": task.name,
        "variant": plan.variant,
        "reason": plan.reason,
        "duration_s": plan.duration_s,
        "warnings": list(plan.warnings),
        "homography_case": dec.case,
        "optimizer": plan.optimizer,
        "homography": dec.diagnostics(),
        "t": ref.t.tolist(),
        "features_desired": ref.features_desired.tolist(),
        "features_desired_dot": ref.features_desired_dot.tolist(),
        "R_d": ref.R_d.tolist(),
        "p_d_scaled": ref.p_d_scaled.tolist(),
        "depth_ratio": ref.depth_ratio.tolist(),
        "n_i": dec.solution.n.tolist(),
        "candidates": [
            {
                "family": c.family,
                "feasible": c.feasible,
                "image_margin": c.image_margin,
                "min_depth_ratio": c.min_depth_ratio,
                "min_plane_distance_ratio": c.min_plane_distance_ratio,
                "rejected_because": c.rejected_because,
            }
            for c in plan.candidates
        ],
    }


def with_overrides(config: RunConfig, **kw) -> RunConfig:
    """A copy of ``config`` with fields (or ``controller``/``options`` fields) replaced."""
    ctrl = {k: kw.pop(k) for k in list(kw) if k in ControllerConfig.__dataclass_fields__}
    opts = {k: kw.pop(k) for k in list(kw) if k in RunOptions.__dataclass_fields__}
    return replace(
        config,
        controller=replace(config.controller, **ctrl),
        options=replace(config.options, **opts),
        **kw,
    )
