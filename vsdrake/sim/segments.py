"""What the simulation of a batch cost in task-frames, recorded beside its results.

A batch of M tasks runs in one diagram until every task has ended, its running tasks moving
into smaller diagrams as the others end (:mod:`vsdrake.sim.compaction`). An ended task stays
in its diagram, frozen, until that diagram stops: each of the diagram's camera frames costs
one *task-frame* per task it carries, whether that task still runs or not. The *waste ratio*
of a set of batches is

    (sum over every diagram of its frames x the tasks it carries)
    / (sum over every task of the frames it needed until it ended),

1.0 being no waste (every task-frame stepped was needed).

These counts describe how a run was batched, never a task's result (a result does not
depend on its batch), so they are not part of any record or result: a caller that wants them
opens a scope, :func:`recording_segments`, and every
:func:`~vsdrake.sim.simulate.simulate_batch` that runs in it (in this thread of this process)
appends its :class:`BatchSegments` to the scope's list. Outside such a scope nothing is kept.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np

__all__ = ["BatchSegments", "recording_segments", "report_segments", "task_frames", "waste_ratio"]

#: The list of the innermost open :func:`recording_segments` scope (None: no scope).
_SCOPE: ContextVar[list | None] = ContextVar("vsdrake_segment_scope", default=None)


@dataclass(frozen=True)
class BatchSegments:
    """The diagrams one :func:`~vsdrake.sim.simulate.simulate_batch` call ran in.

    Attributes
    ----------
    names : tuple of str
        The batch's tasks, in the loop's order.
    needed_frames : tuple of int
        The camera frames each task needed: its record's samples, from t = 0 to its end
        frame (both included).
    segment_frames : tuple of int
        The camera frames each diagram stepped, in order (a compacted diagram goes on from
        the frame at which the previous one stopped; that frame is counted once).
    segment_tasks : tuple of int
        The tasks each diagram carried.
    """

    names: tuple[str, ...]
    needed_frames: tuple[int, ...]
    segment_frames: tuple[int, ...]
    segment_tasks: tuple[int, ...]

    @property
    def stepped_task_frames(self) -> int:
        """Task-frames stepped: the sum over the diagrams of frames x tasks carried."""
        return int(sum(f * m for f, m in zip(self.segment_frames, self.segment_tasks, strict=True)))

    @property
    def needed_task_frames(self) -> int:
        """Task-frames needed: the sum over the tasks of their frames."""
        return int(sum(self.needed_frames))

    def to_json(self) -> dict:
        """The counts as a JSON-ready dict (the fields, and both sums)."""
        return {
            "names": list(self.names),
            "needed_frames": list(self.needed_frames),
            "segment_frames": list(self.segment_frames),
            "segment_tasks": list(self.segment_tasks),
            "stepped_task_frames": self.stepped_task_frames,
            "needed_task_frames": self.needed_task_frames,
        }

    @classmethod
    def from_json(cls, data: dict) -> BatchSegments:
        """The inverse of :meth:`to_json`."""
        return cls(
            tuple(data["names"]),
            tuple(int(n) for n in data["needed_frames"]),
            tuple(int(f) for f in data["segment_frames"]),
            tuple(int(m) for m in data["segment_tasks"]),
        )


@contextlib.contextmanager
def recording_segments() -> Iterator[list[BatchSegments]]:
    """A scope in which every :func:`~vsdrake.sim.simulate.simulate_batch` records its
    :class:`BatchSegments` (in call order) in the list it yields.

    Yields
    ------
    list of BatchSegments
        Filled as batches run; it stays readable after the scope. A nested scope gets the
        batches run inside it, the outer scope does not.
    """
    batches: list[BatchSegments] = []
    token = _SCOPE.set(batches)
    try:
        yield batches
    finally:
        _SCOPE.reset(token)


def report_segments(segments, records, period_s: float) -> None:
    """Record a batch's diagrams in the open :func:`recording_segments` scope (none: nothing).

    Parameters
    ----------
    segments : sequence
        The diagrams the batch ran in, in order (``tasks``: the batch indices they carry;
        ``simulator``: their simulator, stopped).
    records : sequence of SimulationRecord
        The batch's records, in the loop's order.
    period_s : float
        The camera frame period [s].
    """
    scope = _SCOPE.get()
    if scope is None:
        return
    needed = [int(len(r.t)) for r in records]
    stops = [int(round(seg.simulator.get_context().get_time() / period_s)) for seg in segments]
    starts = [0, *stops[:-1]]
    # a diagram steps the frames from its start up to the one at which it stopped (whose
    # updates the next diagram makes); the last one up to its last task's end frame
    frames = [b - a for a, b in zip(starts[:-1], stops[:-1], strict=True)]
    frames.append(max(needed[m] for m in segments[-1].tasks) - starts[-1])
    scope.append(
        BatchSegments(
            names=tuple(r.info.name for r in records),
            needed_frames=tuple(needed),
            segment_frames=tuple(frames),
            segment_tasks=tuple(int(len(seg.tasks)) for seg in segments),
        )
    )


def task_frames(batches: Iterable[BatchSegments]) -> tuple[int, int]:
    """The task-frames stepped and needed over ``batches``.

    A task simulated more than once (a batch that failed, rerun task by task) counts the
    frames of its last run as needed (tasks are told apart by name across batches; copies
    of one task in one batch all count); every run's frames count as stepped.

    Parameters
    ----------
    batches : iterable of BatchSegments
        The batches of a run.

    Returns
    -------
    stepped : int
        Sum over the diagrams of frames x tasks carried.
    needed : int
        Sum over the tasks of the frames each needed.
    """
    stepped, needed = 0, {}
    for b in batches:
        stepped += b.stepped_task_frames
        mine: dict[str, int] = {}
        for name, frames in zip(b.names, b.needed_frames, strict=True):
            mine[name] = mine.get(name, 0) + frames
        needed.update(mine)
    return stepped, int(sum(needed.values()))


def waste_ratio(batches: Iterable[BatchSegments]) -> float:
    """Task-frames stepped per task-frame needed over ``batches`` (1.0: no waste;
    :func:`task_frames`).

    Parameters
    ----------
    batches : iterable of BatchSegments
        The batches of a run.

    Returns
    -------
    float
        >= 1 for batches recorded by :func:`~vsdrake.sim.simulate.simulate_batch`; NaN
        without any task-frame needed.
    """
    stepped, needed = task_frames(batches)
    return float(stepped / needed) if needed else float(np.nan)
