"""Closed-loop visual servoing diagrams: planned IBVS and classical IBVS.

Both loops are composed of the same systems::

    reference ──features_desired(_dot)──▶ controller ──V_WC_C──▶ camera plant ──X_WC──▶ camera
        ▲                                    ▲  │time_scale                                │
        └────────────────────────────────────┼──┘                                          │
                                             └──────────────── features ───────────────────┘

The reference is the :class:`~vsdrake.systems.planner.ImageTrajectoryPlanner` (planned IBVS)
or constant desired features (classical IBVS). The camera plant comes from a factory (see
:mod:`vsdrake.diagrams.camera_plants`), so it can be swapped without touching anything else. A
:class:`~vsdrake.systems.termination.TaskTermination` decides at each frame which tasks have
ended (``active``), and the controller and the planner freeze those.

One diagram carries M >= 1 tasks (give the builders a list of scenarios): every system then
works on task-major stacks (ports of size M*2N, M*6, ...) and each task keeps its own plan,
time scale, depth observer, noise stream, camera and termination. The batch needs the
free-flying camera and the pinhole camera, and tasks with the same number of points; the
arm and the rendered camera run one task per diagram.

The builders only wire: they take the set-up's results, each task's scenario, its plan and
homography decomposition (:func:`vsdrake.setup.planning.plan_scenario`,
:func:`vsdrake.setup.planning.decompose_scenario`; or
:func:`vsdrake.setup.prepare.prepare_task` for a task of a task file) and plan nothing. Every
signal of :data:`vsdrake.sim.record.SIGNALS` is logged at the camera rate.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, VectorLogSink
from vsdrake.diagrams.camera_plants import CameraPlantFactory, make_free_flying_camera
from vsdrake.diagrams.rendered_camera import pinhole_camera_factory, rendered_camera_metrics

from vsdrake.control.servo import ControllerConfig, ServoModel
from vsdrake.planning.plan import ImagePlan
from vsdrake.sim.record import SIGNALS
from vsdrake.systems.camera import CameraProjection
from vsdrake.systems.controller import AdaptiveIBVSController
from vsdrake.systems.frame_delay import FrameDelay
from vsdrake.systems.planner import ImageTrajectoryPlanner
from vsdrake.systems.termination import TaskTermination
from vsdrake.systems.undistortion import FeatureUndistortion
from vsdrake.tasks.scenario import Scenario
from vsdrake.vision.decomposition import HomographyDecomposition

__all__ = ["ServoLoop", "build_planned_ibvs", "build_classical_ibvs"]


@dataclass
class ServoLoop:
    """A built closed loop of M >= 1 tasks with handles on its parts.

    Attributes
    ----------
    diagram : Diagram
        The Drake diagram.
    method : str
        ``"planned"`` or ``"classical"``.
    scenarios : list of Scenario
        One per task, what the loop was built from.
    config : ControllerConfig
        The controller settings.
    plans : list of ImagePlan or None
        The image plans (None if classical).
    decompositions : list of HomographyDecomposition
        The homography decompositions the controller's model starts from.
    systems : dict
        The subsystems by role (``reference``, ``controller``, ``camera``, ``plant``,
        ``termination``, and ``frame_recorder`` when frames are saved).
    loggers : dict of str to VectorLogSink
        One per logged signal (:data:`vsdrake.sim.record.SIGNALS`, plus the plant's extra
        vector outputs and a detecting camera's exact features; task-major).
    extra_metrics : callable or None
        ``extra_metrics(record) -> dict`` added to the results (the rendered camera's
        detection errors and render + detection time), or None.
    rebuild : callable or None
        ``rebuild(scenarios, plans, decompositions) -> ServoLoop``: the same loop (builder,
        controller settings, plant factory) for other tasks (:meth:`subset`); None for a loop
        with a camera factory or frame saving (one task, never compacted).

    ``scenario``, ``plan`` and ``decomposition`` are the single task's (M = 1 only).
    """

    diagram: Diagram
    method: str
    scenarios: list
    config: ControllerConfig
    plans: list | None
    decompositions: list
    systems: dict = field(default_factory=dict)
    loggers: dict[str, VectorLogSink] = field(default_factory=dict)
    extra_metrics: Callable | None = None
    rebuild: Callable | None = None

    @property
    def num_tasks(self) -> int:
        return len(self.scenarios)

    def subset(self, idx: Sequence[int]) -> ServoLoop | None:
        """A new loop of the tasks ``idx`` of this one, built the same way (fresh context:
        the caller carries the tasks' state over, see
        :func:`vsdrake.sim.simulate.simulate_batch`).

        Parameters
        ----------
        idx : sequence of int
            Task indices, in the order of the new loop.

        Returns
        -------
        ServoLoop or None
            None if this loop cannot be rebuilt (:attr:`rebuild` is None).
        """
        if self.rebuild is None:
            return None
        idx = [int(i) for i in idx]
        plans = None if self.plans is None else [self.plans[i] for i in idx]
        return self.rebuild([self.scenarios[i] for i in idx], plans,
                            [self.decompositions[i] for i in idx])

    def _one(self, items):
        if self.num_tasks != 1:
            raise ValueError(f"this loop carries {self.num_tasks} tasks: use the lists")
        return None if items is None else items[0]

    @property
    def scenario(self) -> Scenario:
        return self._one(self.scenarios)

    @property
    def plan(self) -> ImagePlan | None:
        return self._one(self.plans)

    @property
    def decomposition(self):
        return self._one(self.decompositions)


def _add_frame_recorder(builder, camera, plant, reference, config, saving):
    from vsdrake.systems.frame_recorder import FrameRecorder

    detector = camera.GetSubsystemByName("detector")
    n = camera.GetOutputPort("visible").size()
    recorder = builder.AddNamedSystem("frame_recorder", FrameRecorder(
        n, detector.image_bounds, detector.pixel_size, config.period_s, saving))
    # the camera's own image when it has one: with a lens, the plant's is the wide render
    source = camera if camera.HasOutputPort("color_image") else plant
    builder.Connect(source.GetOutputPort("color_image"), recorder.GetInputPort("color_image"))
    for port in ("features", "features_exact"):
        builder.Connect(camera.GetOutputPort(port), recorder.GetInputPort(port))
    builder.Connect(reference["features_desired"], recorder.GetInputPort("features_desired"))
    return recorder


def _as_lists(scenario, *per_task) -> list[list]:
    """The scenarios and the per-task lists of a loop (one task: one item each)."""
    one = isinstance(scenario, Scenario)
    scenarios = [scenario] if one else list(scenario)
    if not scenarios:
        raise ValueError("no scenario to build a loop for")
    sizes = {len(sc.points_O) for sc in scenarios}
    if len(sizes) > 1:
        raise ValueError(f"the tasks of one batch need the same number of points, got {sizes}")
    lists = [scenarios]
    for items in per_task:
        items = [items] if one else list(items)
        if len(items) != len(scenarios):
            raise ValueError(f"{len(scenarios)} scenario(s) but {len(items)} plan(s) or "
                             "decomposition(s)")
        lists.append(items)
    return lists


def _model(scenarios, decompositions, *, visibility=False) -> ServoModel:
    """The controller's model of every task, from its initial image and decomposition.

    ``visibility``: give the model the image bounds shrunk by the marker radius (a disc is
    detected only whole), so that the controller's visibility barrier keeps the points inside
    (the planned loop; the classical baseline stays the textbook law without it).
    """
    models = []
    for sc, dec in zip(scenarios, decompositions, strict=True):
        meas = sc.measurements
        inside = None
        if visibility:
            inside = _marker_box(meas)
        models.append(ServoModel.from_views(meas.K, meas.p_initial, dec.solution.n, dec.H,
                                            inside))
    return ServoModel.stack(models)


def _marker_box(meas) -> np.ndarray:
    """(2, 2) the image bounds shrunk by the marker radius, but never past the desired image's
    points: a goal whose disc is whole may lie closer to the border than the largest disc's
    radius (discs fitted to a near-border task), and a box without the goal would hold the
    camera short of it."""
    b = np.asarray(meas.image_bounds, dtype=float)
    p = np.asarray(meas.p_desired, dtype=float).reshape(-1, 2)
    room = min(float(np.min(p - b[:, 0])), float(np.min(b[:, 1] - p)))
    r = min(float(meas.feature_radius), max(room, 0.0))
    return b + [[r, -r], [r, -r]]


def _pinhole_cameras(scenarios, period_s):
    """One exact pinhole camera for M tasks (each its own K, target, bounds, noise, seed)."""
    return CameraProjection(
        np.stack([sc.K_true for sc in scenarios]),
        np.stack([sc.points_O for sc in scenarios]),
        np.stack([sc.X_WO for sc in scenarios]),
        np.stack([sc.image_bounds for sc in scenarios]),
        noise_std=np.array([sc.noise_std for sc in scenarios]),
        seed=np.array([sc.seed for sc in scenarios]),
        period_s=period_s,
        distortion=_lenses(scenarios, lambda sc: sc.distortion),
    )


def _lenses(scenarios, lens_of) -> np.ndarray | None:
    """(M, 5) the tasks' lenses (``lens_of(scenario)``, zeros for none), or None if none has
    one."""
    lenses = [lens_of(sc) for sc in scenarios]
    if all(d is None for d in lenses):
        return None
    return np.stack([np.zeros(5) if d is None else np.asarray(d, float) for d in lenses])


def _add_undistortion(builder, scenarios, num_points: int):
    """The estimation side of the tasks' lenses (None for pinhole cameras): the camera's
    points undistorted with each task's believed calibration."""
    lenses = _lenses(scenarios, lambda sc: sc.measurements.distortion)
    if lenses is None:
        return None
    K = np.stack([sc.measurements.K for sc in scenarios])
    return builder.AddNamedSystem("undistortion", FeatureUndistortion(K, lenses, num_points))


def _add_systems(builder, scenarios, config, model, plant_factory, camera_factory,
                 camera_delay_frames: int = 0) -> dict:
    """The plant, the camera (delayed by ``camera_delay_frames``), the controller and the
    termination, by role."""
    if len(scenarios) == 1:
        plant = plant_factory(scenarios[0].X_WC_initial)
        camera = (camera_factory or pinhole_camera_factory)(scenarios[0], config.period_s)
    else:
        if camera_factory is not None:
            raise ValueError("a batch of tasks needs the pinhole camera (camera_factory=None)")
        plant = plant_factory(np.stack([sc.X_WC_initial for sc in scenarios]))
        camera = _pinhole_cameras(scenarios, config.period_s)
    plant = builder.AddNamedSystem("camera_plant", plant)
    camera = builder.AddNamedSystem("camera", camera)
    history = camera_delay_frames + 2 if camera_delay_frames else 0
    controller = builder.AddNamedSystem("controller",
                                        AdaptiveIBVSController(model, config, history))
    K = np.stack([sc.measurements.K for sc in scenarios])
    termination = builder.AddNamedSystem("termination", TaskTermination(
        1.0 / np.minimum(K[:, 0, 0], K[:, 1, 1]), model.num_points, config.period_s))
    systems = {"controller": controller, "camera": camera, "plant": plant,
               "termination": termination}
    undistortion = _add_undistortion(builder, scenarios, model.num_points)
    if undistortion is not None:
        builder.Connect(camera.GetOutputPort("features"), undistortion.GetInputPort("features"))
        systems["undistortion"] = undistortion
    systems["measurement"] = camera if undistortion is None else undistortion
    delay = _add_delay(builder, camera_delay_frames, len(scenarios), model.num_points,
                       config.period_s)
    return systems if delay is None else {**systems, "camera_delay": delay}


def _add_delay(builder, frames: int, num_tasks: int, num_points: int, period_s: float):
    """A camera delivering its frames ``frames`` late (None for 0)."""
    if not frames:
        return None
    return builder.AddNamedSystem("camera_delay", FrameDelay(num_tasks, num_points, frames,
                                                             period_s))


def _controller_features(builder, systems):
    """The features port the controller reads: the camera's, or delayed (its age then goes
    to the controller, which predicts the images to the present if it compensates)."""
    camera, controller = systems["camera"], systems["controller"]
    features = systems["measurement"].GetOutputPort("features")  # undistorted, with a lens
    delay = systems.get("camera_delay")
    if delay is None:
        return features
    builder.Connect(features, delay.GetInputPort("features"))
    builder.Connect(camera.GetOutputPort("visible"), delay.GetInputPort("visible"))
    builder.Connect(delay.GetOutputPort("image_age"), controller.GetInputPort("image_age"))
    return delay.GetOutputPort("features")


def _connect(builder, systems, reference) -> None:
    """The loop's connections (reference ports by name)."""
    plant, camera = systems["plant"], systems["camera"]
    controller, termination = systems["controller"], systems["termination"]
    if camera.HasInputPort("X_WC_vector"):
        builder.Connect(plant.GetOutputPort("X_WC_vector"), camera.GetInputPort("X_WC_vector"))
    else:
        builder.Connect(plant.GetOutputPort("X_WC"), camera.GetInputPort("X_WC"))
    if camera.HasInputPort("color_image"):  # a rendered camera fed by the plant's sensor
        builder.Connect(plant.GetOutputPort("color_image"), camera.GetInputPort("color_image"))
    builder.Connect(_controller_features(builder, systems), controller.GetInputPort("features"))
    builder.Connect(camera.GetOutputPort("depth"), controller.GetInputPort("depth"))
    builder.Connect(controller.GetOutputPort("V_WC_C"), plant.GetInputPort("V_WC_C"))
    for port in ("features_desired", "features_desired_dot"):
        builder.Connect(reference[port], controller.GetInputPort(port))
    for port in ("depth", "visible"):
        builder.Connect(camera.GetOutputPort(port), termination.GetInputPort(port))
    builder.Connect(controller.GetOutputPort("feature_error"),
                    termination.GetInputPort("feature_error"))
    builder.Connect(reference["plan_phase"], termination.GetInputPort("plan_phase"))
    builder.Connect(termination.GetOutputPort("active"), controller.GetInputPort("active"))


def _add_loggers(builder, systems, reference, period_s) -> dict[str, VectorLogSink]:
    """A logger per signal of :data:`~vsdrake.sim.record.SIGNALS`, per extra vector output of
    the plant (e.g. an arm's ``q`` and ``v``) and for a detecting camera's exact features."""
    plant, camera = systems["plant"], systems["camera"]
    loggers = {}

    def log(name, port):
        logger = LogVectorOutput(port, builder, period_s)
        logger.set_name(f"log_{name}")
        loggers[name] = logger

    for name, (key, port) in SIGNALS.items():
        log(name, reference[port] if key == "reference" else systems[key].GetOutputPort(port))
    for k in range(plant.num_output_ports()):
        port = plant.get_output_port(k)
        if (port.get_name() not in ("X_WC", "X_WC_vector")
                and port.get_data_type().name == "kVectorValued"):
            log(f"plant_{port.get_name()}", port)
    if camera.HasOutputPort("features_exact"):  # metrics of a detecting camera
        log("camera_features_exact", camera.GetOutputPort("features_exact"))
        if "undistortion" in systems:  # the raw detections, to compare like with like
            log("camera_features", camera.GetOutputPort("features"))
    return loggers


def _wire(builder, scenarios, config, reference, model, plant_factory, extra, camera_factory,
          save_frames=None, camera_delay_frames=0):
    systems = _add_systems(builder, scenarios, config, model, plant_factory, camera_factory,
                           camera_delay_frames)
    systems.update(extra)
    _connect(builder, systems, reference)
    if save_frames is not None and systems["camera"].HasOutputPort("features_exact"):
        systems["frame_recorder"] = _add_frame_recorder(
            builder, systems["camera"], systems["plant"], reference, config, save_frames)
    return systems, _add_loggers(builder, systems, reference, config.period_s)


def _extra_metrics(systems):
    camera = systems["camera"]
    if not camera.HasOutputPort("features_exact"):
        return None
    return functools.partial(rendered_camera_metrics, camera)


def build_planned_ibvs(
    scenario: Scenario | Sequence[Scenario],
    plan: ImagePlan | Sequence[ImagePlan],
    decomposition: HomographyDecomposition | Sequence[HomographyDecomposition],
    config: ControllerConfig | None = None,
    *,
    camera_plant_factory: CameraPlantFactory = make_free_flying_camera,
    camera_factory=None,
    save_frames=None,
    camera_delay_frames: int = 0,
) -> ServoLoop:
    """The planned-IBVS closed loop (paper Sections II-V) for one task or a batch.

    Parameters
    ----------
    scenario : Scenario or sequence of Scenario
        The task (true geometry for the plant and camera; its measurements for the
        controller's model), or M tasks in one diagram (pinhole camera; a plant factory that
        takes (M, 4, 4) initial poses).
    plan : ImagePlan or sequence of ImagePlan
        Each task's plan, made from its measurements only
        (:func:`vsdrake.setup.planning.plan_scenario`).
    decomposition : HomographyDecomposition or sequence of HomographyDecomposition
        Each task's homography decomposition (the plan's).
    config : ControllerConfig or None
        The controller (None: defaults); its ``noise_std`` switches the Cartesian feedforward.
    camera_plant_factory : CameraPlantFactory
        ``factory(X_WC_initial) -> Diagram`` (default: the free-flying camera).
    camera_factory : callable or None
        ``factory(scenario, period_s)`` of a single task's camera (None: the exact pinhole
        projection; :func:`vsdrake.diagrams.rendered_camera.rendered_camera_factory` renders
        and detects).
    save_frames : FrameSaving or None
        Writes annotated frames of a rendered camera
        (:class:`vsdrake.systems.frame_recorder.FrameSaving`).
    camera_delay_frames : int
        The camera delivers its frames this many frames late
        (:class:`~vsdrake.systems.frame_delay.FrameDelay`, role ``camera_delay``; its
        ``image_age`` goes to the controller, whose ``delay_compensation`` predicts the
        images to the present); 0: at once.

    Returns
    -------
    ServoLoop
    """
    config = config or ControllerConfig()
    scenarios, plans, decs = _as_lists(scenario, plan, decomposition)
    builder = DiagramBuilder()
    planner = builder.AddNamedSystem(
        "planner",
        ImageTrajectoryPlanner(plans[0] if len(plans) == 1 else plans, config.period_s,
                               twist_output=config.noise_std > 0.0),
    )
    reference = {
        port: planner.GetOutputPort(port)
        for port in ("features_desired", "features_desired_dot", "plan_phase")
    }
    model = _model(scenarios, decs, visibility=True)
    systems, loggers = _wire(builder, scenarios, config, reference, model,
                             camera_plant_factory, {"reference": planner}, camera_factory,
                             save_frames, camera_delay_frames)
    controller = systems["controller"]
    builder.Connect(controller.GetOutputPort("time_scale"), planner.GetInputPort("time_scale"))
    if planner.HasInputPort("active"):
        builder.Connect(systems["termination"].GetOutputPort("active"),
                        planner.GetInputPort("active"))
    if config.noise_std > 0.0:  # Cartesian feedforward under noise (see servo_step)
        builder.Connect(planner.GetOutputPort("V_desired_scaled"),
                        controller.GetInputPort("V_desired_scaled"))
    diagram = builder.Build()
    diagram.set_name("planned_ibvs")
    rebuild = None
    if camera_factory is None and save_frames is None:
        rebuild = functools.partial(_rebuild_planned, config, camera_plant_factory)
    return ServoLoop(diagram, "planned", scenarios, config, plans, decs, systems, loggers,
                     _extra_metrics(systems), rebuild)


def _rebuild_planned(config, plant_factory, scenarios, plans, decompositions) -> ServoLoop:
    return build_planned_ibvs(scenarios, plans, decompositions, config,
                              camera_plant_factory=plant_factory)


def _rebuild_classical(config, plant_factory, scenarios, plans, decompositions) -> ServoLoop:
    return build_classical_ibvs(scenarios, decompositions, config,
                                camera_plant_factory=plant_factory)


def build_classical_ibvs(
    scenario: Scenario | Sequence[Scenario],
    decomposition: HomographyDecomposition | Sequence[HomographyDecomposition],
    config: ControllerConfig | None = None,
    *,
    camera_plant_factory: CameraPlantFactory = make_free_flying_camera,
    camera_factory=None,
    save_frames=None,
    camera_delay_frames: int = 0,
) -> ServoLoop:
    """Classical IBVS: the same controller regulating to the constant desired image (one
    task or a batch, as :func:`build_planned_ibvs`).

    Parameters
    ----------
    scenario : Scenario or sequence of Scenario
        The task, or M tasks in one diagram.
    decomposition : HomographyDecomposition or sequence of HomographyDecomposition
        Each task's homography decomposition
        (:func:`vsdrake.setup.planning.decompose_scenario`): the depth estimates start from
        the same scaled reconstruction as the planned loop's, so that a comparison isolates
        the planning.
    config : ControllerConfig or None
        The controller (None: defaults).
    camera_plant_factory, camera_factory, save_frames, camera_delay_frames
        As for :func:`build_planned_ibvs`.

    Returns
    -------
    ServoLoop
    """
    config = config or ControllerConfig()
    scenarios, decs = _as_lists(scenario, decomposition)
    builder = DiagramBuilder()
    M = len(scenarios)
    goal = np.concatenate([sc.measurements.p_desired.ravel() for sc in scenarios])
    sources = {
        "features_desired": ConstantVectorSource(goal),
        "features_desired_dot": ConstantVectorSource(np.zeros(goal.size)),
        "plan_phase": ConstantVectorSource(np.ones(M)),
    }
    reference = {}
    for port, system in sources.items():
        builder.AddNamedSystem(f"reference_{port}", system)
        reference[port] = system.get_output_port()
    systems, loggers = _wire(builder, scenarios, config, reference, _model(scenarios, decs),
                             camera_plant_factory, {}, camera_factory, save_frames,
                             camera_delay_frames)
    diagram = builder.Build()
    diagram.set_name("classical_ibvs")
    rebuild = None
    if camera_factory is None and save_frames is None:
        rebuild = functools.partial(_rebuild_classical, config, camera_plant_factory)
    return ServoLoop(diagram, "classical", scenarios, config, None, decs, systems, loggers,
                     _extra_metrics(systems), rebuild)
