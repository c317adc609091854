"""A batch from start to end: plan the tasks, skip those the manifest says are done, run the rest, record each.

The library twin of ``splatfield batch``::

    from splatfield.batch import run_batch
    result = run_batch(my_op, ["scenes/"], "out/", extension=".spz", engine="ray")
    assert not result.failed
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .engines import Op, run_tasks
from .manifest import ManifestWriter, Record, read_manifest
from .plan import Task, plan


@dataclass
class BatchResult:
    """What a batch did: the records of the tasks it ran (in finishing order) and the tasks it skipped."""

    records: list[Record] = field(default_factory=list)
    skipped: list[Task] = field(default_factory=list)

    @property
    def failed(self) -> list[Record]:
        return [r for r in self.records if not r.done]


def pending_tasks(tasks: Sequence[Task], out_dir: str | os.PathLike) -> tuple[list[Task], list[Task]]:
    """(to run, to skip): a task is skipped when the manifest records it done and its output still exists."""
    done = read_manifest(out_dir)
    run, skip = [], []
    for task in tasks:
        record = done.get(task.input)
        finished = record is not None and record.done and record.output == task.output and \
            os.path.exists(task.output)
        (skip if finished else run).append(task)
    return run, skip


def run_batch(op: Op, inputs: Sequence[str | os.PathLike], out_dir: str | os.PathLike,
              extension: str | None = None, engine: str = "local", workers: int | None = None,
              address: str | None = None, on_start: Callable[[int, int], None] | None = None,
              on_record: Callable[[Record], None] | None = None) -> BatchResult:
    """Run ``op(input, output)`` on every scene of ``inputs`` (files, folders, globs), outputs under
    ``out_dir`` (see :mod:`splatfield.batch.plan`), recorded in ``out_dir/manifest.jsonl``.

    Args:
        op: a picklable callable writing one output (see :mod:`splatfield.batch.engines`).
        extension: the outputs' extension (None keeps the inputs').
        engine, workers, address: see :func:`~splatfield.batch.engines.run_tasks`.
        on_start: called once with (tasks to run, tasks skipped).
        on_record: called with each record as its task finishes.

    A task whose op raises is recorded as failed and the others go on; rerunning the same batch skips the
    tasks recorded done whose outputs exist, and retries the failed ones.
    """
    tasks = plan(inputs, out_dir, extension)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    to_run, skipped = pending_tasks(tasks, out_dir)
    if on_start is not None:
        on_start(len(to_run), len(skipped))
    result = BatchResult(skipped=skipped)
    with ManifestWriter(out_dir) as manifest:
        for record in run_tasks(op, to_run, engine, workers, address):
            manifest.append(record)
            result.records.append(record)
            if on_record is not None:
                on_record(record)
    return result


__all__ = ["BatchResult", "pending_tasks", "run_batch"]
