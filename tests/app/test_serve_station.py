"""``vsdrake station`` and ``vsdrake serve`` as two real processes on UDP multicast LCM
(issue 18): a short task end to end, and ``kill -9`` of the controller mid-task."""

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

#: Real-time processes with watchdogs of a few camera periods: one pair at a time, on one
#: pytest-xdist worker (-n 2 --dist loadgroup), the other worker's tests beside them.
pytestmark = pytest.mark.xdist_group("lcm_udp_processes")


def _lcm_url() -> str:
    """Drake's default LCM URL (``vsdrake.app.serve.DEFAULT_LCM_URL``) with a port of this
    pytest-xdist worker's own (7668 + N for worker ``gwN``; 7667 run serially): two workers'
    processes never share a socket. (Each test's channels have their own prefix too.)"""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    port = 7668 + int(worker[2:]) if worker.startswith("gw") else 7667
    return f"udpm://239.255.76.67:{port}?ttl=0"


URL = _lcm_url()
#: Every process of these tests ends within this (a loaded machine: generous) [s].
BOUND_S = 240.0


def _tasks_file(tmp_path: Path, names: list[str]) -> Path:
    from vsdrake.tasks.builtin import TASKS_DATA_DIR

    data = json.loads((Path(TASKS_DATA_DIR) / "roll.json").read_text())
    by_name = {t["name"]: t for t in data["tasks"]}
    data["tasks"] = [by_name[name] for name in names]  # in the order given
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(data))
    return path


