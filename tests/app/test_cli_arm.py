"""The arm on the command line: the ``--arm*`` options of ``vsdrake run`` (bad ones refused with
exit code 2, the arm in the run's settings and fingerprints) and ``vsdrake tasks arm-random``."""

from __future__ import annotations

from vsdrake.diagrams.arm_model import arm_config_from_spec

from tests.support.arms import URDF
from vsdrake.app.cli import main
from vsdrake.tasks import load_tasks, save_tasks
from vsdrake.tasks.arm_spec import ArmSpec
from vsdrake.tasks.arm_suite import arm_random_suite
from vsdrake.tasks.builtin import builtin_suite


def test_run_refuses_bad_arm_options_with_exit_code_2(tmp_path, capsys):
    tasks = tmp_path / "t.json"
    save_tasks(builtin_suite("arm"), tasks)
    out = str(tmp_path / "r.json")
    base = ["run", "--tasks", str(tasks), "--out", out, "-q", "--workers", "0"]
    assert main(base + ["--plant", "arm", "--arm", "kuka"]) == 2
    assert "unknown arm 'kuka'" in capsys.readouterr().err
    assert main(base + ["--plant", "arm", "--arm-config", "clearance=1"]) == 2
    assert "unknown key 'clearance'" in capsys.readouterr().err
    assert main(base + ["--arm", "panda"]) == 2
    assert "--arm options need --plant arm" in capsys.readouterr().err
    assert main(base + ["--plant", "arm", "--arm-X-FC", "[1, 2]"]) == 2
    assert "--arm-X-FC" in capsys.readouterr().err
    urdf = tmp_path / "one.urdf"
    urdf.write_text(URDF)
    assert (
        main(
            base
            + [
                "--plant",
                "arm",
                "--arm",
                str(urdf),
                "--arm-base-frame",
                "base",
                "--arm-flange-frame",
                "tip",
            ]
        )
        == 2
    )
    assert "no flange frame 'tip'" in capsys.readouterr().err
    assert not (tmp_path / "r.json").exists()


def test_run_refuses_a_urdf_without_speed_limits_before_any_task(tmp_path, capsys):
    """A joint without a velocity limit is refused with exit code 2 when the run starts,
    naming the joint, not once per task as each task's set-up error (exit code 1)."""
    tasks = tmp_path / "t.json"
    save_tasks(builtin_suite("arm"), tasks)
    urdf = tmp_path / "no_speed.urdf"
    urdf.write_text(URDF.replace(' velocity="1"', ""))
    out = tmp_path / "r.json"
    code = main(["run", "--tasks", str(tasks), "--out", str(out), "-q", "--workers", "0",
                 "--plant", "arm", "--arm", str(urdf), "--arm-base-frame", "base",
                 "--arm-flange-frame", "l1"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    assert "gives no velocity limit for joint(s) [0]" in err
    assert "joint_velocity_limits" in err
    assert not out.exists()


def test_tasks_arm_random_writes_the_file(tmp_path, capsys):
    out = tmp_path / "arm.json"
    assert (
        main(
            ["tasks", "arm-random", "--n", "4", "--seed", "5", "--arm", "panda", "--out", str(out)]
        )
        == 0
    )
    suite = load_tasks(out)
    assert len(suite.tasks) == 4 and suite.arm == ArmSpec("panda")
    assert suite == arm_random_suite(4, 5, arm="panda")
    assert (
        main(
            [
                "tasks",
                "arm-random",
                "--n",
                "4",
                "--target-distance-min",
                "0.8",
                "--out",
                str(tmp_path / "bad.json"),
            ]
        )
        == 2
    )
    assert "--target-distance-min" in capsys.readouterr().err


def test_tasks_arm_random_reachable_keeps_the_reachable_tasks_in_order(tmp_path, capsys):
    """``--reachable``: the first N tasks of the seed's sequence that the arm reaches, with
    their names; every one passes the run's reach check and every one left out fails it."""
    from vsdrake.diagrams.arm_feasibility import ArmModel

    from vsdrake.setup.arm import reaches_views

    wide = ["--seed", "7", "--target-azimuth-deg", "180", "--target-distance-max", "0.8"]
    out = tmp_path / "reach.json"
    assert main(["tasks", "arm-random", "--n", "4", *wide, "--reachable", "--out", str(out)]) == 0
    drawn = int(capsys.readouterr().out.split("of ")[-1].split()[0])
    kept = load_tasks(out)
    every = arm_random_suite(drawn, 7, target_azimuth_deg=180.0, target_distance_m=(0.3, 0.8))
    model = ArmModel(arm_config_from_spec(None))
    reached = [t for t in every.tasks if reaches_views(model, t)]
    assert drawn > 4  # seed 7 draws unreachable tasks (0, 1 and 3 among the first four)
    assert kept.tasks == tuple(reached) and kept.meta["reachable"] and kept.meta["drawn"] == drawn
    assert kept.tasks[-1] == every.tasks[-1]  # stops at the N-th reachable task


def test_tasks_arm_random_reachable_refuses_an_unreachable_placement(tmp_path, capsys,
                                                                    monkeypatch):
    import vsdrake.setup.arm as setup_arm

    monkeypatch.setattr(setup_arm, "MAX_DRAWS_PER_TASK", 2)
    out = tmp_path / "far.json"
    far = ["--target-distance-min", "3", "--target-distance-max", "3.5"]
    assert main(["tasks", "arm-random", "--n", "1", *far, "--reachable", "--out", str(out)]) == 2
    assert "--reachable: only 0 of 2 drawn tasks are within the arm's reach" in (
        capsys.readouterr().err)
    assert not out.exists()
