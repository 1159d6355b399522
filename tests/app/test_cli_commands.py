"""Commands and options a user runs that no other test runs: the README's Quick start,
--policy paper, --depth-mode constant, --on-leave-image continue, vsdrake bench."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.support.figures import check_png_figure
from vsdrake.app.cli import main
from vsdrake.tasks import random_suite, save_tasks
from vsdrake.tasks.builtin import builtin_suite

ROOT = Path(__file__).resolve().parents[2]


def _one(tmp_path, suite_name: str, task_name: str) -> str:
    suite = builtin_suite(suite_name)
    path = tmp_path / f"{task_name}.json"
    save_tasks(type(suite)(suite.camera, suite.points_O, (suite.task(task_name),)), path)
    return str(path)


def _results(out: Path) -> list[dict]:
    return json.loads(out.read_text())["results"]


def test_quick_start_main_command(quick_start):
    """The README's main command, as written (run once per session: tests/conftest.py):
    each task's figures are in --plots, decoded as figures with curves."""
    assert [r["name"] for r in quick_start.results] == ["paper_sim1", "paper_sim2"]
    assert all(r["status"] == "converged" for r in quick_start.results), [
        r["message"] for r in quick_start.results]
    for r in quick_start.results:
        assert len(r["plot_files"]) == 4
        for f in r["plot_files"]:
            assert Path(f).parent == quick_start.figures
            check_png_figure(Path(f))


def test_policy_paper_takes_the_papers_rule(tmp_path):
    """A random task whose largest-margin path is the helix (margin 418 px) while the paper's
    rule takes its mirrored variant (182 px): --policy paper plans the paper's choice."""
    suite = random_suite(11, 5)
    tasks = tmp_path / "one.json"
    save_tasks(type(suite)(suite.camera, suite.points_O, (suite.task("random_s5_0010"),)), tasks)
    tasks = str(tasks)
    chosen = {}
    for policy in ("margin", "paper"):
        out = tmp_path / f"{policy}.json"
        assert main(["run", "--tasks", tasks, "--out", str(out), "--policy", policy,
                     "--workers", "0", "--settle-time", "2"]) == 0
        (r,) = _results(out)
        assert r["status"] == "converged", r["message"]
        chosen[policy] = r["plan_variant"]
    assert chosen == {"margin": "screw", "paper": "mirrored"}


def test_depth_mode_constant(tmp_path):
    """Constant depths (the distance guess times the desired depth ratios) still converge on
    an orbit, but keep the guess's error, which the plane observer (the default) removes."""
    tasks = _one(tmp_path, "canonical", "orbit_x_45")
    res = {}
    for mode in ("plane", "constant"):
        out = tmp_path / f"{mode}.json"
        assert main(["run", "--tasks", tasks, "--out", str(out), "--depth-mode", mode,
                     "--distance-guess", "2.0", "--workers", "0", "--settle-time", "4"]) == 0
        (res[mode],) = _results(out)
        assert res[mode]["depth_mode"] == mode and res[mode]["status"] == "converged"
    assert res["plane"]["final_depth_estimate_error"] < 1e-2
    assert res["constant"]["final_depth_estimate_error"] > 0.5
    assert res["constant"]["max_tracking_error"] > 2 * res["plane"]["max_tracking_error"]


def test_on_leave_image_continue(tmp_path):
    """A classical run that loses the image: stopped there by default, run on (and flagged
    left_image) with --on-leave-image continue. (Per-point depths: with the plane law's
    least-squares estimate this roll backs the camera away until a point is behind it.)"""
    tasks = _one(tmp_path, "roll", "roll_180")
    res = {}
    for policy in ("stop", "continue"):
        out = tmp_path / f"{policy}.json"
        main(["run", "--tasks", tasks, "--out", str(out), "--method", "classical",
              "--gain", "20", "--max-linear-speed", "100", "--max-angular-speed", "100",
              "--on-leave-image", policy, "--workers", "0", "--settle-time", "2",
              "--depth-mode", "point"])
        (res[policy],) = _results(out)
    assert res["stop"]["status"] == "target_lost" and "left the" in res["stop"]["message"]
    assert res["continue"]["left_image"] is True and "left the" not in res["continue"]["message"]
    assert res["continue"]["sim_time_s"] > res["stop"]["sim_time_s"]


def test_bench_command(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--out", str(out), "--repeats", "1", "--sim-time", "0.4",
                 "--samples", "20", "--batch-sizes", "1,10", "--suite-tasks", "2",
                 "--workers", "0", "--render-frames", "3"]) == 0
    result = json.loads(out.read_text())
    for method in ("planned", "classical"):  # batched figures: tests/test_bench_batch.py
        one, ten = result["batched_loops"][method]["1"], result["batched_loops"][method]["10"]
        assert one["drake_us_per_task_step"] > 0 and one["numpy_us_per_task_step"] > 0
        assert ten["drake_us_per_task_step"] > 0 and ten["numpy_us_per_task_step"] > 0
    suite = result["suite_end_to_end"]
    assert suite["tasks"] == 2 and suite["wall_time_s"] > 0
    assert suite["waste_ratio"] >= 1.0 and suite["task_frames_needed"] > 0
    keys = [k for k, v in result.items() if isinstance(v, dict) and "drake_us_per_step" in v]
    assert sorted(keys) == sorted(f"{m}_{p}" for m in ("planned", "classical")
                                  for p in ("python_kinematics", "cxx_kinematics"))
    for k in keys:
        r = result[k]
        assert r["drake_us_per_step"] > 0 and r["numpy_us_per_step"] > 0
        assert r["ratio_drake_over_numpy"] == pytest.approx(
            r["drake_us_per_step"] / r["numpy_us_per_step"], rel=1.0)  # medians of ratios
    assert result["planner_ms_per_plan"]["samples"] == 20
    render = result["render_camera"]  # 3 frames (the default 60 are for the figure itself)
    assert "unavailable" in render or (render["frames"] == 3
                                       and render["render_detect_ms_median"] > 0)
    if "unavailable" not in render:  # the AprilTag camera at 1280 x 960, found in every frame
        tag = result["render_tag_camera"]
        assert tag["frames"] == tag["visible_frames"] == 3 and tag["resolution"] == [1280, 960]
    assert f"wrote {out}" in capsys.readouterr().out
