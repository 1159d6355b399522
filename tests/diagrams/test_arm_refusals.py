"""Refusing, before anything moves, what the arm cannot do: reach, joint limits, singularity
and collision, each naming the pose or the path sample and why; and the candidate paths tried
before refusing."""

from __future__ import annotations

import time

import numpy as np
import pytest
from vsdrake.diagrams.arm_feasibility import (
    ArmModel,
    ArmRefusal,
    ArmScene,
    check_arm_task,
    check_camera_path,
    check_camera_pose,
)
from vsdrake.diagrams.arm_model import ArmConfig

from vsdrake.app.run import run_task
from vsdrake.geometry.se3 import pose, rotation_x, rotation_z
from vsdrake.setup.config import RunConfig
from vsdrake.setup.prepare import prepare_task
from vsdrake.tasks import Task, TaskSuite
from vsdrake.tasks.arm_spec import ArmSpec
from vsdrake.tasks.arm_suite import ARM_TARGET_X_WO
from vsdrake.tasks.builtin import builtin_suite
from vsdrake.tasks.suites import square_target

DOWN = rotation_x(np.pi)  # camera looking down (-z_W)
SUITE = builtin_suite("arm")


@pytest.fixture(scope="module")
def arm6():
    return ArmModel(ArmConfig())


def test_an_unreachable_pose_is_refused_for_reach(arm6):
    with pytest.raises(
        ArmRefusal,
        match=r"reach: the arm cannot reach the desired camera pose "
        r"\(camera at p_W = \[1\.200, 0\.100, 0\.350\] m\): best IK residual",
    ):
        check_arm_task(arm6, pose(DOWN, [0.45, 0.1, 0.35]), pose(DOWN, [1.2, 0.1, 0.35]))


def test_a_path_beyond_the_reach_is_refused_at_the_workspace_boundary(arm6):
    """Stretching out to 1 m: the arm reaches about 0.85 m at this height; on the way the
    stretched elbow becomes singular, and the path is refused there or, at the latest, at
    the first sample out of reach."""
    path = [pose(DOWN, [x, 0.1, 0.35]) for x in np.linspace(0.4, 1.0, 25)]
    report = check_camera_path(arm6, path)
    f = report.failure
    assert f is not None and f.kind in ("singularity", "reach")
    assert 0.8 < f.details["p_WC"][0] < 0.86
    assert f"path between samples {f.index - 1} and {f.index} of 25" in f.message
    assert np.all(report.sample <= f.index - 1 + f.fraction)  # the samples before passed
    far = check_camera_path(arm6, path, q_start=None).failure
    assert far.index == f.index


def test_a_roll_beyond_the_last_joint_range_is_refused_for_its_joint_limit(arm6):
    """Two turns about the optical axis: the last joint (+-2 pi) stops the arm."""
    path = [pose(DOWN @ rotation_z(np.deg2rad(a)), [0.45, 0.1, 0.35]) for a in range(0, 730, 10)]
    f = check_camera_path(arm6, path).failure
    assert f is not None and f.kind == "joint_limit"
    assert f.details["joints"] == ["wrist_3_joint"]
    assert "within its joint limits: wrist_3_joint at its upper limit 6.283 rad" in f.message
    assert f"and {f.index} of 73" in f.message or f"path sample {f.index} of 73" in f.message


def test_a_path_through_the_wrist_singularity_is_refused_for_singularity(arm6):
    """From wrist_2 at +0.4 rad to -0.4 rad the wrist passes its singularity (wrist_2 = 0,
    wrist_1 and wrist_3 axes aligned), although every pose of the path is reachable."""
    q = check_camera_pose(arm6, pose(DOWN, [0.45, 0.1, 0.35]))
    qa = q.copy()
    qa[4] = 0.4
    path = []
    for q5 in np.linspace(0.4, -0.4, 21):  # camera poses of the wrist turning through 0
        q[4] = q5
        path.append(arm6.camera_pose(q))
    for X in path:
        check_camera_pose(arm6, X)  # each pose alone is reachable
    report = check_camera_path(arm6, path, q_start=qa)
    f = report.failure
    assert f is not None and f.kind == "singularity", f
    assert "manipulability sigma_min(J)" in f.message and "< 0.005" in f.message
    assert f.details["manipulability"] < 0.005 <= report.manipulability[0]


def test_a_path_into_the_table_is_refused_for_collision(arm6):
    path = [pose(DOWN, [0.45, 0.1, z]) for z in np.linspace(0.3, 0.005, 20)]
    f = check_camera_path(arm6, path).failure
    assert f is not None and f.kind == "collision"
    assert "camera_housing and table collide" in f.message
    assert path[f.index][2, 3] < 0.03  # near the table, not before


