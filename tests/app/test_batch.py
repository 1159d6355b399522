"""Tests of vsdrake.app.executors: determinism, streaming, errors, killed workers, resume."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.support.fakes import (
    CALLS,
    assert_same_results,
    fake_suite,
    fake_task,
    result_lines,
)
from vsdrake.app.executors import process_pool, run_suite
from vsdrake.app.stream import read_stream, stream_path
from vsdrake.setup.config import RunConfig, with_overrides
from vsdrake.tasks import load_tasks, save_tasks
from vsdrake.tasks.suites import random_suite

SHORT = with_overrides(RunConfig(), settle_time_s=2.0)

def test_stream_path():
    assert stream_path("a/r.json") == Path("a/r.jsonl")
    assert stream_path("r") == Path("r.jsonl")
    assert stream_path("r.out") == Path("r.out.jsonl")


@pytest.mark.filterwarnings("ignore:Port .* is already in use")  # the scheduler's HTTP server
def test_same_results_serial_process_pool_and_dask(tmp_path):
    """workers=1, workers=2 and a Dask LocalCluster give the same numbers, in task order."""
    if os.environ.get("CI"):  # CI installs vsdrake[dask]: a missing extra is a CI failure
        import distributed
    else:
        distributed = pytest.importorskip("distributed")
    suite = random_suite(4, 11)
    r1 = run_suite(suite, SHORT, tmp_path / "w1.json", workers=1)
    r2 = run_suite(suite, SHORT, tmp_path / "w2.json", workers=2)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        rd = run_suite(suite, SHORT, tmp_path / "dask.json", scheduler=cluster.scheduler_address)
    assert [r["name"] for r in r1] == list(suite.names)
    assert all(r["status"] != "error" for r in r1), [r.get("message") for r in r1]
    assert "final_position_error_m" in r1[0] and "task_rotation_deg" in r1[0]
    assert_same_results(r1, r2)
    assert_same_results(r1, rd)
    for name in ("w1", "w2", "dask"):
        final = json.loads((tmp_path / f"{name}.json").read_text())["results"]
        assert final == {"w1": r1, "w2": r2, "dask": rd}[name]
        streamed = read_stream(tmp_path / f"{name}.jsonl")
        assert [streamed[n] for n in suite.names] == final


def test_stream_is_written_as_results_come(tmp_path):
    suite = fake_suite(3)
    out = tmp_path / "r.json"
    seen = []

    def on_result(done, total, result):
        seen.append((done, total, result["name"], len(result_lines(stream_path(out)))))

    results = run_suite(suite, RunConfig(), out, workers=0, task_fn=fake_task, on_result=on_result,
                        batch=1)  # one task per job (batches: tests/app/test_batched_runs.py)
    # each result is in the stream when it is reported (in the order the run takes them)
    assert [(d, n, k) for d, n, _, k in seen] == [(1, 3, 1), (2, 3, 2), (3, 3, 3)]
    streamed = [json.loads(s) for s in result_lines(stream_path(out))]
    assert [r["name"] for r in streamed] == [name for _, _, name, _ in seen]
    assert sorted(streamed, key=lambda r: r["name"]) == results  # OUT.json: task order
    assert json.loads(out.read_text())["results"] == results


def test_a_task_that_raises_is_recorded_and_the_others_finish(tmp_path):
    suite = fake_suite(4, t1={"raise": True})
    results = run_suite(suite, RunConfig(), tmp_path / "r.json", workers=2, task_fn=fake_task)
    assert [r["status"] for r in results] == ["converged", "error", "converged", "converged"]
    bad = results[1]
    assert bad["message"] == "ValueError: bad task t1" and "executor_error" not in bad
    assert bad["converged"] is False and bad["method"] == "planned"
    assert 0.0 <= bad["task_rotation_deg"] <= 180.0 and bad["task_distance_ratio"] > 0.0
    assert_same_results(
        results, run_suite(suite, RunConfig(), tmp_path / "s.json", workers=0, task_fn=fake_task)
    )


def test_a_killed_worker_is_replaced_and_its_tasks_resubmitted(tmp_path):
    """t2 kills its worker once, while t3 is in flight on the other (t3 signals it by a
    marker file and holds until the pool is torn down): both are resubmitted and succeed."""
    marker, in_flight = tmp_path / "killed", str(tmp_path / "t3_in_flight")
    suite = fake_suite(6, t2={"kill_once": str(marker), "wait_for": in_flight},
                       t3={"hold_once": in_flight})
    results = run_suite(suite, RunConfig(), tmp_path / "r.json", workers=2, task_fn=fake_task,
                        batch=1)  # one task per job: t2 and t3 on different workers
    assert marker.exists() and Path(in_flight).exists()
    assert [r["status"] for r in results] == ["converged"] * 6
    assert_same_results(  # the suites differ in t2's extra, so in t2's fingerprint
        results,
        run_suite(fake_suite(6), RunConfig(), tmp_path / "s.json", workers=0, task_fn=fake_task),
        ignore=("wall_time_s", "fingerprint"),
    )


def test_a_task_killing_its_worker_twice_is_the_only_error(tmp_path):
    """t1 kills its worker while t0 runs: both are resubmitted, each alone, so only t1
    (which kills its worker again) is recorded as an error."""
    in_flight = str(tmp_path / "t0_in_flight")
    suite = fake_suite(5, t0={"hold_once": in_flight}, t1={"kill": True, "wait_for": in_flight})
    results = run_suite(suite, RunConfig(), tmp_path / "r.json", workers=2, task_fn=fake_task,
                        batch=1)  # one task per job: t0 and t1 on different workers
    assert [r["status"] for r in results] == ["converged", "error"] + ["converged"] * 3
    assert results[1]["executor_error"] is True
    assert "worker process died" in results[1]["message"]
    assert "BrokenProcessPool" in results[1]["message"]


def test_a_worker_spawned_for_a_later_job_is_watched_by_the_pool(tmp_path, monkeypatch):
    """The race behind the flaky test above: ``ProcessPoolExecutor.submit`` wakes the pool's
    manager thread before it spawns the job's worker, so the manager could go back to waiting
    without that worker's sentinel, and its death went unseen while t0 held the other worker
    (300 s). Here the spawn waits until the manager has taken the wake-up (what a loaded
    machine does by chance): the kill must still break the pool at once."""
    from concurrent.futures import wait
    from concurrent.futures.process import BrokenProcessPool

    from tests.support.fakes import wait_for_file
    from vsdrake.app.executors import call_task
    from vsdrake.app.timeouts import kill_workers

    held, killed = tmp_path / "t0_in_flight", tmp_path / "t1_killed"
    suite = fake_suite(2, t0={"hold_once": str(held)},
                       t1={"kill_once": str(killed), "wait_for": str(held)})
    pool = process_pool(2)
    spawn = type(pool)._spawn_process

    def late_spawn(self):
        wakeup = self._executor_manager_thread_wakeup
        while self._executor_manager_thread is not None and wakeup._reader.poll():
            time.sleep(0.001)  # the manager thread has not taken the wake-up yet
        time.sleep(0.05)  # ... and is back in its wait
        spawn(self)

    monkeypatch.setattr(type(pool), "_spawn_process", late_spawn)
    try:
        f0 = pool.submit(call_task, fake_task, suite, suite.tasks[0], RunConfig())
        wait_for_file(str(held), "t0 in flight")  # the manager waits on t0's worker only
        f1 = pool.submit(call_task, fake_task, suite, suite.tasks[1], RunConfig())
        wait_for_file(str(killed), "t1 killing its worker")
        done, _ = wait([f0, f1], timeout=30.0)  # t0 would hold its worker for 300 s
        assert done == {f0, f1}, "the death of t1's worker went unseen"
        assert all(isinstance(f.exception(), BrokenProcessPool) for f in (f0, f1))
    finally:
        kill_workers(pool)
        pool.shutdown(wait=False, cancel_futures=True)


def test_a_stopped_worker_is_stopped_and_its_task_rerun(tmp_path, caplog):
    """Issue 20, item 19: t1 stops its worker (SIGSTOP, as a hung worker would): once its
    timeout passes, the worker is killed and t1 runs again on a fresh pool; every task
    converges (the run used to wait for ever). One worker: t0 has finished on it (the pool
    is warm, so t1 has no start-up allowance) when t1 starts."""
    marker = tmp_path / "t1_stopped"
    suite = fake_suite(3, t1={"stop_once": str(marker)})
    t = time.monotonic()
    results = run_suite(suite, RunConfig(), tmp_path / "r.json", workers=1, task_fn=fake_task,
                        batch=1, task_timeout=5.0)
    assert [r["status"] for r in results] == ["converged"] * 3
    assert time.monotonic() - t >= 5.0
    stopped = int(marker.read_text())
    assert "(t1) has run for more than its timeout of 5 s" in caplog.text
    stat = Path(f"/proc/{stopped}/stat")
    assert not stat.exists() or stat.read_text().split()[2] == "Z"  # killed (not yet reaped)


def test_job_timeouts():
    from vsdrake.app.timeouts import PRIOR_SPEED, TIMEOUT_FACTOR, TIMEOUT_FLOOR_S, JobClock

    suite = fake_suite(2)
    assert JobClock(suite, RunConfig(), 0).timeout_s((0,)) == float("inf")
    assert JobClock(suite, RunConfig(), 7.0).timeout_s((0, 1)) == 14.0
    auto = JobClock(suite, RunConfig())
    planned = auto._planned((0,))
    assert 0.0 < planned < 3600.0
    assert auto.timeout_s((0,)) == TIMEOUT_FLOOR_S + TIMEOUT_FACTOR * PRIOR_SPEED * planned


def test_an_explicit_timeout_allows_a_fresh_pool_its_start_up():
    """A job sent to a pool on which nothing has finished yet may wait for its worker to
    start (a minute under load): an explicit --task-timeout of a few seconds must not take
    that for a hang."""
    from concurrent.futures import Future

    from vsdrake.app.timeouts import STARTUP_ALLOWANCE_S, JobClock

    clock = JobClock(fake_suite(2), RunConfig(), 5.0)
    first, second, third = Future(), Future(), Future()
    clock.start(first, (0,))
    assert STARTUP_ALLOWANCE_S < clock.wait_s() <= STARTUP_ALLOWANCE_S + 5.0
    first.set_result({})
    clock.finish(first)  # the pool is warm
    clock.start(second, (1,))
    assert clock.wait_s() <= 5.0
    second.set_result({})
    clock.finish(second)
    clock.new_pool()  # a broken pool was replaced
    clock.start(third, (1,))
    assert clock.wait_s() > STARTUP_ALLOWANCE_S


def test_resume_runs_only_what_is_missing(tmp_path):
    suite = fake_suite(5)
    out = tmp_path / "r.json"
    full = run_suite(suite, RunConfig(), tmp_path / "full.json", workers=0, task_fn=fake_task)
    stream = stream_path(out)
    kept = [json.dumps(full[3]), json.dumps(full[0])]
    err = dict(full[1], status="error", message="executor failed: x", executor_error=True)
    stream.write_text("\n".join([*kept, json.dumps(err), '{"name": "t4", "sta']))  # cut line
    CALLS.clear()
    results = run_suite(suite, RunConfig(), out, workers=0, task_fn=fake_task, resume=True)
    assert sorted(CALLS) == ["t1", "t2", "t4"]  # t1: its executor error counts as missing
    assert results == full
    after = result_lines(stream)
    assert after[:2] == kept and len(after) == 4 + 3
    assert json.loads(out.read_text())["results"] == full
    CALLS.clear()
    assert run_suite(suite, RunConfig(), out, workers=0, task_fn=fake_task, resume=True) == full
    assert CALLS == []


def test_resume_keeps_task_errors_and_reruns_another_method(tmp_path):
    suite = fake_suite(2, t0={"raise": True})
    out = tmp_path / "r.json"
    first = run_suite(suite, RunConfig(), out, workers=0, task_fn=fake_task)
    CALLS.clear()
    assert run_suite(suite, RunConfig(), out, workers=0, task_fn=fake_task, resume=True) == first
    assert CALLS == []
    plans = []
    classical = run_suite(suite, RunConfig(method="classical"), out, workers=0,
                          task_fn=fake_task, resume=True, on_start=lambda n, p: plans.append(p))
    assert CALLS == ["t0", "t1"] and [r["method"] for r in classical] == ["classical"] * 2
    assert set(plans[0].rerun.values()) == {"settings differ: method"}
    # --overwrite starts the stream afresh
    run_suite(fake_suite(2), RunConfig(), out, workers=0, task_fn=fake_task, overwrite=True)
    assert [json.loads(s)["status"] for s in result_lines(stream_path(out))] == ["converged"] * 2


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="workers"):
        run_suite(fake_suite(1), RunConfig(), tmp_path / "r.json", workers=-1)
    with pytest.raises(ValueError, match="max_in_flight"):
        run_suite(fake_suite(1), RunConfig(), tmp_path / "r.json", max_in_flight=0)


# --- the real command, killed --------------------------------------------------------------


def _children(pid: int) -> list[int]:
    found = []
    for f in Path(f"/proc/{pid}/task").glob("*/children"):
        with contextlib.suppress(OSError):
            found += [int(c) for c in f.read_text().split()]
    return found


def _is_pool_worker(pid: int) -> bool:
    try:
        return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _start_run(tasks: Path, out: Path, *extra: str) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "vsdrake.app.cli",
        "run",
        "--tasks",
        str(tasks),
        "--out",
        str(out),
        "--workers",
        "2",
        "-q",
        "--batch",  # one task per job: the results stream one by one
        "1",
        *extra,
    ]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_first_line(proc: subprocess.Popen, stream: Path) -> list[str]:
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None:
        if stream.exists() and result_lines(stream):
            return stream.read_text().splitlines()
        time.sleep(0.01)
    pytest.fail(f"no result streamed (rc={proc.poll()})")


@pytest.fixture
def task_file(tmp_path) -> Path:
    """Ten seeded random tasks in a file. Written per test (it takes milliseconds): a module
    fixture would put the five tests of a killed ``vsdrake run`` that use it into one xdist
    group (tests/conftest.py), about a third of the suite's wall time on one worker."""
    path = tmp_path / "random10.json"
    save_tasks(random_suite(10, 21), path)
    return path


