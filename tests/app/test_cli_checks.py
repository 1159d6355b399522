"""Options, output paths and exit codes of the `vsdrake` commands, checked before work starts."""

from __future__ import annotations

import argparse
import json

import pytest

from vsdrake.app.cli import build_parser, main
from vsdrake.app.options import EXIT_CODES_HELP, NUMERIC_OPTIONS, Bound
from vsdrake.tasks import save_tasks
from vsdrake.tasks.builtin import TASKS_DATA_DIR, builtin_suite

ROLL = str(TASKS_DATA_DIR / "roll.json")


@pytest.fixture
def one_task(tmp_path):
    suite = builtin_suite("roll")
    path = tmp_path / "one.json"
    save_tasks(type(suite)(suite.camera, suite.points_O, suite.tasks[:1]), path)
    return path


def _subparsers(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                yield from _subparsers(sub)


def test_every_numeric_option_of_every_command_has_a_constraint():
    missing = []
    for name, sub in _subparsers(build_parser()):
        for action in sub._actions:
            if action.type in (int, float) and action.option_strings:
                if action.option_strings[-1] not in NUMERIC_OPTIONS:
                    missing.append(f"{name} {action.option_strings[-1]}")
    assert not missing, f"add these to vsdrake.app.options.NUMERIC_OPTIONS: {missing}"


def test_bound():
    b = Bound(lo=0.0, open_lo=True)
    assert b.allows(1e-300) and b.allows(None) and not b.allows(0.0)
    assert not b.allows(float("nan")) and not b.allows(float("inf"))
    assert Bound(lo=1.0, integer=True).allows(3) and not Bound(lo=1.0, integer=True).allows(0)
    b = Bound(lo=-0.5, hi=0.5, open_lo=True, open_hi=True)
    assert b.describe() == "a number > -0.5 and < 0.5"


@pytest.mark.parametrize(
    "bad",
    [["--max-time", "nan"], ["--max-time", "-1"], ["--max-time", "0"], ["--duration", "0"],
     ["--duration", "inf"], ["--seed", "-1"], ["--rate", "nan"], ["--rate", "0"],
     ["--gain", "-1"], ["--gain", "nan"], ["--max-linear-speed", "0"], ["--settle-time", "-1"],
     ["--image-tolerance", "0"], ["--noise", "-0.1"], ["--workers", "-1"],
     ["--focal-error", "0.5"], ["--distance-guess", "inf"], ["--noise-px", "-1"],
     ["--still-frames", "0"], ["--principal-point-error", "0", "nan"],
     ["--converged-rotation-deg", "0"], ["--settle-window", "-2"]],
)
def test_run_refuses_bad_numbers_naming_the_option(tmp_path, capsys, bad):
    out = tmp_path / "r.json"
    assert main(["run", "--tasks", ROLL, "--out", str(out), *bad]) == 2
    err = capsys.readouterr().err
    assert f"{bad[0]} must be" in err and "ControllerConfig" not in err
    assert not out.exists() and not (tmp_path / "r.jsonl").exists()


@pytest.mark.parametrize("argv", [["plan", "--samples", "1"], ["plan", "--gain", "0"]])
def test_plan_refuses_bad_numbers(tmp_path, capsys, argv):
    assert main([*argv, "--tasks", ROLL, "--out", str(tmp_path / "p.json")]) == 2
    assert f"{argv[1]} must be" in capsys.readouterr().err


@pytest.mark.parametrize("grid", [["--noise-px", "0,-0.5"], ["--noise-px", "0,x"],
                                  ["--focal-error", "0,0.7"]])
def test_sweep_refuses_bad_grid_values(tmp_path, capsys, grid):
    """A sweep grid is a comma-separated list: every value is checked before anything runs."""
    out = tmp_path / "sweep"
    argv = ["sweep", "--tasks", ROLL, "--out", str(out), "--noise-px", "0", *grid]
    assert main(argv) == 2
    assert grid[0] in capsys.readouterr().err
    assert not (out / "runs").exists()


def test_bench_and_tasks_refuse_bad_numbers(tmp_path, capsys):
    assert main(["bench", "--repeats", "0", "--out", str(tmp_path / "b.json")]) == 2
    assert "--repeats must be" in capsys.readouterr().err
    assert main(["tasks", "random", "--n", "0", "--out", str(tmp_path / "t.json")]) == 2
    assert "--n must be" in capsys.readouterr().err


@pytest.mark.parametrize("command", [
    ["run", "--tasks", ROLL], ["plan", "--tasks", ROLL], ["tasks", "random", "--n", "2"],
    ["tasks", "builtin", "roll"], ["bench", "--repeats", "1"],
])
def test_out_that_is_a_directory_is_refused_before_work(tmp_path, capsys, command):
    d = tmp_path / "somedir"
    d.mkdir()
    assert main([*command, "--out", str(d)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "is a directory" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["somedir"]  # no DIR.tmp, nothing


@pytest.mark.parametrize("command", ["run", "plan"])
def test_out_equal_to_tasks_is_refused(tmp_path, capsys, one_task, command):
    before = one_task.read_bytes()
    assert main([command, "--tasks", str(one_task), "--out", str(one_task)]) == 2
    assert "--tasks file" in capsys.readouterr().err
    assert one_task.read_bytes() == before


def test_run_output_directories_that_are_files_are_refused(tmp_path, capsys, one_task):
    f = tmp_path / "afile"
    f.write_text("x")
    for option in ("--save-logs", "--plots"):
        assert main(["run", "--tasks", str(one_task), "--out", str(tmp_path / "r.json"),
                     option, str(f)]) == 2
        assert f"{option} {f}: is a file" in capsys.readouterr().err
    assert not (tmp_path / "r.jsonl").exists()


def test_report_out_that_is_a_file_is_refused(tmp_path, capsys):
    results = tmp_path / "r.json"
    results.write_text(json.dumps({"results": [{"name": "a", "status": "converged"}]}))
    assert main(["report", str(results), "--out", str(results)]) == 2
    assert "--out" in capsys.readouterr().err
    assert json.loads(results.read_text())["results"][0]["name"] == "a"


def test_run_out_jsonl_is_refused(tmp_path, capsys, one_task):
    assert main(["run", "--tasks", str(one_task), "--out", str(tmp_path / "x.jsonl")]) == 2
    assert "final JSON" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [one_task]


def test_exit_codes_are_in_every_help(capsys):
    """Every command's -h ends with the task commands' exit codes, but ``detect``, whose
    codes are about photos (its own, from vsdrake.app.detect)."""
    from vsdrake.app.detect import EXIT_CODES_MEANING

    own = {"detect": EXIT_CODES_MEANING}
    for name, sub in _subparsers(build_parser()):
        assert sub.epilog == own.get(name, EXIT_CODES_HELP), name
    with pytest.raises(SystemExit):
        main(["run", "-h"])
    assert "130 interrupted" in " ".join(capsys.readouterr().out.split())


def test_every_task_errored_exits_1(tmp_path):
    # 1000 px of image noise (the largest --noise-px allowed) on a 1280 x 960 image: the
    # views are inconsistent, the task ends with status error and a message, exit code 1
    from dataclasses import replace

    from vsdrake.tasks.suites import DEFAULT_CAMERA, random_suite

    tasks = tmp_path / "t.json"
    save_tasks(random_suite(1, 1, camera=replace(DEFAULT_CAMERA, pixel_size=1.0)), tasks)
    out = tmp_path / "r.json"
    assert main(["run", "--tasks", str(tasks), "--out", str(out), "--noise-px", "1000",
                 "--workers", "0", "-q"]) == 1
    (r,) = json.loads(out.read_text())["results"]
    assert r["status"] == "error" and "inconsistent data" in r["message"]


def test_a_plan_error_exits_1(tmp_path, monkeypatch, capsys):
    import vsdrake.app.cli as cli

    real = cli.plan_task

    def failing(suite, task, config, samples):
        if task.name == "roll_150":
            raise ValueError("no feasible camera path")
        return real(suite, task, config, samples)

    monkeypatch.setattr(cli, "plan_task", failing)
    out = tmp_path / "p.json"
    assert main(["plan", "--tasks", ROLL, "--out", str(out), "--samples", "5"]) == 1
    plans = json.loads(out.read_text())["plans"]
    assert [("error" in p) for p in plans] == [False, True, False, False]
    assert "roll_150: error -" in capsys.readouterr().out
    monkeypatch.setattr(cli, "plan_task", real)
    assert main(["plan", "--tasks", ROLL, "--out", str(out), "--samples", "5"]) == 0


def test_interrupted_run_exits_130(tmp_path, monkeypatch, capsys, one_task):
    import vsdrake.app.executors as executors

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(executors, "run_suite", interrupted)
    assert main(["run", "--tasks", str(one_task), "--out", str(tmp_path / "r.json")]) == 130
    assert "--resume" in capsys.readouterr().err


def test_cli_refuses_a_second_writer_and_keeps_earlier_results(tmp_path, capsys, one_task):
    import fcntl

    out = tmp_path / "r.json"
    stream = tmp_path / "r.jsonl"
    stream.write_text('{"name": "roll_090", "status": "converged"}\n')
    with stream.open("a") as held:
        fcntl.flock(held.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert main(["run", "--tasks", str(one_task), "--out", str(out), "--resume"]) == 2
        assert "another vsdrake run is writing" in capsys.readouterr().err
    assert main(["run", "--tasks", str(one_task), "--out", str(out)]) == 2  # no --resume
    assert "--overwrite" in capsys.readouterr().err
    assert stream.read_text() == '{"name": "roll_090", "status": "converged"}\n'
    assert not out.exists()
