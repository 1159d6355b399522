"""The controller's diagram of ``vsdrake serve``: the planner, the detector and the adaptive
controller around a station, wired only (the set-up is
:func:`vsdrake.setup.served.prepare_served_task`)::

    station ─features/visible (or color_image ─▶ DiscDetector)─▶ controller ─V_WC_C─▶ station
       │ capture_time ─▶ ImageWatchdog ─active─▶ controller, planner          │
       │ image_age ──────────────────────────────▶ controller (delay compensation)
    planner ─features_desired(_dot), plan_phase─▶ controller, TaskTermination ─active─┘
    controller, planner, termination ─▶ ServeStatusEncoder ─▶ LcmPublisher(SERVE_STATUS)

The station is :func:`vsdrake.diagrams.station.make_station`: with ``hardware=True`` the LCM
view (what the process talks to), with ``hardware=False`` the simulated robot and camera
(the same controller in one process). The controller sees no ground truth: the termination's
depths are the controller's estimates, the visibility the camera's. A station that says how
old its images are (``image_age``) gets the delay compensated; one that stamps them
(``capture_time``) gets the image watchdog.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from drake import lcmt_drake_signal
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.primitives import ConstantVectorSource
from vsdrake.diagrams.target_geometry import TargetBoard, board_layout

from vsdrake.control.servo import ControllerConfig, ServoModel
from vsdrake.planning.plan import ImagePlan
from vsdrake.systems.controller import AdaptiveIBVSController
from vsdrake.systems.detector import DiscDetector
from vsdrake.systems.image_watchdog import ImageWatchdog
from vsdrake.systems.lcm_messages import Channels
from vsdrake.systems.planner import ImageTrajectoryPlanner
from vsdrake.systems.serve_status import ServeStatusEncoder
from vsdrake.systems.termination import TaskTermination
from vsdrake.systems.undistortion import FeatureUndistortion
from vsdrake.tasks.scenario import Measurements
from vsdrake.vision.decomposition import HomographyDecomposition
from vsdrake.vision.discs import disc_colours

__all__ = ["ServedLoop", "build_served_ibvs", "camera_outputs", "HISTORY_S"]

#: The command history of the delay compensation [s]: images up to about this old are
#: predicted over in full.
HISTORY_S = 0.5


@dataclass
class ServedLoop:
    """A built controller diagram and handles on its parts.

    Attributes
    ----------
    diagram : Diagram
        The diagram.
    period_s : float
        The control period.
    systems : dict
        By role: ``station``, ``reference``, ``controller``, ``termination``, and
        ``detector``, ``watchdog``, ``status`` when present.
    """

    diagram: Diagram
    period_s: float
    systems: dict = field(default_factory=dict)


def _reference(builder, plan, meas, config):
    """The planner, or the constant desired image (classical IBVS): ``(system, ports)``."""
    if plan is not None:
        planner = builder.AddNamedSystem(
            "planner",
            ImageTrajectoryPlanner(plan, config.period_s, twist_output=config.noise_std > 0.0),
        )
        return planner, {
            p: planner.GetOutputPort(p)
            for p in ("features_desired", "features_desired_dot", "plan_phase")
        }
    goal = np.asarray(meas.p_desired, dtype=float).ravel()
    ports = {}
    for name, value in (
        ("features_desired", goal),
        ("features_desired_dot", 0.0 * goal),
        ("plan_phase", np.ones(1)),
    ):
        ports[name] = builder.AddNamedSystem(
            f"reference_{name}", ConstantVectorSource(value)
        ).get_output_port()
    return None, ports


def camera_outputs(builder, station, camera, points_O, period_s: float, board=None):
    """The features a controller reads from a station: the station's own (the ``features``
    stream), or detected in its ``color_image`` by a
    :class:`~vsdrake.systems.detector.DiscDetector` added to ``builder``.

    Parameters
    ----------
    builder : DiagramBuilder
        Where ``station`` is.
    station : System
        The station (:func:`~vsdrake.diagrams.station.make_station`).
    camera : Measurements or CameraModel
        Its sensor's image bounds and ``pixel_size`` (the detector's pixel grid, in raw
        coordinates).
    points_O : numpy.ndarray, shape (N, 3)
        The target's points (the discs).
    period_s : float
        The camera period (one detection per frame).
    board : TargetBoard or None
        The printed disc board (the detector's disc radius; None: the default board).

    Returns
    -------
    tuple
        ``(features port, visible port, detector or None)``.
    """
    if station.HasOutputPort("features") and not station.HasOutputPort("color_image"):
        return station.GetOutputPort("features"), station.GetOutputPort("visible"), None
    if camera.pixel_size is None:
        raise ValueError("detecting in images needs the camera's pixel_size")
    P = np.asarray(points_O, dtype=float)
    radius, _, _ = board_layout(P, board or TargetBoard())
    bounds = camera.raw_image_bounds if isinstance(camera, Measurements) else camera.image_bounds
    detector = builder.AddNamedSystem(
        "detector",
        DiscDetector(
            disc_colours(len(P)),
            bounds,
            camera.pixel_size,
            centres_O=P[:, :2],
            radius_O=radius,
            period_s=period_s,
        ),
    )
    builder.Connect(station.GetOutputPort("color_image"), detector.GetInputPort("color_image"))
    return detector.GetOutputPort("features"), detector.GetOutputPort("visible"), detector


def build_served_ibvs(
    station: Diagram,
    measurements: Measurements,
    points_O: np.ndarray,
    plan: ImagePlan | None,
    decomposition: HomographyDecomposition,
    config: ControllerConfig,
    *,
    lcm=None,
    channels: Channels | None = None,
    task_index: int = 0,
    watchdog_frames: int = 3,
    board: TargetBoard | None = None,
) -> ServedLoop:
    """The controller's diagram around ``station`` (module docstring).

    Parameters
    ----------
    station : Diagram
        :func:`~vsdrake.diagrams.station.make_station` (either kind).
    measurements : Measurements
        The camera model and the initial, desired and auxiliary images.
    points_O : numpy.ndarray, shape (N, 3)
        The target's points (the detector's discs).
    plan : ImagePlan or None
        The plan (None: classical IBVS to the desired image).
    decomposition : HomographyDecomposition
        The decomposition the depth model starts from.
    config : ControllerConfig
        The controller settings.
    lcm : pydrake.lcm.DrakeLcmInterface or None
        Publish the status on it (forced: the process publishes after each period).
    channels : Channels or None
        The channel names (default prefix).
    task_index : int
        The task's index in its file (in the status).
    watchdog_frames : int
        Control periods without a new image before the controller halts.
    board : TargetBoard or None
        The printed disc board (:func:`~vsdrake.setup.served.printed_board`; None: the
        default board).

    Returns
    -------
    ServedLoop
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", station)
    meas, T = measurements, config.period_s
    planner, reference = _reference(builder, plan, meas, config)
    features, visible, detector = camera_outputs(builder, station, meas, points_O, T, board)
    features = _undistorted_features(builder, features, meas, len(points_O))
    model = _servo_model(meas, plan, decomposition)
    aged = station.HasOutputPort("image_age")
    history = int(np.ceil(HISTORY_S / T)) + 2 if aged else 0
    controller = builder.AddNamedSystem(
        "controller", AdaptiveIBVSController(model, config, history)
    )
    termination = builder.AddNamedSystem(
        "termination",
        TaskTermination(np.array([1.0 / min(meas.K[0, 0], meas.K[1, 1])]), model.num_points, T),
    )
    systems = {
        "station": station,
        "reference": planner,
        "controller": controller,
        "termination": termination,
        "detector": detector,
    }
    _connect_controller(builder, systems, features, visible, reference)
    active = _gate(builder, systems, termination.GetOutputPort("active"), config, watchdog_frames)
    systems["status"] = _add_status(
        builder, systems, reference, active, meas, T, task_index, lcm, channels or Channels()
    )
    diagram = builder.Build()
    diagram.set_name("served_ibvs")
    return ServedLoop(diagram, T, {k: v for k, v in systems.items() if v is not None})