def _start(command: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "vsdrake.app.cli", command, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _prefix() -> str:
    return "T" + uuid.uuid4().hex[:8].upper() + "_"  # these processes' channels only


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=BOUND_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        pytest.fail(f"{proc.args[3]} did not end within {BOUND_S} s:\n{out}")
    return proc.returncode, out


def test_station_and_serve_run_a_task_to_the_goal(tmp_path):
    tasks, out, prefix = _tasks_file(tmp_path, ["roll_090"]), tmp_path / "results.json", _prefix()
    common = ["--tasks", str(tasks), "--lcm", URL, "--channel-prefix", prefix, "--wait", "60"]
    # a loaded machine (2 cores, many agents) may hold a process up for a few periods: the
    # watchdog's own test is below
    station = _start("station", *common, "--out", str(out), "--watchdog-periods", "25")
    serve = _start("serve", *common)
    rc_serve, log_serve = _finish(serve)
    rc_station, log_station = _finish(station)
    assert rc_serve == 0 and rc_station == 0, log_serve + log_station
    [r] = json.loads(out.read_text())["results"]
    assert r["name"] == "roll_090" and r["status"] == "converged", r["message"]
    assert r["final_position_error_m"] < 0.005 * 1.0 and r["final_rotation_error_deg"] < 0.5
    assert r["lcm_stream"] == "features" and r["commands_clamped"] == 0
    assert r["latency_samples"] > 50 and r["commands_received"] >= r["latency_samples"]
    assert 0.0 <= r["latency_ms_median"] <= r["latency_ms_max"] < 1000.0
    assert np.asarray(r["X_OC_final"]).shape == (4, 4)


def test_killing_the_controller_stops_the_robot_with_its_command_gap(tmp_path):
    tasks, out, prefix = _tasks_file(tmp_path, ["roll_180"]), tmp_path / "results.json", _prefix()
    common = ["--tasks", str(tasks), "--lcm", URL, "--channel-prefix", prefix, "--wait", "60"]
    lcm = DrakeLcm(URL)
    commands = []
    lcm.Subscribe(prefix + "TWIST_COMMAND", commands.append)
    station = _start("station", *common, "--out", str(out))
    serve = _start("serve", *common)
    try:
        deadline = time.monotonic() + BOUND_S
        while len(commands) < 25:  # one second of servoing at 25 Hz
            assert time.monotonic() < deadline, "serve never commanded the robot"
            assert serve.poll() is None, serve.communicate()[0]
            lcm.HandleSubscriptions(50)
        os.kill(serve.pid, signal.SIGKILL)
    finally:
        if serve.poll() is None:
            serve.kill()
        serve.communicate()
    rc, log = _finish(station)
    assert rc == 1, log  # a task stopped
    [r] = json.loads(out.read_text())["results"]
    assert r["status"] == "stopped", r
    assert f"no command on {prefix}TWIST_COMMAND" in r["message"]
    # the target: at rest within 0.2 s of the last command at 25 Hz
    assert 0.12 - 1e-6 <= r["command_gap_s"] <= 0.2, r["command_gap_s"]


def test_a_stop_request_stops_the_task_and_the_session_goes_on(tmp_path):
    """A message on the stop channel stops the robot at once; the station ends that task
    ``stopped``, serve ends it too and runs the next task. (The long task, roll_150, is the
    one stopped: the session's remaining time is then the short roll_090, in real time.)"""
    from drake import lcmt_drake_signal

    names = ["roll_150", "roll_090"]
    tasks, out, prefix = _tasks_file(tmp_path, names), tmp_path / "results.json", _prefix()
    common = ["--tasks", str(tasks), "--lcm", URL, "--channel-prefix", prefix, "--wait", "60"]
    lcm = DrakeLcm(URL)
    commands = []
    lcm.Subscribe(prefix + "TWIST_COMMAND", commands.append)
    station = _start("station", *common, "--out", str(out), "--watchdog-periods", "25")
    serve = _start("serve", *common)
    deadline = time.monotonic() + BOUND_S
    while len(commands) < 25:
        assert time.monotonic() < deadline, "serve never commanded the robot"
        assert serve.poll() is None, serve.communicate()[0]
        lcm.HandleSubscriptions(50)
    stop = lcmt_drake_signal()
    stop.dim, stop.coord, stop.val, stop.timestamp = 1, ["stop"], [1.0], int(time.time() * 1e6)
    lcm.Publish(prefix + "STOP", stop.encode())
    rc_serve, log_serve = _finish(serve)
    rc_station, log_station = _finish(station)
    assert rc_serve == 1 and rc_station == 1, log_serve + log_station  # a task stopped
    first, second = json.loads(out.read_text())["results"]
    assert first["name"] == "roll_150" and first["status"] == "stopped", first
    assert f"stop requested on {prefix}STOP" in first["message"]
    assert first["command_gap_s"] >= 0.0
    assert second["name"] == "roll_090" and second["status"] == "converged", second["message"]
    assert "roll_150: stopped (the station stopped the robot)" in log_serve, log_serve


def test_sigterm_ends_both_processes_with_the_robot_at_rest(tmp_path):
    """SIGTERM to serve mid-task: its final zero command, the task ended ``stopped`` at the
    station; then SIGTERM to the station (waiting for the next task): it ends, its results
    kept."""
    names = ["roll_090", "roll_150"]
    tasks, out, prefix = _tasks_file(tmp_path, names), tmp_path / "results.json", _prefix()
    common = ["--tasks", str(tasks), "--lcm", URL, "--channel-prefix", prefix, "--wait", "60"]
    lcm = DrakeLcm(URL)
    commands = []
    lcm.Subscribe(prefix + "TWIST_COMMAND", commands.append)
    station = _start("station", *common, "--out", str(out), "--watchdog-periods", "25")
    serve = _start("serve", *common)
    deadline = time.monotonic() + BOUND_S
    while len(commands) < 25:
        assert time.monotonic() < deadline, "serve never commanded the robot"
        assert serve.poll() is None, serve.communicate()[0]
        lcm.HandleSubscriptions(50)
    serve.send_signal(signal.SIGTERM)
    rc_serve, log_serve = _finish(serve)
    assert rc_serve != 0, log_serve
    while lcm.HandleSubscriptions(0):
        pass
    from drake import lcmt_drake_signal

    from vsdrake.systems.lcm_messages import decode_twist

    _, V_last, _ = decode_twist(lcmt_drake_signal.decode(commands[-1]))
    assert np.all(V_last == 0.0)  # the final command
    station.send_signal(signal.SIGTERM)
    rc_station, log_station = _finish(station)
    assert rc_station != 0, log_station
    [first] = json.loads(out.read_text())["results"]
    assert first["name"] == "roll_090" and first["status"] == "stopped", first
    assert "interrupted" in first["message"]
