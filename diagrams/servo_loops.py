"""Closed-loop visual servoing diagrams: planned IBVS and classical IBVS.

Both loops are composed of the same systems::

    reference ──features_desired(_dot)──▶ controller ──V_WC_C──▶ camera plant ──X_WC──▶ camera
        ▲                                    ▲  │time_scale                                │
        └────────────────────────────────────┼──┘                                          │
                                             └──────────────── features ───────────────────┘

The reference is the :class:`~vsdrake.systems.planner.ImageTrajectoryPlanner` (planned IBVS)
or constant desired features (classical IBVS). The camera plant comes from a factory (see
:mod:`diagrams.camera_plants`), so it can be swapped without touching anything else.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, VectorLogSink

from diagrams.camera_plants import CameraPlantFactory, make_free_flying_camera
from diagrams.rendered_camera import pinhole_camera_factory, rendered_camera_metrics
from vsdrake.math.decomposition import decompose_with_auxiliary
from vsdrake.math.plan_images import plan_from_images
from vsdrake.math.planning import DEFAULT_SAFETY_MARGIN, ImagePlan, PlanLimits
from vsdrake.math.servo import ControllerConfig, ServoModel
from vsdrake.optim import drake_path_optimizer
from vsdrake.systems.controller import AdaptiveIBVSController
from vsdrake.systems.planner import ImageTrajectoryPlanner
from vsdrake.tasks.scenario import Scenario

__all__ = [
    "ServoLoop",
    "build_planned_ibvs",
    "build_classical_ibvs",
    "plan_limits_for",
    "plan_scenario",
    "LOGGED_SIGNALS",
]

#: Signals logged at the camera rate (name -> (system key, output port)).
LOGGED_SIGNALS = {
    "features": ("camera", "features"),
    "depth": ("camera", "depth"),
    "visible": ("camera", "visible"),
    "features_desired": ("reference", "features_desired"),
    "features_desired_dot": ("reference", "features_desired_dot"),
    "plan_phase": ("reference", "plan_phase"),
    "V_WC_C": ("controller", "V_WC_C"),
    "time_scale": ("controller", "time_scale"),
    "depth_estimate": ("controller", "depth_estimate"),
    "X_WC_vector": ("plant", "X_WC_vector"),
}


@dataclass
class ServoLoop:
    """A built closed loop with handles on its parts.

    Attributes
    ----------
    diagram : the Drake diagram. method : ``"planned"`` or ``"classical"``.
    scenario, config : what it was built from. plan : the image plan (None if classical).
    systems : the subsystems by role (``reference``, ``controller``, ``camera``, ``plant``).
    loggers : ``VectorLogSink`` per logged signal (see :data:`LOGGED_SIGNALS`).
    """

    diagram: Diagram
    method: str
    scenario: Scenario
    config: ControllerConfig
    plan: ImagePlan | None
    decomposition: object
    systems: dict = field(default_factory=dict)
    loggers: dict[str, VectorLogSink] = field(default_factory=dict)
    #: ``extra_metrics(record) -> dict`` added to the results (the rendered camera's
    #: detection errors and render + detection time), or None.
    extra_metrics: Callable | None = None


def plan_limits_for(config: ControllerConfig, duration_s: float | None = None) -> PlanLimits:
    """The plan timing that matches a controller's velocity bounds and distance guess
    (:meth:`ControllerConfig.plan_limits`)."""
    return config.plan_limits(duration_s)


#: Safety margin of a plan for features with markers of a size (the rendered camera's discs),
#: in multiples of the largest marker radius seen in the initial and desired images: a path
#: may bring the camera closer to the target than either view, which enlarges the discs.
FEATURE_MARGIN_FACTOR = 1.5


def plan_scenario(
    scenario: Scenario, config: ControllerConfig, *, duration_s=None, policy: str = "margin",
    safety_margin: float | None = None, optimizer="drake",
):
    """Plan from what the scenario's camera sees (images, believed K): ``(plan, decomposition)``,
    timed for the controller's velocity bounds and distance guess.

    ``optimizer``: ``"drake"`` (default: :func:`vsdrake.optim.drake_path_optimizer`, run when no
    analytic candidate keeps ``safety_margin``), a callable, or None (analytic only)."""
    if isinstance(optimizer, str):
        optimizer = drake_path_optimizer() if optimizer == "drake" else None
    meas = scenario.measurements
    if meas.feature_radius > 0.0:  # markers lost once they touch the border: keep them inside
        half = 0.5 * float(np.min(np.diff(np.asarray(meas.image_bounds), axis=1)))
        needed = FEATURE_MARGIN_FACTOR * meas.feature_radius / half
        safety_margin = max(DEFAULT_SAFETY_MARGIN if safety_margin is None else safety_margin,
                            needed)
    return plan_from_images(
        meas.K,
        meas.p_initial,
        meas.p_desired,
        meas.p_auxiliary,
        image_bounds=meas.image_bounds,
        policy=policy,
        limits=plan_limits_for(config, duration_s),
        optimizer=optimizer,
        safety_margin=safety_margin,
        noise_std=scenario.still_noise_std,
        pixel_size=meas.pixel_size,
    )


def _add_frame_recorder(builder, camera, plant, reference, config, saving):
    from vsdrake.systems.frame_recorder import FrameRecorder

    detector = camera.GetSubsystemByName("detector")
    n = camera.GetOutputPort("visible").size()
    recorder = builder.AddNamedSystem("frame_recorder", FrameRecorder(
        n, detector.image_bounds, detector.pixel_size, config.period_s, saving))
    source = plant if plant.HasOutputPort("color_image") else camera
    builder.Connect(source.GetOutputPort("color_image"), recorder.GetInputPort("color_image"))
    for port in ("features", "features_exact"):
        builder.Connect(camera.GetOutputPort(port), recorder.GetInputPort(port))
    builder.Connect(reference["features_desired"], recorder.GetInputPort("features_desired"))
    return recorder


def _wire(builder, scenario, config, reference, model, plant_factory, extra, camera_factory,
          save_frames=None):
    plant = builder.AddNamedSystem("camera_plant", plant_factory(scenario.X_WC_initial))
    camera_factory = camera_factory or pinhole_camera_factory
    camera = builder.AddNamedSystem("camera", camera_factory(scenario, config.period_s))
    controller = builder.AddNamedSystem("controller", AdaptiveIBVSController(model, config))
    builder.Connect(plant.GetOutputPort("X_WC"), camera.GetInputPort("X_WC"))
    if camera.HasInputPort("color_image"):  # a rendered camera fed by the plant's sensor
        builder.Connect(plant.GetOutputPort("color_image"), camera.GetInputPort("color_image"))
    builder.Connect(camera.GetOutputPort("features"), controller.GetInputPort("features"))
    builder.Connect(camera.GetOutputPort("depth"), controller.GetInputPort("depth"))
    builder.Connect(controller.GetOutputPort("V_WC_C"), plant.GetInputPort("V_WC_C"))
    for port in ("features_desired", "features_desired_dot"):
        builder.Connect(reference[port], controller.GetInputPort(port))
    systems = {"controller": controller, "camera": camera, "plant": plant, **extra}
    if save_frames is not None and camera.HasOutputPort("features_exact"):
        systems["frame_recorder"] = _add_frame_recorder(
            builder, camera, plant, reference, config, save_frames)
    loggers = {}
    for name, (key, port) in LOGGED_SIGNALS.items():
        source = reference[port] if key == "reference" else systems[key].GetOutputPort(port)
        logger = LogVectorOutput(source, builder, config.period_s)
        logger.set_name(f"log_{name}")
        loggers[name] = logger
    for k in range(plant.num_output_ports()):  # extra plant signals, e.g. an arm's q and v
        port = plant.get_output_port(k)
        if (
            port.get_name() not in ("X_WC", "X_WC_vector")
            and port.get_data_type().name == "kVectorValued"
        ):
            logger = LogVectorOutput(port, builder, config.period_s)
            logger.set_name(f"log_plant_{port.get_name()}")
            loggers[f"plant_{port.get_name()}"] = logger
    if camera.HasOutputPort("features_exact"):  # metrics of a detecting camera
        logger = LogVectorOutput(camera.GetOutputPort("features_exact"), builder, config.period_s)
        logger.set_name("log_camera_features_exact")
        loggers["camera_features_exact"] = logger
    return systems, loggers


def _extra_metrics(systems):
    camera = systems["camera"]
    if not camera.HasOutputPort("features_exact"):
        return None
    return functools.partial(rendered_camera_metrics, camera)


def build_planned_ibvs(
    scenario: Scenario,
    config: ControllerConfig | None = None,
    *,
    camera_plant_factory: CameraPlantFactory = make_free_flying_camera,
    duration_s: float | None = None,
    policy: str = "margin",
    safety_margin: float | None = None,
    camera_factory=None,
    save_frames=None,
) -> ServoLoop:
    """The planned-IBVS closed loop (paper Sections II-V) for one scenario.

    The plan is made from the scenario's measurements only (images, believed K); its duration
    follows from the controller's velocity bounds unless ``duration_s`` fixes it.
    ``camera_factory(scenario, period_s)`` makes the camera (default: the exact pinhole
    projection; :func:`diagrams.rendered_camera.rendered_camera_factory` renders and detects);
    ``save_frames`` (a :class:`vsdrake.systems.frame_recorder.FrameSaving`) writes annotated
    frames of a rendered camera.
    """
    config = config or ControllerConfig()
    meas = scenario.measurements
    plan, dec = plan_scenario(
        scenario, config, duration_s=duration_s, policy=policy, safety_margin=safety_margin
    )
    model = ServoModel.from_views(meas.K, meas.p_initial, dec.solution.n, dec.H)
    builder = DiagramBuilder()
    planner = builder.AddNamedSystem(
        "planner",
        ImageTrajectoryPlanner(plan, config.period_s, twist_output=config.noise_std > 0.0),
    )
    reference = {
        port: planner.GetOutputPort(port)
        for port in ("features_desired", "features_desired_dot", "plan_phase")
    }
    systems, loggers = _wire(
        builder,
        scenario,
        config,
        reference,
        model,
        camera_plant_factory,
        {"reference": planner},
        camera_factory,
        save_frames,
    )
    builder.Connect(
        systems["controller"].GetOutputPort("time_scale"), planner.GetInputPort("time_scale")
    )
    if config.noise_std > 0.0:  # Cartesian feedforward under noise (see servo_step)
        builder.Connect(planner.GetOutputPort("V_desired_scaled"),
                        systems["controller"].GetInputPort("V_desired_scaled"))
    diagram = builder.Build()
    diagram.set_name("planned_ibvs")
    return ServoLoop(diagram, "planned", scenario, config, plan, dec, systems, loggers,
                     _extra_metrics(systems))


def build_classical_ibvs(
    scenario: Scenario,
    config: ControllerConfig | None = None,
    *,
    camera_plant_factory: CameraPlantFactory = make_free_flying_camera,
    camera_factory=None,
    save_frames=None,
) -> ServoLoop:
    """Classical IBVS: the same controller regulating to the constant desired image.

    The depth estimates start from the same homography-based scaled reconstruction as the
    planned loop (so the comparison isolates the planning).
    """
    config = config or ControllerConfig()
    meas = scenario.measurements
    # the homography only (no plan: classical IBVS must not depend on a feasible plan)
    dec = decompose_with_auxiliary(meas.K, meas.p_initial, meas.p_desired, meas.p_auxiliary,
                                   noise_std=scenario.still_noise_std, pixel_size=meas.pixel_size)
    model = ServoModel.from_views(meas.K, meas.p_initial, dec.solution.n, dec.H)
    builder = DiagramBuilder()
    n2 = meas.p_desired.size
    sources = {
        "features_desired": ConstantVectorSource(meas.p_desired.ravel()),
        "features_desired_dot": ConstantVectorSource(np.zeros(n2)),
        "plan_phase": ConstantVectorSource([1.0]),
    }
    reference = {}
    for port, system in sources.items():
        builder.AddNamedSystem(f"reference_{port}", system)
        reference[port] = system.get_output_port()
    systems, loggers = _wire(builder, scenario, config, reference, model, camera_plant_factory, {},
                             camera_factory, save_frames)
    diagram = builder.Build()
    diagram.set_name("classical_ibvs")
    return ServoLoop(diagram, "classical", scenario, config, None, dec, systems, loggers,
                     _extra_metrics(systems))
