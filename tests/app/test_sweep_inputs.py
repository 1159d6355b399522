"""``vsdrake sweep``: grid labels unique and exact, repeated grid values refused up front, exit
codes like ``run``'s, ``--overwrite``, ``--out`` checked before work (issue 20, items 9, 14, 18;
issue 16 item 8: ``report`` on a sweep)."""

from __future__ import annotations

import json
import logging
from dataclasses import replace

import pytest

from vsdrake.app.cli import main
from vsdrake.app.sweep import SweepGrid, point_label
from vsdrake.filenames import number_label
from vsdrake.tasks import save_tasks
from vsdrake.tasks.suites import DEFAULT_CAMERA, random_suite


@pytest.fixture
def one_task(tmp_path_factory):
    """One random task on a 1280 x 960 pixel camera (pixel_size 1). Written per test (it
    takes milliseconds): a module fixture would make the module one xdist group
    (tests/conftest.py), its two sweeps of a minute or so on one worker."""
    path = tmp_path_factory.mktemp("tasks") / "one.json"
    save_tasks(random_suite(1, 1, camera=replace(DEFAULT_CAMERA, pixel_size=1.0)), path)
    return path


def sweep(tasks, out, *extra) -> int:
    return main(["sweep", "--tasks", str(tasks), "--out", str(out), "--workers", "0", "-q",
                 "--settle-time", "1", *extra])


# --- item 9: labels ------------------------------------------------------------------------


@pytest.mark.parametrize("option, value", [("--noise-px", "0,0"), ("--noise-px", "0.5,1,0.50"),
                                           ("--methods", "planned,planned"),
                                           ("--focal-error", "0,-0.0"),
                                           ("--principal-point-error", "1,1")])
def test_a_grid_value_given_twice_is_refused_before_work(tmp_path, capsys, one_task, option,
                                                         value):
    out = tmp_path / "sweep"
    argv = ["--noise-px", "0", "--methods", "planned", option, value]
    assert sweep(one_task, out, *argv) == 2
    err = capsys.readouterr().err
    assert f"{option}: " in err and "is given twice" in err
    assert not out.exists()


def test_labels_are_exact_and_distinct():
    assert point_label("planned", 0.5, 0.0, 0.0, True) == "planned_n0.5px_f0_c0"  # as before
    a = point_label("planned", 0.1234561, 0.0, 0.0, True)
    b = point_label("planned", 0.1234562, 0.0, 0.0, True)
    assert a == "planned_n0.1234561px_f0_c0" and a != b
    assert point_label("classical", 1e300, -0.0, 1e-5, False) == "classical_n1e300_f0_c1e-05"
    for x in (0.1234561, 1e-300, 123456789.123, -2.5e-7, 1 / 3):
        assert float(number_label(x)) == x


def test_grid_refuses_repeats_in_code_too():
    with pytest.raises(ValueError, match="--noise: 0.1 is given twice"):
        SweepGrid(["planned"], [0.1, 0.1], noise_in_px=False)


def test_values_that_print_alike_get_their_own_runs(tmp_path, one_task):
    out = tmp_path / "sweep"
    assert sweep(one_task, out, "--methods", "planned", "--noise-px",
                 "0.1234561,0.1234562") == 0
    runs = sorted(p.name for p in (out / "runs").glob("*.json"))
    assert runs == ["planned_n0.1234561px_f0_c0.json", "planned_n0.1234562px_f0_c0.json"]
    md = (out / "sweep.md").read_text()
    assert "| planned | 0.1234561 |" in md and "| planned | 0.1234562 |" in md
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert len({r["results"] for r in rows}) == 2


# --- item 14: exit codes, --overwrite ------------------------------------------------------


def test_a_sweep_whose_tasks_all_end_in_error_exits_1(tmp_path, capsys, one_task):
    out = tmp_path / "sweep"
    assert sweep(one_task, out, "--methods", "planned", "--noise-px", "1000") == 1
    (row,) = json.loads((out / "sweep.json").read_text())["rows"]
    assert row["summary"]["refused"] == 1
    assert "ended with status error" in capsys.readouterr().err
    assert (out / "sweep.png").exists()


def test_noise_beyond_its_bound_is_refused_before_work(tmp_path, capsys, one_task):
    out = tmp_path / "sweep"
    assert sweep(one_task, out, "--noise-px", "0,1e308") == 2
    err = capsys.readouterr().err
    assert "--noise-px must be a number >= 0 and <= 1000 (each value)" in err
    assert "arange" not in err and not out.exists()
    assert sweep(one_task, out, "--noise", "0,1e308") == 2
    assert "--noise 1e+308: larger than the image" in capsys.readouterr().err
    assert not out.exists()


def test_sweep_accepts_the_overwrite_it_suggests(tmp_path, capsys, one_task):
    out = tmp_path / "sweep"
    grid = ["--methods", "planned", "--noise-px", "0"]
    assert sweep(one_task, out, *grid) == 0
    capsys.readouterr()
    assert sweep(one_task, out, *grid) == 2
    assert "--overwrite to start afresh" in capsys.readouterr().err
    assert sweep(one_task, out, *grid, "--overwrite") == 0
    assert sweep(one_task, out, *grid, "--overwrite", "--resume") == 2
    assert "exclude each other" in capsys.readouterr().err


# --- item 18: --out ------------------------------------------------------------------------


def test_an_out_that_is_a_file_is_refused_naming_the_option(tmp_path, capsys, one_task):
    f = tmp_path / "afile"
    f.write_text("mine")
    assert sweep(one_task, f, "--noise-px", "0") == 2
    err = capsys.readouterr().err
    assert f"--out {f}: is a file; give a directory" in err
    assert f.read_text() == "mine"


# --- issue 16 item 8: report on a sweep ----------------------------------------------------


def test_report_on_a_sweep_directory_groups_its_points(tmp_path, caplog, one_task):
    out = tmp_path / "sweep"
    assert sweep(one_task, out, "--noise-px", "0,0.5") == 0
    with caplog.at_level(logging.WARNING):
        assert main(["report", str(out), "--out", str(tmp_path / "rep")]) == 0
    assert "duplicate" not in caplog.text
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## 1. noise_px=0.0" in md and "## 2. noise_px=0.5" in md
    assert md.count("| planned | 1 |") == 2 and md.count("| classical | 1 |") == 2
