"""The served loop in one process (issue 18): the station's diagram and the controller's
diagram as two simulators talking over an in-process LCM bus (``memq://``), stepped in
lockstep one camera period at a time, against the simulated loop of ``vsdrake run``."""

import json
import time

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from vsdrake.diagrams.served_loop import build_served_ibvs
from vsdrake.diagrams.station import StationConfig, build_station_process, make_station

from vsdrake.control.safety import RobotMode, command_gap_s
from vsdrake.geometry.se3 import rotation_angle_between
from vsdrake.setup.config import RunConfig
from vsdrake.setup.prepare import build_loop, prepare_task
from vsdrake.setup.served import ServedTask, served_stop_rule
from vsdrake.sim.metrics import compute_metrics
from vsdrake.sim.simulate import simulate
from vsdrake.sim.stop_rule import RUNNING, SETTLED
from vsdrake.tasks.builtin import TASKS_DATA_DIR, builtin_suite

EPS = 1e-6  # past each period's updates


class Lockstep:
    """The station process's diagram and the controller's diagram of one task on a memq bus,
    the station following the commands from t = 0."""

    def __init__(self, suite, name, config=None, stream="features", board=None):
        self.suite, self.task = suite, suite.task(name)
        self.config = config or RunConfig()
        self.prepared = prepare_task(suite, self.task, self.config)
        c = self.controller = self.prepared.controller
        self.T = c.period_s
        self.lcm = DrakeLcm("memq://")
        sc = StationConfig(
            stream,
            len(suite.points_O),
            c.period_s,
            c.max_linear_speed_mps,
            c.max_angular_speed_radps,
        )
        self.station = build_station_process(
            sc, self.prepared.scenario, self.lcm, camera_factory=self.prepared.camera_factory
        )
        self.ssim = Simulator(self.station.diagram)
        self.sctx = self.ssim.get_mutable_context()
        self.station.diagram.GetInputPort("robot_mode").FixValue(
            self.sctx, RobotMode("follow", 0.0)
        )
        p = self.prepared
        self.served = ServedTask(
            self.task,
            self.config,
            c,
            p.scenario.measurements,
            p.scenario.still_noise_std,
            p.plan,
            p.decomposition,
            board,
        )
        self.loop = build_served_ibvs(
            make_station(sc, hardware=True, lcm=self.lcm),
            self.served.measurements,
            suite.points_O,
            p.plan,
            p.decomposition,
            c,
            lcm=self.lcm,
            board=board,
        )
        self.csim = Simulator(self.loop.diagram)
        self.cctx = self.csim.get_mutable_context()
        self.term = self.loop.systems["termination"]
        self.term.configure(
            self.term.GetMyMutableContextFromRoot(self.cctx), served_stop_rule(self.served)
        )
        self.ssim.Initialize()
        self.k = 0

    def drain(self):
        while self.lcm.HandleSubscriptions(0):
            pass

    def station_step(self):
        """The station to this period: its frame published."""
        self.ssim.AdvanceTo(self.k * self.T + EPS)
        self.drain()

    def controller_step(self):
        """The controller's period on the newest frame (its age: the time since capture on
        the station's clock), its command and status published."""
        clock = self.loop.systems["station"].GetSubsystemByName("camera_clock")
        clock.set_clock_offset(
            clock.GetMyMutableContextFromRoot(self.cctx),
            time.time() - self.ssim.get_context().get_time(),
        )
        self.csim.AdvanceTo(self.k * self.T + EPS)
        self.loop.diagram.ForcedPublish(self.cctx)
        self.drain()

    def code(self) -> int:
        return int(self.term.record(self.term.GetMyContextFromRoot(self.cctx)).code[0])

    def run(self, max_steps=2000) -> int:
        for _ in range(max_steps):
            self.station_step()
            self.controller_step()
            self.k += 1
            if self.code() != RUNNING:
                break
        self.ssim.AdvanceTo(self.ssim.get_context().get_time() + self.T)
        return self.code()

    def robot(self):
        r = self.station.receiver
        return r.robot_state(r.GetMyContextFromRoot(self.sctx))

    def final_error(self):
        """(position error [m], rotation error [deg]) of the station's true final pose."""
        q = self.station.loggers["X_WC_vector"].FindLog(self.sctx).data()[:, -1]
        return pose_error(self.prepared, self.task, q)


def pose_error(prepared, task, q):
    X_WC = RigidTransform(Quaternion(q[:4] / np.linalg.norm(q[:4])), q[4:]).GetAsMatrix4()
    X_OC = np.linalg.inv(prepared.scenario.X_WO) @ X_WC
    X_d = task.X_OC_desired
    return (
        float(np.linalg.norm(X_OC[:3, 3] - X_d[:3, 3])),
        float(np.rad2deg(rotation_angle_between(X_OC[:3, :3], X_d[:3, :3]))),
    )


