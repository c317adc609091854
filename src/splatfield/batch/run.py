"""A batch from start to end: plan the tasks, skip those the manifest says are done, run the rest, record each.

The library twin of ``splatfield batch``::

    from splatfield.batch import run_batch
    result = run_batch(my_op, ["scenes/"], "out/", extension=".spz", engine="ray")
    assert not result.failed
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .engines import Op, run_tasks
from .manifest import ManifestWriter, Record, read_manifest
from .parts import assemble, split_task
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
        record = done.get(task.key)
        finished = record is not None and record.done and record.output == task.output and \
            os.path.exists(task.output)
        (skip if finished else run).append(task)
    return run, skip


@dataclass
class _Scene:
    """A split scene on its way: the parts not finished yet, the first failure, the seconds spent."""

    task: Task
    parts: list[Task]
    remaining: set[str]
    error: str | None = None
    seconds: float = 0.0


def _assembled(scene: _Scene, write_options: dict | None) -> Record:
    """The scene's record once its parts are done: assembled into the output, or failed with a part's error."""
    start = time.perf_counter()
    if scene.error is None:
        try:
            assemble([p.output for p in scene.parts], scene.task.output, write_options)
        except Exception as e:  # noqa: BLE001  (recorded like any task's failure)
            scene.error = f"assembling the parts: {' '.join(str(e).split()) or type(e).__name__}"
    seconds = round(scene.seconds + time.perf_counter() - start, 3)
    if scene.error is not None:
        return Record(scene.task.key, scene.task.output, "failed", scene.error, seconds, 0)
    return Record(scene.task.key, scene.task.output, "done", None, seconds, os.path.getsize(scene.task.output))


def run_batch(op: Op, inputs: Sequence[str | os.PathLike], out_dir: str | os.PathLike,
              extension: str | None = None, engine: str = "local", workers: int | None = None,
              address: str | None = None, split: int | None = None,
              on_start: Callable[[int, int], None] | None = None,
              on_record: Callable[[Record], None] | None = None) -> BatchResult:
    """Run ``op(input, output)`` on every scene of ``inputs`` (files, folders, globs), outputs under
    ``out_dir`` (see :mod:`splatfield.batch.plan`), recorded in ``out_dir/manifest.jsonl``.

    Args:
        op: a picklable callable writing one output (see :mod:`splatfield.batch.engines`).
        extension: the outputs' extension (None keeps the inputs').
        engine, workers, address: see :func:`~splatfield.batch.engines.run_tasks`.
        split: for an operation that works on parts (``op.splits``), scenes of more splats than this run as
            parts of this many, assembled in order (see :mod:`splatfield.batch.parts`); None: never split.
        on_start: called once with (scenes to run, scenes skipped).
        on_record: called with each scene's record as it finishes.

    A task whose op raises is recorded as failed and the others go on; rerunning the same batch skips the
    tasks recorded done whose outputs exist (parts of a split scene included), and retries the failed ones.
    """
    tasks = plan(inputs, out_dir, extension)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    to_run, skipped = pending_tasks(tasks, out_dir)
    if on_start is not None:
        on_start(len(to_run), len(skipped))
    result = BatchResult(skipped=skipped)
    scenes: dict[str, _Scene] = {}
    queue: list[Task] = []
    for task in to_run:
        parts = split_task(task, out_dir, split) if split and getattr(op, "splits", False) else []
        if not parts:
            queue.append(task)
            continue
        waiting, _ = pending_tasks(parts, out_dir)
        scenes[task.input] = _Scene(task, parts, {p.key for p in waiting})
        queue.extend(waiting)
    write_options = getattr(op, "write_options", None)

    def finished(record: Record) -> None:
        manifest.append(record)
        result.records.append(record)
        if on_record is not None:
            on_record(record)

    with ManifestWriter(out_dir) as manifest:
        for scene in [s for s in scenes.values() if not s.remaining]:  # every part done in an earlier run
            finished(_assembled(scene, write_options))
        for record in run_tasks(op, queue, engine, workers, address):
            scene = scenes.get(record.input.rsplit("#", 1)[0]) if "#" in record.input else None
            if scene is None or record.input not in scene.remaining:
                finished(record)
                continue
            manifest.append(record)  # a part: recorded, so that a rerun keeps it
            scene.remaining.discard(record.input)
            scene.seconds += record.seconds
            if not record.done and scene.error is None:
                scene.error = f"part {record.input.rsplit('#', 1)[1]}: {record.error}"
            if not scene.remaining:
                finished(_assembled(scene, write_options))
    return result


__all__ = ["BatchResult", "pending_tasks", "run_batch"]