def _undistorted_features(builder, features, meas, n):
    """The features port undistorted with the believed lens (the station sends what its
    lens images), or ``features`` itself for a pinhole camera."""
    if meas.distortion is None:
        return features
    undo = builder.AddNamedSystem("undistortion", FeatureUndistortion(meas.K, meas.distortion, n))
    builder.Connect(features, undo.GetInputPort("features"))
    return undo.GetOutputPort("features")


def _servo_model(meas, plan, decomposition) -> ServoModel:
    """The controller's model from the initial view and the decomposition; a planned loop's
    barrier keeps whole markers (``meas.feature_radius``) in the image."""
    inside = None
    if plan is not None:
        r = meas.feature_radius
        inside = np.asarray(meas.image_bounds, dtype=float) + [[r, -r], [r, -r]]
    return ServoModel.from_views(
        meas.K, meas.p_initial, decomposition.solution.n, decomposition.H, inside
    )


def _connect_controller(builder, systems, features, visible, reference):
    """Wire the controller to the camera, the reference and the station, and the termination
    to the controller's estimates, the camera's visibility and the plan's phase."""
    station, controller = systems["station"], systems["controller"]
    termination = systems["termination"]
    builder.Connect(features, controller.GetInputPort("features"))
    builder.Connect(controller.GetOutputPort("V_WC_C"), station.GetInputPort("V_WC_C"))
    for name in ("features_desired", "features_desired_dot"):
        builder.Connect(reference[name], controller.GetInputPort(name))
    if station.HasOutputPort("image_age"):
        builder.Connect(station.GetOutputPort("image_age"), controller.GetInputPort("image_age"))
    builder.Connect(controller.GetOutputPort("depth_estimate"), termination.GetInputPort("depth"))
    builder.Connect(visible, termination.GetInputPort("visible"))
    builder.Connect(
        controller.GetOutputPort("feature_error"), termination.GetInputPort("feature_error")
    )
    builder.Connect(reference["plan_phase"], termination.GetInputPort("plan_phase"))


