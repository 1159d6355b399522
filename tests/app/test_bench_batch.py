"""The batched figures of `vsdrake bench` (vsdrake.app.bench_batch): medians, ratios,
unavailable loops reported as such, the M = 1 hooks measuring the single-task loops."""

from __future__ import annotations

import pytest

import vsdrake.app.bench_batch as bench_batch
from vsdrake.app.bench_batch import (
    batched_loop_figures,
    format_batched,
)


class Costs:
    """Scripted loop costs: ``values[(kind, method, M)]`` popped per call; M >= 100 for numpy
    is not implemented."""

    def __init__(self, values):
        self.values, self.calls = {k: list(v) for k, v in values.items()}, []

    def cost(self, kind):
        def f(method, M, *, t_end):
            self.calls.append((kind, method, M, t_end))
            if kind == "numpy" and M >= 100:
                raise NotImplementedError("no batched numpy loop")
            return self.values[(kind, method, M)].pop(0)
        return f


def test_figures_are_interleaved_medians_with_median_ratios_and_unavailable_loops():
    c = Costs({("drake", "planned", 1): [5e-4, 3e-4, 4e-4],
               ("numpy", "planned", 1): [2e-4, 1e-4, 4e-4],
               ("drake", "planned", 100): [2e-5, 1e-5, 3e-5]})
    out = batched_loop_figures((1, 100), ("planned",), repeats=3, t_end=2.0,
                               drake_cost=c.cost("drake"), numpy_cost=c.cost("numpy"))
    one, hundred = out["planned"]["1"], out["planned"]["100"]
    assert one["drake_us_per_task_step"] == pytest.approx(400.0)
    assert one["numpy_us_per_task_step"] == pytest.approx(200.0)
    assert one["ratio_drake_over_numpy"] == pytest.approx(2.5)  # median of 2.5, 3, 1
    assert hundred["drake_us_per_task_step"] == pytest.approx(20.0)
    assert hundred["numpy_unavailable"] == "no batched numpy loop"
    assert "numpy_us_per_task_step" not in hundred and "ratio_drake_over_numpy" not in hundred
    assert c.calls[:2] == [("drake", "planned", 1, 2.0), ("numpy", "planned", 1, 2.0)]
    assert c.calls.count(("numpy", "planned", 100, 2.0)) == 1  # not asked again
    text = "\n".join(format_batched(out, None))
    assert "-: no batched numpy loop" in text and "2.50" in text


def test_the_hooks_measure_batches_of_the_paper_task(monkeypatch):
    """Each hook simulates one loop of M copies of the paper task for t_end seconds and
    returns the measured wall time over its task-steps (no claim about which is faster:
    wall-clock comparisons fail on a loaded machine)."""
    import vsdrake.sim.baseline as baseline
    import vsdrake.sim.simulate as simulate

    for method in ("planned", "classical"):
        loop = bench_batch._batch_loop(method, 3, bench_batch.BENCH_TASK)
        assert loop.method == method and loop.num_tasks == 3
        assert all(sc.name == "paper_sim1" for sc in loop.scenarios)
    seen = {}
    real_batch, real_numpy = simulate.simulate_batch, baseline.numpy_loop_for

    def spy_batch(loop, options):
        records = real_batch(loop, options)
        seen["drake"] = (loop.num_tasks, options.max_time_s, records)
        return records

    def spy_numpy(loop, options):
        base = real_numpy(loop, options)
        seen["numpy"] = (loop.num_tasks, options.max_time_s, base)
        return base

    monkeypatch.setattr(simulate, "simulate_batch", spy_batch)
    monkeypatch.setattr(baseline, "numpy_loop_for", spy_numpy)
    cost = bench_batch.batched_drake_loop_cost("planned", 2, t_end=0.3)
    M, t_end, records = seen["drake"]
    assert (M, t_end, len(records)) == (2, 0.3, 2)
    steps = [len(r.t) for r in records]
    assert steps == [steps[0]] * 2 and steps[0] == pytest.approx(0.3 / 0.04 + 1, abs=1)
    assert cost == sum(r.info.wall_time_s for r in records) / sum(steps)
    cost = bench_batch.batched_numpy_loop_cost("classical", 2, t_end=0.3)
    M, t_end, base = seen["numpy"]
    assert (M, t_end) == (2, 0.3) and base.task_steps == 2 * steps[0]
    assert cost == base.wall_time_s / base.task_steps > 0.0


@pytest.mark.parametrize("bad", [["--batch-sizes", "0,10"], ["--batch-sizes", "1,x"],
                                 ["--batch-sizes", "2.5"], ["--suite-tasks", "-1"]])
def test_bench_refuses_bad_batch_sizes_and_suite_tasks(tmp_path, capsys, bad):
    from vsdrake.app.cli import main

    out = tmp_path / "b.json"
    assert main(["bench", "--out", str(out), *bad]) == 2
    assert bad[0] in capsys.readouterr().err and not out.exists()


def test_the_suite_figure_counts_its_task_frames_without_touching_results(tmp_path):
    """The counted job functions give the results of the plain ones and write their batches'
    task-frames beside them; the suite figure reports the same run's waste ratio."""
    from vsdrake.app.run import run_tasks
    from vsdrake.setup.config import RunConfig
    from vsdrake.tasks.suites import random_suite

    suite, config = random_suite(3, 0), RunConfig(method="planned")

    def entries(results):
        return [{k: v for k, v in r.to_json().items() if "wall" not in k} for r in results]

    counted = bench_batch.counted_batch(str(tmp_path), suite, suite.tasks, config)
    assert entries(counted) == entries(run_tasks(suite, suite.tasks, config))
    assert not any("frames" in k or "waste" in k for r in entries(counted) for k in r)
    (batch,) = bench_batch.read_segments(tmp_path)
    assert batch.names == tuple(suite.names) and batch.segment_tasks == (3,)
    assert batch.segment_frames == (max(batch.needed_frames),)
    one = bench_batch.counted_task(str(tmp_path), suite, suite.tasks[0], config)
    assert entries([one]) == entries(counted[:1])
    assert len(bench_batch.read_segments(tmp_path)) == 2

    figure = bench_batch.suite_wall_time(3, 0)
    assert figure["tasks"] == 3 and figure["converged"] + figure["errors"] <= 3
    assert figure["simulated_batches"] >= 1 and figure["compactions"] >= 0
    assert figure["task_frames_stepped"] >= figure["task_frames_needed"] > 0
    assert figure["waste_ratio"] == pytest.approx(
        figure["task_frames_stepped"] / figure["task_frames_needed"])
    assert figure["waste_ratio"] >= 1.0
    assert figure["waste_ratio_without_compaction"] >= figure["waste_ratio"] - 1e-12
    text = "\n".join(format_batched(None, figure))
    assert f"waste ratio {figure['waste_ratio']:.3f}" in text and "1.0: none" in text


def test_waste_figures_of_recorded_batches():
    from vsdrake.sim.segments import BatchSegments

    batches = [BatchSegments(("a", "b"), (10, 30), (20, 10), (2, 1)),  # compacted once
               BatchSegments(("c",), (5,), (5,), (1,))]
    fig = bench_batch.waste_figures(batches)
    assert fig == {"waste_ratio": pytest.approx(55 / 45), "task_frames_stepped": 55,
                   "task_frames_needed": 45, "simulated_batches": 2, "compactions": 1,
                   "waste_ratio_without_compaction": pytest.approx((2 * 30 + 5) / 45)}