def test_cli_run_survives_a_killed_worker(tmp_path, task_file):
    out = tmp_path / "r.json"
    proc = _start_run(task_file, out)
    try:
        _wait_for_first_line(proc, stream_path(out))
        workers = [p for p in _children(proc.pid) if _is_pool_worker(p)]
        assert workers, "no pool worker found"
        before = result_lines(stream_path(out))
        os.kill(workers[0], signal.SIGKILL)
        _, stderr = proc.communicate(timeout=180)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    assert len(before) < 10, "the run ended before the kill"
    assert "a worker process died" in stderr
    after = result_lines(stream_path(out))
    assert after[: len(before)] == before  # nothing finished is lost or rewritten
    final = json.loads(out.read_text())["results"]
    assert [r["name"] for r in final] == list(load_tasks(task_file).names)
    assert all(r["status"] != "error" for r in final), [r["message"] for r in final]


def _alive(pid: int) -> bool:
    """Running (a zombie waiting for a reaper counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def _wait_gone(pids: list[int], timeout: float = 30.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(map(_alive, pids)):
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def _workers_of(proc: subprocess.Popen, n: int = 2) -> list[int]:
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        workers = [p for p in _children(proc.pid) if _is_pool_worker(p)]
        if len(workers) >= n:
            return workers
        time.sleep(0.02)
    pytest.fail("no pool workers found")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_exit_when_the_main_process_dies(tmp_path, task_file, sig):
    """kill -9 (or SIGTERM) of `vsdrake run`: its worker processes do not run on."""
    out = tmp_path / "r.json"
    proc = _start_run(task_file, out)
    workers: list[int] = []
    try:
        _wait_for_first_line(proc, stream_path(out))
        workers = _workers_of(proc)
        os.kill(proc.pid, sig)
        rc = proc.wait(timeout=60)
        left = _wait_gone(workers)
    finally:
        proc.kill()
        for pid in workers:  # if the test fails: no orphans left behind
            if _alive(pid):
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
    assert not left, f"worker processes {left} outlived their parent"
    if sig == signal.SIGTERM:
        assert rc == 130 and "interrupted" in proc.stderr.read()
    assert 1 <= len(result_lines(stream_path(out))) < 10  # the finished results are kept


def test_cli_run_killed_then_resumed(tmp_path, task_file):
    out = tmp_path / "r.json"
    proc = _start_run(task_file, out)
    try:
        _wait_for_first_line(proc, stream_path(out))
        kids = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        left = _wait_gone(kids)
        for pid in left:  # (only if the test is about to fail: leave no orphans)
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        assert not left, f"{left} outlived their parent"  # workers, resource tracker
    finally:
        proc.kill()
    before = result_lines(stream_path(out))
    assert 1 <= len(before) < 10 and not out.exists()
    resumed = _start_run(task_file, out, "--resume")
    stdout, stderr = resumed.communicate(timeout=180)
    assert resumed.returncode == 0, stderr
    done_before = {json.loads(s)["name"] for s in before if s.endswith("}")}
    assert f"resume: reusing {len(done_before)} result(s)" in stderr
    after = result_lines(stream_path(out))
    assert after[: len(before)] == before
    assert len(after) == len(before) + 10 - len(done_before)  # only the missing ones ran
    final = json.loads(out.read_text())["results"]
    assert [r["name"] for r in final] == list(load_tasks(task_file).names)
    assert all(r["status"] != "error" for r in final)


def test_a_second_run_on_the_same_out_is_refused_while_the_first_runs(tmp_path, task_file):
    """Two `vsdrake run` with the same --out: the second exits 2 at once, the first finishes
    with every result (the stream holds exactly its lines, none cut)."""
    out = tmp_path / "r.json"
    slow = ("--image-tolerance", "1e-300")  # no early stop: the first run holds the lock longer
    first = _start_run(task_file, out, *slow)
    seconds = []
    try:
        _wait_for_first_line(first, stream_path(out))
        seconds = [_start_run(task_file, out, *extra, *slow)
                   for extra in ((), ("--resume",), ("--overwrite",))]
        for second in seconds:
            _, err = second.communicate(timeout=120)
            assert second.returncode == 2, err
            assert "another vsdrake run is writing" in err
        assert first.poll() is None, "the first run ended before the others were refused"
        _, stderr = first.communicate(timeout=180)
    finally:
        for p in (first, *seconds):
            p.kill()
    assert first.returncode == 0, stderr
    streamed = [json.loads(s) for s in result_lines(stream_path(out))]
    assert sorted(r["name"] for r in streamed) == sorted(load_tasks(task_file).names)
    assert json.loads(out.read_text())["results"] == [
        {r["name"]: r for r in streamed}[n] for n in load_tasks(task_file).names
    ]