def test_adjacent_links_are_filtered_and_the_home_posture_is_clear(arm6):
    home = arm6.camera_pose(arm6.q_home)
    report = check_camera_path(arm6, [home], q_start=arm6.q_home)
    assert report.ok and report.clearance[0] >= 0.005
    pair = arm6.closest_pair(arm6.q_home, 1.0)
    names = {pair[1].split("::")[-1].rsplit("_", 1)[0], pair[2].split("::")[-1].rsplit("_", 1)[0]}
    assert names not in ({"upper_arm_link", "forearm_link"}, {"shoulder_link", "upper_arm_link"})


def test_the_target_board_and_its_riser_are_obstacles():
    scene = ArmScene(ARM_TARGET_X_WO, SUITE.points_O)
    arm = ArmModel(ArmConfig(), scene)
    above = ARM_TARGET_X_WO[:3, 3] + [0.0, 0.0, 0.003]  # 3 mm above the board's centre
    path = [pose(DOWN, [0.5, 0.0, z]) for z in np.linspace(0.35, above[2], 15)]
    f = check_camera_path(arm, path).failure
    assert f is not None and f.kind == "collision" and "target_board" in f.message


def _scene_names(arm: ArmModel) -> set[str]:
    inspector = arm.scene_graph.model_inspector()
    return {
        inspector.GetName(g)
        for g in arm.plant.GetCollisionGeometriesForBody(arm.plant.world_body())
    }


def test_a_target_above_the_table_stands_on_a_riser():
    on_riser = ArmModel(ArmConfig(), ArmScene(ARM_TARGET_X_WO, SUITE.points_O))  # 0.1 m high
    assert _scene_names(on_riser) == {"table", "target_board", "target_riser"}
    X_WO = np.array(ARM_TARGET_X_WO)
    X_WO[2, 3] = 0.0
    on_table = ArmModel(ArmConfig(), ArmScene(X_WO, SUITE.points_O))
    assert _scene_names(on_table) == {"table", "target_board"}


def _suite_with(name, X_OC_initial, X_OC_desired, X_WO, points_O=None):
    return TaskSuite(
        SUITE.camera,
        SUITE.points_O if points_O is None else points_O,
        (Task(name, X_OC_initial, X_OC_desired, X_WO=X_WO),),
    )


def test_run_refuses_an_unreachable_goal_before_moving(monkeypatch):
    """The goal 0.9 m above the target (1.1 m from the base) is out of reach, the start is
    not: before, the run simulated the plan and ended not_converged, the arm stuck."""
    import vsdrake.app.run as run

    task = SUITE.task("arm_z_translation")
    X_d = np.array(task.X_OC_initial)
    X_d[2, 3] = -0.9  # camera 0.9 m from the target along its normal
    suite = _suite_with("far_goal", task.X_OC_initial, X_d, ARM_TARGET_X_WO)
    simulated, simulate = [], run._simulated
    monkeypatch.setattr(run, "_simulated", lambda *a: simulated.append(a) or simulate(*a))
    cpu_s = time.process_time()
    r = run_task(suite, "far_goal", RunConfig(plant="arm")).to_json()
    cpu_s = time.process_time() - cpu_s
    assert r["status"] == "error" and not r["converged"]
    assert r["message"].startswith(
        "ArmRefusal: task 'far_goal': refused before moving: reach: "
        "the arm cannot reach the desired camera pose"
    )
    assert r["refusal"]["kind"] == "reach" and r["refusal"]["where"] == "desired camera pose"
    assert simulated == []  # nothing was simulated
    # ... and the refusal is quick. CPU time, not r["wall_time_s"]: the wall time of a loaded
    # machine (two pytest-xdist workers, other jobs) reached 35 s for the same work
    assert cpu_s < 30.0


