"""A rendered camera: Drake's ``RgbdSensor`` (``RenderEngineVtk``, headless EGL) + a detector.

Camera factories have the signature ``factory(scenario, period_s) -> System`` and give a system
with the ports of :class:`~vsdrake.systems.camera.CameraProjection`: input ``X_WC``; outputs
``features`` (2N, K's coordinates), ``visible`` (N) and ``depth`` (N, ground truth for the
metrics only). :func:`pinhole_camera_factory` is the exact projection,
:func:`rendered_camera_factory` this module's camera::

    X_WC ─┬─▶ FramePoseFromTransform ─▶ SceneGraph (target board) ─▶ RgbdSensor ─color_image─┐
          ├─────────────────────────────────────────────────────────────▶ DiscDetector ◀──────┘
          └─▶ CameraProjection (depth, features_exact: metrics only)       │ features, visible

With a lens (``RenderedCameraSpec.distortion``) the sensor renders the wider pinhole camera
that holds every raw pixel's ray, and :class:`~vsdrake.systems.lens_warp.LensWarp` remaps it
into the distorted raw image between the sensor and the detector (``color_image`` is then the
raw image); the detector's ``features`` and the exact ``features_exact`` are raw (distorted)
image coordinates, as :class:`~vsdrake.systems.camera.CameraProjection` with the lens gives
them.

On the arm the sensor sits on the flange, in the arm plant's own SceneGraph
(:func:`vsdrake.diagrams.arm_plant.make_arm_camera_plant` with ``render=``); the camera system then
has no scene of its own and takes the plant's ``color_image`` as a second input
(``with_scene=False``; the loop builders connect it).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    GeometryFrame,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor
from vsdrake.diagrams.target_geometry import (
    TargetBoard,
    add_tag_geometry,
    add_target_geometry,
    board_layout,
)

from vsdrake.geometry.distortion import as_coefficients
from vsdrake.systems.camera import CameraProjection
from vsdrake.systems.detector import DiscDetector, TagDetector
from vsdrake.systems.lens_warp import LensWarp
from vsdrake.systems.scene_pose import FramePoseFromTransform
from vsdrake.tasks.scenario import Scenario
from vsdrake.tasks.target import AprilTagTarget
from vsdrake.vision.apriltag import DetectorSettings
from vsdrake.vision.discs import disc_colours, pixel_camera
from vsdrake.vision.lens_warp import lens_warp_map

__all__ = [
    "RENDERER",
    "RenderUnavailableError",
    "RenderedCameraSpec",
    "check_rendering",
    "add_renderer",
    "add_spec_geometry",
    "make_rgbd_sensor",
    "make_detector",
    "make_rendered_camera",
    "pinhole_camera_factory",
    "rendered_camera_factory",
    "render_and_detect",
    "detection_errors_px",
    "rendered_camera_metrics",
]

#: Name of the renderer every vsdrake SceneGraph registers.
RENDERER = "vsdrake_vtk"


class RenderUnavailableError(RuntimeError):
    """This machine cannot render with ``RenderEngineVtk`` (no EGL)."""


@dataclass(frozen=True)
class RenderedCameraSpec:
    """What the rendered camera needs: the camera, the target and how it is drawn.

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
        True intrinsics (in K's image units).
    image_bounds : numpy.ndarray, shape (2, 2)
        ``[[u_min, u_max], [v_min, v_max]]`` in K's image units.
    pixel_size : float
        K's image units per pixel (the resolution is the image size over it).
    points_O : numpy.ndarray, shape (N, 3)
        Target points (the disc centres) in the object frame [m].
    X_WO : numpy.ndarray, shape (4, 4)
        Target pose in the world.
    board : TargetBoard
        Disc radius and board margin.
    bias_correction : bool
        Correct the discs' perspective bias
        (:func:`vsdrake.vision.discs.correct_perspective_bias`).
    tag : vsdrake.tasks.target.AprilTagTarget or None
        The target is this printed AprilTag (on a white board; ``points_O`` its corners) and
        the detector finds its corners (:class:`~vsdrake.systems.detector.TagDetector`);
        None: the coloured discs.
    tag_settings : DetectorSettings or None
        The tag detector's settings (None: its defaults).
    distortion : numpy.ndarray or None
        The true lens ``[k1, k2, p1, p2, k3]`` (:mod:`vsdrake.geometry.distortion`): the
        sensor renders the wider pinhole camera :meth:`render_camera_info` and
        :class:`~vsdrake.systems.lens_warp.LensWarp` warps it into the raw image. None (or
        zeros): a pinhole camera.
    """

    K: np.ndarray
    image_bounds: np.ndarray
    pixel_size: float
    points_O: np.ndarray
    X_WO: np.ndarray
    board: TargetBoard = field(default_factory=TargetBoard)
    bias_correction: bool = True
    tag: AprilTagTarget | None = None
    tag_settings: DetectorSettings | None = None
    distortion: np.ndarray | None = None

    @classmethod
    def from_scenario(cls, scenario: Scenario, pixel_size: float | None, **kw):
        """The spec of a scenario's true camera; ``pixel_size`` from the task's camera."""
        if pixel_size is None:
            raise ValueError(
                "--camera rendered needs camera.pixel_size in the task file (K's image units "
                "per pixel: 1 when K is in pixels, 1e-5 for 10 um pixels and K in metres)"
            )
        kw.setdefault("distortion", scenario.distortion)
        return cls(scenario.K_true, scenario.image_bounds, float(pixel_size),
                   scenario.points_O, scenario.X_WO, **kw)

    @property
    def has_lens(self) -> bool:
        """Whether the camera has a (non-zero) lens distortion."""
        return self.distortion is not None and bool(np.any(as_coefficients(self.distortion)))

    def camera_info(self) -> CameraInfo:
        """Drake's pixel intrinsics (raises if K has skew or the size is not whole pixels)."""
        K_px, width, height = pixel_camera(self.K, self.image_bounds, self.pixel_size)
        if abs(K_px[0, 1]) > 1e-12:
            raise ValueError("the rendered camera does not support a skewed K (K[0, 1] != 0)")
        return CameraInfo(width, height, K_px[0, 0], K_px[1, 1], K_px[0, 2], K_px[1, 2])

    def render_camera_info(self) -> CameraInfo:
        """The camera the sensor renders: :meth:`camera_info` without a lens; with one, the
        wider pinhole camera that holds every raw pixel's ray
        (:func:`vsdrake.vision.lens_warp.render_camera`)."""
        info = self.camera_info()
        if not self.has_lens:
            return info
        warp = lens_warp_map(info.intrinsic_matrix(), info.width(), info.height(),
                             self.distortion)
        (w, h), K = warp.render_size, warp.K_render
        return CameraInfo(w, h, K[0, 0], K[1, 1], K[0, 2], K[1, 2])


def add_renderer(scene_graph: SceneGraph) -> None:
    """Add the headless VTK renderer (EGL backend, black background) once."""
    if scene_graph.HasRenderer(RENDERER):
        return
    params = RenderEngineVtkParams()
    params.backend = "EGL"
    params.default_clear_color = [0.0, 0.0, 0.0]
    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(params))