def _gate(builder, systems, active, config, watchdog_frames):
    """Gate the controller and the planner with the termination's ``active`` (through an
    :class:`ImageWatchdog` when the station stamps its images: added to ``systems``); the
    planner follows the controller's time scale. Returns the ``active`` port in use."""
    station, controller, planner = systems["station"], systems["controller"], systems["reference"]
    if station.HasOutputPort("capture_time"):
        watchdog = builder.AddNamedSystem(
            "watchdog", ImageWatchdog(config.period_s, watchdog_frames)
        )
        builder.Connect(
            station.GetOutputPort("capture_time"), watchdog.GetInputPort("capture_time")
        )
        builder.Connect(active, watchdog.GetInputPort("active"))
        active, systems["watchdog"] = watchdog.GetOutputPort("active"), watchdog
    builder.Connect(active, controller.GetInputPort("active"))
    if planner is not None:
        builder.Connect(controller.GetOutputPort("time_scale"), planner.GetInputPort("time_scale"))
        builder.Connect(active, planner.GetInputPort("active"))
        if config.noise_std > 0.0:
            builder.Connect(
                planner.GetOutputPort("V_desired_scaled"),
                controller.GetInputPort("V_desired_scaled"),
            )
    return active


def _add_status(builder, systems, reference, active, meas, T, task_index, lcm, channels):
    station, controller = systems["station"], systems["controller"]
    status = builder.AddNamedSystem(
        "status",
        ServeStatusEncoder(len(meas.p_initial), T, min(meas.K[0, 0], meas.K[1, 1]), task_index),
    )
    for name in ("features_desired", "features_desired_dot", "plan_phase"):
        builder.Connect(reference[name], status.GetInputPort(name))
    for name in ("time_scale", "feature_error", "depth_estimate"):
        builder.Connect(controller.GetOutputPort(name), status.GetInputPort(name))
    builder.Connect(active, status.GetInputPort("active"))
    for name in ("image_age", "capture_time"):
        if station.HasOutputPort(name):
            builder.Connect(station.GetOutputPort(name), status.GetInputPort(name))
    if "watchdog" in systems:
        builder.Connect(systems["watchdog"].GetOutputPort("halted"), status.GetInputPort("halted"))
    if lcm is not None:
        publisher = builder.AddNamedSystem(
            "status_publisher",
            LcmPublisherSystem.Make(
                channels.serve_status,
                lcmt_drake_signal,
                lcm,
                publish_triggers={TriggerType.kForced},
            ),
        )
        builder.Connect(status.GetOutputPort("message"), publisher.get_input_port())
    return status