@pytest.mark.parametrize("suite,name", [("roll", "roll_090"), ("roll", "roll_180")])
def test_the_served_loop_over_lcm_reaches_the_goal_as_the_simulated_loop(suite, name):
    loop = Lockstep(builtin_suite(suite), name)
    assert loop.run() == SETTLED
    err_m, err_deg = loop.final_error()
    sim = compute_metrics(simulate(build_loop(loop.prepared), loop.config.options)).to_json()
    assert sim["status"] == "converged"
    distance = float(np.linalg.norm(loop.task.X_OC_desired[:3, 3]))
    assert err_m < 0.005 * distance and err_deg < 0.5  # the target
    # and as close as the simulated loop gets (the same controller, the same camera)
    assert err_m < 2.0 * sim["final_position_error_m"] + 1e-5
    assert err_deg < 2.0 * sim["final_rotation_error_deg"] + 1e-3
    robot = loop.robot()
    assert not robot.stopped and robot.commands >= loop.k - 1 and robot.clamped == 0


def test_a_silent_controller_stops_the_robot_within_three_periods():
    """The station's watchdog: the controller stops after 20 periods; the robot is at rest
    (zero twist) 3 camera periods (and one servo tick) after the last command."""
    loop = Lockstep(builtin_suite("roll"), "roll_090")
    for _ in range(20):
        loop.station_step()
        loop.controller_step()
        loop.k += 1
    moving = loop.robot()
    assert np.linalg.norm(moving.V) > 0.0 and not moving.stopped
    for _ in range(6):  # the station alone
        loop.station_step()
        loop.k += 1
    robot = loop.robot()
    assert "no command on VSDRAKE_TWIST_COMMAND" in robot.stopped
    assert np.all(robot.V == 0.0)
    gap = command_gap_s(robot)
    assert 3 * loop.T <= gap <= 3 * loop.T + 0.02, gap
    assert robot.stop_t - robot.last_command_t == pytest.approx(3 * loop.T, abs=0.005)


def test_the_controller_commands_zero_when_the_images_stop():
    """The controller's watchdog: after 3 periods without a new image its command is zero
    and its status says halted; it resumes when images come again."""
    loop = Lockstep(builtin_suite("roll"), "roll_090")
    controller = loop.loop.systems["controller"]
    watchdog = loop.loop.systems["watchdog"]

    def V():
        return controller.GetOutputPort("V_WC_C").Eval(controller.GetMyContextFromRoot(loop.cctx))

    for _ in range(10):
        loop.station_step()
        loop.controller_step()
        loop.k += 1
    assert np.linalg.norm(V()) > 0.0
    for _ in range(4):  # the station frozen: no new image
        loop.controller_step()
        loop.k += 1
    state = watchdog.watchdog_state(watchdog.GetMyContextFromRoot(loop.cctx))
    assert state.halted and state.halts == 1
    assert np.all(V() == 0.0)
    loop.station_step()  # the camera again
    loop.controller_step()
    state = watchdog.watchdog_state(watchdog.GetMyContextFromRoot(loop.cctx))
    assert not state.halted and np.linalg.norm(V()) > 0.0


def test_the_served_loop_on_the_images_stream_detects_and_converges(tmp_path):
    """The rendered camera's images as Drake's ``lcmt_image_array`` (200 x 200 px), the discs
    detected in the controller's diagram: the 90-degree roll within the issue's tolerances
    (``vsdrake run --camera rendered`` here: 0.28 mm, 0.020 deg after 11.72 s)."""
    from vsdrake.tasks import load_tasks

    data = json.loads((TASKS_DATA_DIR / "roll.json").read_text())
    data["camera"]["pixel_size"] = 5e-5
    data["tasks"] = [t for t in data["tasks"] if t["name"] == "roll_090"]
    path = tmp_path / "roll_090_px.json"
    path.write_text(json.dumps(data))
    loop = Lockstep(load_tasks(path), "roll_090", RunConfig(camera="rendered"), "images")
    assert loop.loop.systems["detector"] is not None
    assert loop.run() == SETTLED
    err_m, err_deg = loop.final_error()
    assert err_m < 0.005 * 1.0 and err_deg < 0.5
    assert loop.k * loop.T < 20.0


def test_the_served_loop_undistorts_what_the_stations_lens_images():
    import dataclasses

    roll = builtin_suite("roll")
    lensed = dataclasses.replace(roll, camera=dataclasses.replace(
        roll.camera, distortion=np.array([-0.28, 0.09, 0.001, -0.0005, 0.0])))
    loop = Lockstep(lensed, "roll_090", RunConfig(distortion_error=0.1))
    assert "undistortion" in [s.get_name() for s in loop.loop.diagram.GetSystems()]
    assert loop.run() == SETTLED
    err_m, err_deg = loop.final_error()
    distance = float(np.linalg.norm(loop.task.X_OC_desired[:3, 3]))
    assert err_m < 0.005 * distance and err_deg < 0.5
