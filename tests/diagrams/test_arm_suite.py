"""The built-in arm suite on the arm plant: convergence, joint limits, same path as free-flying.

Each task of ``builtin_suite("arm")`` is simulated once on both camera plants (:func:`_runs`,
cached in the process) and its two tests read the records. The two tests of a task share an
``xdist_group`` of their own, so under ``-n 2 --dist loadgroup`` the six tasks' simulations
(most of this module's time; the arm's differential IK is the slow part) are spread over the
workers instead of running one after the other in a module fixture on one worker.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import PortDataType
from vsdrake.diagrams.arm_metrics import (
    JOINT_METRIC_KEYS,
    camera_path_difference,
    record_joint_metrics,
)
from vsdrake.diagrams.arm_plant import make_arm_camera_plant
from vsdrake.diagrams.camera_plants import make_free_flying_camera

from tests.support.figures import check_png_figure
from vsdrake.app.outputs import RunOutputs
from vsdrake.app.run import run_task
from vsdrake.geometry.se3 import rotation_angle_between
from vsdrake.setup.config import RunConfig
from vsdrake.setup.prepare import build_loop, prepare_task
from vsdrake.sim.metrics import compute_metrics
from vsdrake.sim.simulate import simulate
from vsdrake.tasks import Task, TaskSuite
from vsdrake.tasks.arm_suite import ARM_TARGET_X_WO
from vsdrake.tasks.builtin import builtin_suite

SUITE = builtin_suite("arm")
#: Bounds on the free-flying vs arm camera path difference. Measured (drake 1.51, default
#: controller), worst task: max 0.56 mm, RMS 0.19 mm, 0.14 deg.
PATH_MAX_MM, PATH_RMS_MM, PATH_ROTATION_DEG = 2.0, 1.0, 0.3


def _ports(diagram) -> tuple[list, list]:
    def desc(port):
        size = port.size() if port.get_data_type() == PortDataType.kVectorValued else None
        return port.get_name(), port.get_data_type(), size

    inputs = [desc(diagram.get_input_port(i)) for i in range(diagram.num_input_ports())]
    outputs = [desc(diagram.get_output_port(i)) for i in range(diagram.num_output_ports())]
    return inputs, outputs


def test_arm_and_free_plants_expose_the_same_ports():
    X_WC = ARM_TARGET_X_WO @ SUITE.tasks[0].X_OC_initial
    free_in, free_out = _ports(make_free_flying_camera(X_WC))
    arm_in, arm_out = _ports(make_arm_camera_plant(X_WC))
    assert arm_in == free_in == [("V_WC_C", PortDataType.kVectorValued, 6)]
    assert arm_out[: len(free_out)] == free_out  # X_WC (abstract), X_WC_vector (7)
    assert [p[0] for p in free_out] == ["X_WC", "X_WC_vector"]
    # the arm adds only its joint signals, which the loops log as plant_q / plant_v
    assert arm_out[len(free_out) :] == [
        ("q", PortDataType.kVectorValued, 6),
        ("v", PortDataType.kVectorValued, 6),
    ]


def test_arm_suite_is_in_front_of_the_robot():
    assert len(SUITE.tasks) == 6
    assert {"arm_sim1_scaled", "arm_roll_180"} <= {t.name for t in SUITE.tasks}
    for task in SUITE.tasks:
        np.testing.assert_array_equal(task.X_WO, ARM_TARGET_X_WO)
        for X_OC in (task.X_OC_initial, task.X_OC_desired):
            p_W = (ARM_TARGET_X_WO @ X_OC)[:3, 3]
            assert p_W[0] > 0.05 and p_W[2] > ARM_TARGET_X_WO[2, 3]  # in front, above target
            assert np.linalg.norm(p_W) < 0.85  # inside the arm's reach
    roll = SUITE.task("arm_roll_180")
    assert rotation_angle_between(roll.X_OC_initial[:3, :3], roll.X_OC_desired[:3, :3]) == (
        pytest.approx(np.pi)
    )


_RUNS: dict[str, dict] = {}


def _runs(name: str) -> dict:
    """``{"free": record, "arm": record}``: task ``name`` of the arm suite on both plants,
    simulated on first use and kept for the other test of the task (read, do not change)."""
    if name not in _RUNS:
        task = SUITE.task(name)
        _RUNS[name] = {
            plant: simulate(build_loop(prepare_task(SUITE, task, RunConfig(plant=plant))))
            for plant in ("free", "arm")
        }
    return _RUNS[name]


#: One parameter per task, the two tests of a task in one xdist group (they share its runs).
TASK_PARAMS = [
    pytest.param(t.name, id=t.name, marks=pytest.mark.xdist_group(f"arm_suite_{t.name}"))
    for t in SUITE.tasks
]


@pytest.mark.parametrize("name", TASK_PARAMS)
def test_planned_method_converges_on_the_arm_within_joint_limits(name):
    arm = _runs(name)["arm"]
    r = compute_metrics(arm)
    assert r.status == "converged", r.message
    assert r.metrics.final_position_error_m < 1e-3 and r.metrics.final_rotation_error_deg < 0.1
    assert not r.metrics.left_image and not r.metrics.behind_camera
    joints = record_joint_metrics(arm)
    assert joints["joint_limits_respected"]
    assert joints["joint_limit_margin_rad"] > 0.1  # measured >= 0.27 rad (the 180 deg roll)
    assert joints["peak_joint_speed_ratio"] < 0.5  # measured <= 0.26 of the URDF's pi rad/s


@pytest.mark.parametrize("name", TASK_PARAMS)
def test_free_and_arm_runs_follow_the_same_camera_path(name):
    free, arm = _runs(name)["free"], _runs(name)["arm"]
    assert compute_metrics(free).status == "converged"
    diff = camera_path_difference(free, arm)
    # both runs last the plan's duration at least (the comparison covers the whole motion)
    assert diff["path_compared_s"] >= free.info.plan_duration_s
    assert diff["path_max_distance_mm"] < PATH_MAX_MM
    assert diff["path_rms_distance_mm"] < PATH_RMS_MM
    assert diff["path_max_rotation_deg"] < PATH_ROTATION_DEG


def test_run_task_on_the_arm_reports_joint_metrics_and_plots_the_joints(tmp_path):
    """`run --plant arm --plots DIR` (RunOutputs.plots): the joint metrics, and the joints
    figure among the run's figures."""
    r = run_task(SUITE, "arm_z_translation", RunConfig(plant="arm"),
                 RunOutputs(plots=str(tmp_path))).to_json()
    assert r["status"] == "converged", r["message"]
    joints = tmp_path / "arm_z_translation_planned_joints.png"
    assert str(joints) in r["plot_files"] and len(r["plot_files"]) == 5
    check_png_figure(joints)
    assert set(JOINT_METRIC_KEYS) <= set(r)
    assert len(r["joint_limit_margins_rad"]) == len(r["peak_joint_speeds_radps"]) == 6
    assert r["peak_joint_speed_radps"] == pytest.approx(max(r["peak_joint_speeds_radps"]))
    free = run_task(SUITE, "arm_z_translation", RunConfig(plant="free")).to_json()
    assert not set(JOINT_METRIC_KEYS) & set(free)