def add_spec_geometry(scene_graph: SceneGraph, spec: RenderedCameraSpec) -> None:
    """Register the spec's target in ``scene_graph``: the printed tag on its board, or the
    disc board."""
    if spec.tag is not None:
        add_tag_geometry(scene_graph, spec.tag, spec.X_WO)
    else:
        add_target_geometry(scene_graph, spec.points_O, spec.X_WO, spec.board)


def make_detector(spec: RenderedCameraSpec, period_s: float | None = None):
    """The spec's detector system: :class:`TagDetector` for a tag, else :class:`DiscDetector`."""
    if spec.tag is not None:
        return TagDetector(spec.tag.family, spec.tag.id, spec.image_bounds, spec.pixel_size,
                           settings=spec.tag_settings, period_s=period_s, K=spec.K,
                           distortion=spec.distortion if spec.has_lens else None)
    radius, _, _ = board_layout(spec.points_O, spec.board)
    P = np.asarray(spec.points_O, dtype=float)
    return DiscDetector(
        disc_colours(len(P)), spec.image_bounds, spec.pixel_size,
        centres_O=P[:, :2] if spec.bias_correction else None, radius_O=radius,
        period_s=period_s)


def make_rgbd_sensor(parent_id, X_PB: RigidTransform, spec: RenderedCameraSpec) -> RgbdSensor:
    """An ``RgbdSensor`` whose body frame B is the camera frame C (z forward, x right, y
    down, as vsdrake's), posed at ``X_PB`` in the SceneGraph frame ``parent_id``. With a lens
    it renders the spec's wider pinhole camera (:meth:`RenderedCameraSpec.render_camera_info`),
    which :class:`~vsdrake.systems.lens_warp.LensWarp` warps into the raw image."""
    core = RenderCameraCore(RENDERER, spec.render_camera_info(), ClippingRange(0.01, 50.0),
                            RigidTransform())
    return RgbdSensor(parent_id, X_PB, ColorRenderCamera(core, False),
                      DepthRenderCamera(core, DepthRange(0.011, 49.0)))


