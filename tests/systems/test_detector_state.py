"""The detector is a sampled camera whose image lives in its Context: one render and detection
per frame, held until the next; at a frame instant every system (loggers, unrestricted and
discrete updates) sees that frame's image, taken at that instant's pose; a new simulation
needs nothing reset on the Python object."""

import numpy as np
import pytest
import vsdrake.diagrams.rendered_camera as rc
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from vsdrake.diagrams.camera_plants import make_free_flying_camera

from vsdrake.geometry.se3 import exp_twist, pose
from vsdrake.tasks.suites import square_target

T = 0.04
K = np.array([[200.0, 0.0, 100.0], [0.0, 200.0, 100.0], [0.0, 0.0, 1.0]])
BOUNDS = np.array([[0.0, 200.0], [0.0, 200.0]])
X0 = pose(np.eye(3), [0.02, -0.01, -0.9])
V = np.array([0.05, -0.1, 0.2, 0.1, 0.05, 0.05])


pytestmark = pytest.mark.usefixtures("can_render")  # tests/conftest.py


class _Reader(LeafSystem):
    """Reads the features in a periodic discrete update and in a periodic unrestricted update
    at the camera rate (as the controller and the stop rule do); keeps what it read."""

    def __init__(self, n):
        super().__init__()
        self.u = self.DeclareVectorInputPort("features", 2 * n)
        self.DeclareDiscreteState(2 * n)
        self.DeclareAbstractState(AbstractValue.Make(0))
        self.seen = {"discrete": [], "unrestricted": []}
        self.DeclarePeriodicDiscreteUpdateEvent(T, 0.0, self._discrete)
        self.DeclarePeriodicUnrestrictedUpdateEvent(T, 0.0, self._unrestricted)

    def _discrete(self, context, state):
        self.seen["discrete"].append((context.get_time(), self.u.Eval(context).copy()))

    def _unrestricted(self, context, state):
        self.seen["unrestricted"].append((context.get_time(), self.u.Eval(context).copy()))


def _loop():
    spec = rc.RenderedCameraSpec(K, BOUNDS, 1.0, square_target(0.2), np.eye(4))
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", make_free_flying_camera(X0))
    twist = builder.AddSystem(ConstantVectorSource(V))
    builder.Connect(twist.get_output_port(), plant.GetInputPort("V_WC_C"))
    camera = builder.AddNamedSystem("camera", rc.make_rendered_camera(spec, T))
    builder.Connect(plant.GetOutputPort("X_WC"), camera.GetInputPort("X_WC"))
    reader = builder.AddNamedSystem("reader", _Reader(4))
    builder.Connect(camera.GetOutputPort("features"), reader.GetInputPort("features"))
    log = LogVectorOutput(camera.GetOutputPort("features"), builder, T)
    diagram = builder.Build()
    return spec, diagram, camera, reader, log


def _pose_at(t):
    return X0 @ exp_twist(V, t)


def _simulate(diagram, t_end, context=None):
    sim = Simulator(diagram, context) if context is not None else Simulator(diagram)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    sim.Initialize()
    sim.AdvanceTo(t_end)
    return sim


def test_every_system_sees_the_image_of_the_frame_at_its_instant():
    spec, diagram, camera, reader, log = _loop()
    detector = camera.GetSubsystemByName("detector")
    frames = 6
    sim = _simulate(diagram, (frames - 1) * T)
    data = log.FindLog(sim.get_context()).data().T
    assert len(data) == frames
    # what a camera at the frame's pose sees (the same renderer, posed by FixValue)
    expected = [
        f.ravel()
        for f, _, _ in rc.render_and_detect(spec, [_pose_at(k * T) for k in range(frames)])
    ]
    for k in range(frames):
        np.testing.assert_allclose(data[k], expected[k], rtol=0, atol=1e-3)  # logged at t_k
    # the updates at t_k read frame k too (the last instant's updates are not run)
    for kind in ("discrete", "unrestricted"):
        seen = reader.seen[kind]
        assert [round(t / T) for t, _ in seen] == list(range(frames - 1))
        for k, (_, x) in enumerate(seen):
            assert np.array_equal(x, data[k]), (kind, k)
    assert len(detector.frame_times_s) == frames  # one render and detection per frame


def test_the_image_is_held_within_the_frame_and_kept_in_the_context():
    spec, diagram, camera, _, _ = _loop()
    detector = camera.GetSubsystemByName("detector")
    sim = _simulate(diagram, 2 * T)
    renders = len(detector.frame_times_s)
    sim.AdvanceTo(2.6 * T)  # mid-frame: the frame-2 image, taken at t_2, is still the output
    ctx = sim.get_context()
    cam_ctx = camera.GetMyContextFromRoot(ctx)
    det_ctx = detector.GetMyContextFromRoot(ctx)
    held = detector.held(det_ctx)
    assert held.frame == 2 and detector.frame_at(ctx.get_time()) == 2
    np.testing.assert_array_equal(camera.GetOutputPort("features").Eval(cam_ctx), held.features)
    np.testing.assert_allclose(held.X_WC.GetAsMatrix4(), _pose_at(2 * T), atol=1e-9)
    assert not np.allclose(held.X_WC.GetAsMatrix4(), _pose_at(2.6 * T), atol=1e-6)
    assert len(detector.frame_times_s) == renders  # no render mid-frame
    # a second simulation on a fresh context: nothing to reset on the system, the same images
    again = _simulate(diagram, 2.6 * T)
    det_again = detector.GetMyContextFromRoot(again.get_context())
    assert detector.held(det_again).frame == 2
    assert np.array_equal(detector.held(det_again).features, held.features)
    # a context restarted at t = 0 that still holds frame 2: frame 0 is taken at t = 0
    frame0 = _simulate(diagram, 0.5 * T)
    expected = detector.held(detector.GetMyContextFromRoot(frame0.get_context()))
    assert expected.frame == 0
    diagram.SetDefaultContext(ctx)
    ctx.SetTime(0.0)
    det_ctx.get_mutable_abstract_state(0).set_value(held)  # the stale image of frame 2
    restarted = _simulate(diagram, 0.5 * T, ctx)
    got = detector.held(detector.GetMyContextFromRoot(restarted.get_context()))
    assert got.frame == 0 and np.array_equal(got.features, expected.features)


def test_without_a_period_the_detector_follows_the_pose():
    spec = rc.RenderedCameraSpec(K, BOUNDS, 1.0, square_target(0.2), np.eye(4))
    camera = rc.make_rendered_camera(spec)  # no period: one image per pose
    ctx = camera.CreateDefaultContext()
    out = []
    for X in (_pose_at(0.0), _pose_at(0.5)):
        camera.GetInputPort("X_WC").FixValue(ctx, RigidTransform(X))
        out.append(camera.GetOutputPort("features").Eval(ctx).copy())
    assert not np.allclose(out[0], out[1])
    expected = [f.ravel() for f, _, _ in rc.render_and_detect(spec, [_pose_at(0.0), _pose_at(0.5)])]
    np.testing.assert_array_equal(out, expected)