def test_unreachable_task_is_reported_not_raised():
    far = SUITE.task("arm_z_translation")
    X_WO = np.array(ARM_TARGET_X_WO)
    X_WO[0, 3] = 3.0  # 3 m in front of the base: out of reach
    suite = TaskSuite(
        SUITE.camera,
        SUITE.points_O,
        (Task("too_far", far.X_OC_initial, far.X_OC_desired, X_WO=X_WO),),
    )
    r = run_task(suite, "too_far", RunConfig(plant="arm")).to_json()
    assert r["status"] == "error" and not r["converged"]
    assert r["message"].startswith("ArmRefusal: task 'too_far': refused before moving: reach: "
                                   "the arm cannot reach the initial camera pose")
    assert r["refusal"]["kind"] == "reach"


def test_default_target_placement_keeps_the_planned_path_in_reach():
    """Without ``X_WO`` the target is placed so that the arm reaches the *planned* path: for
    the paper's Simulation 1 scaled by 0.2 a placement checked on the straight path only let
    the helix run through the shoulder singularity (target lost at t = 11 s)."""
    paper = builtin_suite("paper")
    sim1 = paper.task("paper_sim1")
    scaled = []
    for X in (sim1.X_OC_initial, sim1.X_OC_desired):
        X = np.array(X)
        X[:3, 3] *= 0.2
        scaled.append(X)
    suite = TaskSuite(paper.camera, 0.2 * paper.points_O, (Task("sim1_x0.2", *scaled),))
    r = run_task(suite, "sim1_x0.2", RunConfig(plant="arm")).to_json()
    assert r["status"] == "converged", r["message"]
    assert r["joint_limits_respected"]