def make_rendered_camera(spec: RenderedCameraSpec, period_s: float | None = None, *,
                         with_scene: bool = True) -> Diagram:
    """The rendered camera as a sub-diagram with ``CameraProjection``'s ports.

    ``period_s``: the camera frame period; one image per frame (see
    :class:`~vsdrake.systems.detector.DiscDetector`); None: one image per pose.

    .. pydrake_system::

        name: rendered_camera
        input_ports:
        - X_WC
        - color_image (without its own scene)
        output_ports:
        - features
        - visible
        - depth
        - features_exact
        - color_image (with its own scene or a lens)

    Ports: input ``X_WC`` (and ``color_image`` when ``with_scene=False``); outputs
    ``features``, ``visible`` (detected), ``depth`` (ground truth), ``features_exact`` (the
    exact projection, metrics only) and, with its own scene, ``color_image``. With a lens
    (``spec.distortion``) the input ``color_image`` is the sensor's wide pinhole render
    (:meth:`RenderedCameraSpec.render_camera_info`), a ``lens_warp``
    (:class:`~vsdrake.systems.lens_warp.LensWarp`) turns it into the raw image the detector
    reads and the output ``color_image`` is (also without its own scene), and
    ``features_exact`` is the raw (distorted) projection.
    """
    check_rendering()
    P = np.asarray(spec.points_O, dtype=float)
    builder = DiagramBuilder()
    detector = builder.AddNamedSystem("detector", make_detector(spec, period_s))
    truth = builder.AddNamedSystem("projection", CameraProjection(
        spec.K, P, spec.X_WO, spec.image_bounds,
        distortion=spec.distortion if spec.has_lens else None))
    image_in = detector.GetInputPort("color_image")  # where the raw image goes
    image_out = None  # the raw image (with its own scene)
    if spec.has_lens:
        warp = builder.AddNamedSystem("lens_warp", LensWarp(
            spec.K, spec.image_bounds, spec.pixel_size, spec.distortion))
        builder.Connect(warp.GetOutputPort("color_image"), image_in)
        image_in, image_out = warp.GetInputPort("color_image"), warp.GetOutputPort("color_image")
    # the ground truth of the very pose each image was taken at
    builder.Connect(detector.GetOutputPort("X_WC_image"), truth.GetInputPort("X_WC"))
    pose_in = [detector.GetInputPort("X_WC")]
    if with_scene:
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        add_renderer(scene_graph)
        add_spec_geometry(scene_graph, spec)
        source = scene_graph.RegisterSource("camera")
        frame = scene_graph.RegisterFrame(source, GeometryFrame("camera"))
        mover = builder.AddNamedSystem("camera_frame_pose", FramePoseFromTransform(frame))
        builder.Connect(mover.get_output_port(), scene_graph.get_source_pose_port(source))
        sensor = builder.AddNamedSystem("rgbd_sensor",
                                        make_rgbd_sensor(frame, RigidTransform(), spec))
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        builder.Connect(sensor.color_image_output_port(), image_in)
        builder.ExportOutput(sensor.color_image_output_port() if image_out is None else image_out,
                             "color_image")
        pose_in.append(mover.GetInputPort("X_WF"))
    else:
        builder.ExportInput(image_in, "color_image")
        if image_out is not None:  # the raw image (the input is the wide render)
            builder.ExportOutput(image_out, "color_image")
    builder.ExportInput(pose_in[0], "X_WC")
    for port in pose_in[1:]:
        builder.ConnectInput("X_WC", port)
    builder.ExportOutput(detector.GetOutputPort("features"), "features")
    builder.ExportOutput(detector.GetOutputPort("visible"), "visible")
    builder.ExportOutput(truth.GetOutputPort("depth"), "depth")
    builder.ExportOutput(truth.GetOutputPort("features"), "features_exact")
    diagram = builder.Build()
    diagram.set_name("rendered_camera")
    return diagram


def pinhole_camera_factory(scenario: Scenario, period_s: float):
    """The exact pinhole camera (:class:`CameraProjection`, with the scenario's noise)."""
    return CameraProjection(scenario.K_true, scenario.points_O, scenario.X_WO,
                            scenario.image_bounds, noise_std=scenario.noise_std,
                            seed=scenario.seed, period_s=period_s,
                            distortion=scenario.distortion)


def _rendered(spec, with_scene, scenario, period_s):
    return make_rendered_camera(spec, period_s, with_scene=with_scene)


