"""Task-frame counts of batches (vsdrake.sim.segments): what simulate_batch records inside a
recording scope, checked against a hand count of its diagrams, and the waste ratio they give
(1.0 alone, above 1 for a batch of tasks of different durations)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from vsdrake.diagrams.servo_loops import build_planned_ibvs

from vsdrake.control.servo import ControllerConfig
from vsdrake.setup.planning import plan_scenario
from vsdrake.sim.compaction import CompactionRule
from vsdrake.sim.segments import (
    BatchSegments,
    recording_segments,
    report_segments,
    task_frames,
    waste_ratio,
)
from vsdrake.sim.simulate import simulate_batch
from vsdrake.tasks.scenario import scenario_from_task
from vsdrake.tasks.suites import random_suite

SUITE = random_suite(6, seed=5)
#: Compacts as soon as one task of a diagram has ended while at most 3/4 still run.
EAGER = CompactionRule(fraction=0.75, min_ended=1)


def _loop(indices):
    config = ControllerConfig()
    scenarios = [scenario_from_task(SUITE, SUITE.tasks[i]) for i in indices]
    plans, decs = zip(*[plan_scenario(sc, config) for sc in scenarios], strict=True)
    return build_planned_ibvs(scenarios, list(plans), list(decs), config)


def hand_count(needed, rule):
    """The frames and tasks of each diagram of a batch whose tasks need ``needed`` frames,
    by hand: the monitor looks at camera frame f (> the diagram's first frame) and sees the
    tasks that ended up to frame f - 1 (those needing <= f frames); the last diagram stops at
    its last task's end frame."""
    frames, tasks, start, left = [], [], 0, list(needed)
    while True:
        f = start + 1
        while True:
            running = sum(n > f for n in left)
            if running == 0:
                frames.append(max(left) - start)
                tasks.append(len(left))
                return tuple(frames), tuple(tasks)
            if rule is not None and rule.due(len(left), running):
                break
            f += 1
        frames.append(f - start)
        tasks.append(len(left))
        left, start = [n for n in left if n > f], f


@pytest.fixture(scope="module")
def alone():
    """Each task simulated alone: its BatchSegments."""
    with recording_segments() as batches:
        for i in range(len(SUITE.tasks)):
            simulate_batch(_loop([i]))
    return batches


def test_a_task_alone_steps_exactly_the_frames_it_needs(alone):
    assert [b.names for b in alone] == [(t.name,) for t in SUITE.tasks]
    for b in alone:
        assert b.segment_tasks == (1,) and b.segment_frames == b.needed_frames
    assert waste_ratio(alone) == 1.0
    assert waste_ratio(alone[:1]) == 1.0


@pytest.mark.parametrize("rule", [None, EAGER], ids=["no compaction", "eager compaction"])
def test_a_batch_steps_what_its_diagrams_carry_by_hand_count(alone, rule):
    needed = [b.needed_frames[0] for b in alone]
    assert max(needed) > 1.5 * min(needed)  # very different durations
    with recording_segments() as batches:
        records = simulate_batch(_loop(range(len(SUITE.tasks))), compaction=rule)
    (b,) = batches
    assert list(b.needed_frames) == needed == [len(r.t) for r in records]  # batch-independent
    assert (b.segment_frames, b.segment_tasks) == hand_count(needed, rule)
    stepped = sum(f * m for f, m in zip(b.segment_frames, b.segment_tasks, strict=True))
    assert task_frames(batches) == (stepped, sum(needed))
    ratio = waste_ratio(batches)
    assert ratio == pytest.approx(stepped / sum(needed), rel=1e-15)
    whole = len(needed) * max(needed) / sum(needed)  # every task carried to the last frame
    if rule is None:
        assert len(b.segment_frames) == 1 and ratio == pytest.approx(whole) and ratio > 1.2
    else:
        assert len(b.segment_frames) > 1 and 1.0 < ratio < whole


def _fake_segment(t_stop, tasks):
    context = SimpleNamespace(get_time=lambda: t_stop)
    return SimpleNamespace(
        tasks=np.asarray(tasks), simulator=SimpleNamespace(get_context=lambda: context)
    )


def _fake_records(names_frames):
    return [SimpleNamespace(info=SimpleNamespace(name=n), t=np.zeros(k)) for n, k in names_frames]


def test_nothing_is_recorded_outside_a_scope_and_scopes_nest():
    segs = [_fake_segment(0.4, [0, 1, 2]), _fake_segment(0.8, [2])]  # 10 frames, then on
    records = _fake_records([("a", 4), ("b", 7), ("c", 31)])
    report_segments(segs, records, 0.04)  # no scope: a no-op
    with recording_segments() as outer:
        with recording_segments() as inner:
            report_segments(segs, records, 0.04)
        report_segments([_fake_segment(0.4, [0])], records[:1], 0.04)
    assert len(inner) == 1 and len(outer) == 1
    (b,) = inner
    assert b.segment_frames == (10, 21) and b.segment_tasks == (3, 1)  # 31 - 10
    assert task_frames(inner) == (51, 42)
    assert outer[0].segment_frames == (4,) and waste_ratio(outer) == 1.0
    assert BatchSegments.from_json(b.to_json()) == b


def test_a_task_rerun_alone_counts_its_last_run_as_needed():
    failed = BatchSegments(("a", "b"), (5, 9), (9,), (2,))  # both ran 9 frames, then alone
    again = [BatchSegments(("a",), (20,), (20,), (1,)), BatchSegments(("b",), (30,), (30,), (1,))]
    assert task_frames([failed, *again]) == (18 + 50, 50)
    assert waste_ratio([failed, *again]) == pytest.approx(68 / 50)
    copies = BatchSegments(("p", "p"), (10, 10), (10,), (2,))  # copies of one task in a batch
    assert waste_ratio([copies]) == 1.0
    assert np.isnan(waste_ratio([]))