def test_set_up_refuses_a_goal_that_drives_the_arm_into_the_table():
    """A 2 cm target standing upright on the table, its centre 3 cm high, the goal a frontal
    view from 0.15 m: the flange behind the camera would pass through the table (the
    simulation has no contact: before, the run simply converged)."""
    R_WO = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # z_O = x_W
    X_WO = pose(R_WO, [0.6, 0.0, 0.03])
    X_OC_i = pose(rotation_x(np.pi / 4), rotation_x(np.pi / 4) @ [0.0, 0.0, -0.2])
    X_OC_d = pose(np.eye(3), [0.0, 0.0, -0.15])
    suite = _suite_with("low_goal", X_OC_i, X_OC_d, X_WO, square_target(0.02))
    with pytest.raises(ArmRefusal) as info:
        prepare_task(suite, suite.tasks[0], RunConfig(plant="arm"))
    err = info.value
    assert err.kind == "collision" and err.on_path
    assert str(err).startswith("task 'low_goal': refused before moving: collision: ")
    assert "and table collide at path" in str(err)
    # the same goal 0.15 m higher up is fine
    X_WO_high = pose(R_WO, [0.6, 0.0, 0.18])
    suite = _suite_with("high_goal", X_OC_i, X_OC_d, X_WO_high, square_target(0.02))
    prepared = prepare_task(suite, suite.tasks[0], RunConfig(plant="arm"))
    path = prepared.arm_path
    assert path is not None and path.families is None  # the planned path
    assert path.plan is prepared.plan


def test_another_candidate_path_is_taken_when_the_planned_one_fails():
    """The Panda's last joint cannot roll the camera 180 deg the planned way (its range is
    +-166 deg): the set-up takes the candidate that rolls the other way round."""
    config = RunConfig(plant="arm", arm=ArmSpec("panda"))
    prepared = prepare_task(SUITE, SUITE.task("arm_roll_180"), config)
    path = prepared.arm_path
    assert path.label != "planned (screw)" and path.policy == "analytic"
    assert path.families == ("long",)
    assert prepared.plan is path.plan and prepared.plan.variant == "long"  # the loop's plan


def test_refusal_lists_every_candidate_path_tried():
    config = RunConfig(plant="arm", arm=ArmSpec("panda"))
    with pytest.raises(ArmRefusal) as info:
        prepare_task(SUITE, SUITE.task("arm_sim1_scaled"), config)
    err = info.value
    tried = [c["path"] for c in err.details["candidates"]]
    assert len(tried) >= 2 and tried[0].startswith("planned")
    assert all(f"path '{p}'" in str(err) for p in tried)
    assert err.kind == "joint_limit" and "panda_joint7" in str(err)


def test_a_rendered_run_is_checked_on_the_path_it_will_plan():
    """With the rendered camera the plan keeps a larger image margin (the discs' radius) and
    for the scaled Simulation 1 it is the optimised path, which passes the shoulder
    singularity (the wrist over the base axis). The set-up checked the pinhole camera's plan
    (the 'long' family) instead and let the run start: target lost at t = 8.1 s."""
    import dataclasses

    def with_pixels(camera, size):
        return None if camera is None else dataclasses.replace(camera, pixel_size=size)

    task = dataclasses.replace(
        SUITE.task("arm_sim1_scaled"),
        camera=with_pixels(SUITE.task("arm_sim1_scaled").camera, 1.25e-5),
    )
    suite = dataclasses.replace(SUITE, camera=with_pixels(SUITE.camera, 1.0), tasks=(task,))
    pinhole = prepare_task(suite, task, RunConfig(plant="arm"))
    assert pinhole.arm_path.label == "planned (long)"
    with pytest.raises(ArmRefusal) as info:
        prepare_task(suite, task, RunConfig(plant="arm", camera="rendered"))
    assert info.value.kind == "singularity"
    assert "path 'planned (optimized)'" in str(info.value)


def test_a_link_hiding_a_disc_is_refused_for_occlusion_with_the_sight_check():
    """The camera at 0.5 m in front of the base, looking back at a target behind the base:
    the shoulder stands between them. With the rendered camera's sight check the pose is
    refused for occlusion, naming the link and the point; the pinhole camera sees through."""
    from vsdrake.diagrams.arm_description import ArmChecks

    X_WO = pose(np.column_stack([[0, 1.0, 0], [0, 0, -1.0], [-1.0, 0, 0]]), [-0.3, 0.0, 0.2])
    z_C, x_C = np.array([-1.0, 0, 0]), np.array([0, -1.0, 0])
    X_WC = pose(np.column_stack([x_C, np.cross(z_C, x_C), z_C]), [0.5, 0.0, 0.22])
    scene = ArmScene(X_WO, square_target(0.06))
    sight = ArmModel(ArmConfig(checks=ArmChecks(sight_radius_m=0.01)), scene)
    f = check_camera_path(sight, [X_WC]).failure
    assert f is not None and f.kind == "occlusion"
    assert "shoulder_link" in f.message and "hides target point" in f.message
    assert 0.3 < f.details["depth_m"] < 0.6  # at the base, 0.5 m in front of the camera
    assert check_camera_path(ArmModel(ArmConfig(), scene), [X_WC]).ok