def rendered_camera_factory(spec: RenderedCameraSpec, *, with_scene: bool = True):
    """A camera factory ``(scenario, period_s) -> rendered camera`` (picklable)."""
    return functools.partial(_rendered, spec, with_scene)


def render_and_detect(spec: RenderedCameraSpec, X_WC_list):
    """Render and detect at fixed camera poses: ``[(features (N, 2), visible (N,), image)]``."""
    camera = make_rendered_camera(spec)
    context = camera.CreateDefaultContext()
    out = []
    for X_WC in X_WC_list:
        camera.GetInputPort("X_WC").FixValue(context, RigidTransform(np.asarray(X_WC, float)))
        f = camera.GetOutputPort("features").Eval(context).reshape(-1, 2).copy()
        v = camera.GetOutputPort("visible").Eval(context) > 0.5
        image = np.array(camera.GetOutputPort("color_image").Eval(context).data)
        out.append((f, v, image))
    return out


_RENDER_CHECK: list = []


def check_rendering() -> None:
    """Render one tiny frame once per process; raise :class:`RenderUnavailableError` with the
    reason if this machine cannot (no EGL: e.g. a missing libEGL / GPU-less driver)."""
    if _RENDER_CHECK:
        if _RENDER_CHECK[0] is not None:
            raise RenderUnavailableError(_RENDER_CHECK[0])
        return
    try:
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        add_renderer(scene_graph)
        spec = RenderedCameraSpec(np.array([[16.0, 0, 8], [0, 16, 8], [0, 0, 1]]),
                                  np.array([[0, 16.0], [0, 16.0]]), 1.0,
                                  np.zeros((1, 3)), np.eye(4))
        sensor = builder.AddSystem(make_rgbd_sensor(scene_graph.world_frame_id(),
                                                    RigidTransform(), spec))
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        diagram = builder.Build()
        ctx = diagram.CreateDefaultContext()
        sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(ctx))
    except Exception as err:  # noqa: BLE001 - reported in the user's words
        _RENDER_CHECK.append(
            f"this machine cannot render with Drake's RenderEngineVtk (EGL backend): "
            f"{type(err).__name__}: {err}. Use --camera pinhole, or install an EGL driver "
            "(e.g. libegl1 / Mesa's llvmpipe).")
        raise RenderUnavailableError(_RENDER_CHECK[0]) from None
    _RENDER_CHECK.append(None)


def detection_errors_px(features, features_exact, visible, pixel_size):
    """Per-frame detection error [px] of the visible points: (frames, N) with NaN elsewhere."""
    f = np.asarray(features, float).reshape(len(features), -1, 2)
    g = np.asarray(features_exact, float).reshape(f.shape)
    err = np.linalg.norm(f - g, axis=-1) / float(pixel_size)
    return np.where(np.asarray(visible) > 0.5, err, np.nan)



def rendered_camera_metrics(camera: Diagram, record) -> dict:
    """Results of a run with a detecting camera (``camera`` from :func:`make_rendered_camera`).

    ``detection_error_px_rms`` / ``_max``: detected against exactly projected disc centres, over
    the visible points of every logged frame [px] (metrics only); ``render_detect_time_ms_mean``
    (and its two parts): wall time per rendered frame; ``rendered_frames``.

    The detected features are the camera's own (``camera_features`` in ``record.extra``), or
    the measured ones (``record.features``) without a lens; with a lens the measured ones are
    undistorted while ``features_exact`` is raw, so without ``camera_features`` there is no
    detection error (rather than a wrong one).
    """
    detector = camera.GetSubsystemByName("detector")
    exact = record.extra.get("camera_features_exact")
    detected = record.extra.get("camera_features")
    if detected is None and not camera.HasSubsystemNamed("lens_warp"):
        detected = record.features
    out = {"camera": "rendered"}
    if exact is not None and len(exact) and detected is not None:
        err = detection_errors_px(detected, exact, record.visible, detector.pixel_size)
        err = err[np.isfinite(err)]
        if err.size:
            out["detection_error_px_rms"] = float(np.sqrt(np.mean(err**2)))
            out["detection_error_px_max"] = float(err.max())
    times = np.asarray(detector.frame_times_s, dtype=float).reshape(-1, 2)
    out["rendered_frames"] = int(len(times))
    if len(times):
        out["render_time_ms_mean"] = float(1e3 * times[:, 0].mean())
        out["detect_time_ms_mean"] = float(1e3 * times[:, 1].mean())
        out["render_detect_time_ms_mean"] = float(1e3 * times.sum(axis=1).mean())
    return out
