"""Running a batch's tasks: in a local process pool, or as Ray tasks (one per scene), with the same code.

Both engines call :func:`execute` in a fresh worker process with the same number of threads per task, so
they write the same bytes. An operation is any picklable callable ``op(input_path, output_path)`` that
writes the output atomically (every splatfield writer does); it may set ``op.uses_gpu = True`` to ask Ray for
a GPU, ``op.memory_factor`` (bytes of memory per byte of input, default :data:`MEMORY_FACTOR`) and
``op.preload`` (modules the local engine's workers import before they fork). An operation that can work
on part of a scene sets ``op.splits = True`` and takes the range as a third argument,
``op(input_path, part_path, (start, stop))`` (see :mod:`splatfield.batch.parts`).

Records come back in the order tasks finish. An interruption (Ctrl-C) cancels the tasks not yet started;
those already recorded stay recorded.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from .manifest import Record
from .plan import Task

ENGINES = ("local", "ray")
# Ray's per-task memory request: a base for the interpreter and libraries plus a multiple of the input's size
# (a PLY scene in memory as float32 tensors is about its file size; SPZ / compressed files expand ~10x).
BASE_MEMORY = 600 << 20
MEMORY_FACTOR = 4.0

Op = Callable[[str, str], object]


def _describe(error: BaseException) -> str:
    """A failed task's one-line message (library errors as they are; anything else with its type)."""
    from ..errors import SplatfieldError, one_line

    text = one_line(error)
    named_file = isinstance(error, OSError) and error.strerror and error.filename is not None
    if named_file or isinstance(error, SplatfieldError | ValueError) or text == type(error).__name__:
        return text
    return f"{type(error).__name__}: {text}"


def _output_bytes(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size if path.exists() else 0


def set_threads(threads: int) -> None:
    """Use ``threads`` threads for torch and Numba in this (worker) process."""
    os.environ["OMP_NUM_THREADS"] = str(threads)
    import numba
    import torch

    torch.set_num_threads(threads)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def execute(op: Op, task: Task, threads: int) -> Record:
    """Run ``op`` on one task (its output folder created) and say how it went; never raises for the task's
    own failure."""
    set_threads(threads)
    start = time.perf_counter()
    output = Path(task.output)
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
        op(task.input, task.output) if task.part is None else op(task.input, task.output, task.part)
        status, error = "done", None
    except Exception as e:  # noqa: BLE001  (one scene's failure, whatever it is, must not stop the others)
        status, error = "failed", _describe(e)
    size = _output_bytes(output) if status == "done" else 0
    return Record(task.key, task.output, status, error, round(time.perf_counter() - start, 3), size)


def _threads_per_task(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // workers)


def run_local(op: Op, tasks: Sequence[Task], workers: int) -> Iterator[Record]:
    """Records of ``tasks`` run in a pool of ``workers`` processes.

    The workers fork from a fresh server process that has imported the operation's module once (no state of
    the caller inherited, no thread pools forked), so each starts in milliseconds.
    """
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    if not tasks:
        return
    threads = _threads_per_task(workers)
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([__name__, type(op).__module__, *getattr(op, "preload", ())])
    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=context)
    try:
        pending = {pool.submit(execute, op, task, threads) for task in tasks}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _task_memory(op: Op, task: Task, limit: float) -> int:
    try:
        size = os.path.getsize(task.input)
    except OSError:
        size = 0
    wanted = BASE_MEMORY + getattr(op, "memory_factor", MEMORY_FACTOR) * size
    return int(min(wanted, limit))


def run_ray(op: Op, tasks: Sequence[Task], workers: int, address: str | None = None) -> Iterator[Record]:
    """Records of ``tasks`` run as Ray tasks, one per scene, each declaring its CPUs, memory (from the input's
    size) and a GPU if the operation uses one.

    ``address``: an existing Ray cluster to connect to (``ray://host:port`` or ``auto``); without it a local
    Ray instance with ``workers`` CPUs is started and stopped again.
    """
    import ray

    if not tasks:
        return
    threads = _threads_per_task(workers)
    started = not ray.is_initialized()
    if started:
        options = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if address is None:
            ray.init(num_cpus=workers * threads, **options)
        else:
            ray.init(address=address, **options)
    try:
        resources = ray.cluster_resources()
        limit = 0.9 * resources.get("memory", float("inf"))
        gpus = 1 if getattr(op, "uses_gpu", False) and resources.get("GPU", 0) >= 1 else 0
        remote = ray.remote(execute)
        op_ref = ray.put(op)
        pending = [remote.options(num_cpus=threads, num_gpus=gpus, memory=_task_memory(op, task, limit),
                                  max_retries=0).remote(op_ref, task, threads) for task in tasks]
        try:
            while pending:
                finished, pending = ray.wait(pending, num_returns=1)
                for ref in finished:
                    yield ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref)
    finally:
        if started:
            ray.shutdown()


def run_tasks(op: Op, tasks: Sequence[Task], engine: str = "local", workers: int | None = None,
              address: str | None = None) -> Iterator[Record]:
    """Records of ``tasks`` run on ``engine`` (``local`` or ``ray``) with ``workers`` tasks at a time
    (default: one per core)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if engine == "local":
        if address is not None:
            raise ValueError("--address names a Ray cluster; it needs --engine ray")
        return run_local(op, tasks, workers)
    return run_ray(op, tasks, workers, address)


__all__ = ["BASE_MEMORY", "ENGINES", "MEMORY_FACTOR", "execute", "run_local", "run_ray", "run_tasks", "set_threads"]
