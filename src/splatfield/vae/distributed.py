"""Training on several processes: torch.distributed with one process per rank (gloo on CPUs, NCCL on GPUs).

Convention: ``TrainConfig.batch_size`` is the global batch; each of N ranks draws ``batch_size / N`` Gaussians
per step from its own stream, seeded from the run's data seed and the rank (rank 0 keeps the single-process
seed, so N = 1 is the single-process run). Gradients are averaged over the ranks after each backward pass, so
a step equals one process's step on the union of the ranks' batches. Rank 0 alone writes logs, validation
and checkpoints.

Launch with ``train(..., nproc=N)`` (``splatfield vae train --nproc N``), which starts N processes on this
machine, or with ``torchrun --nproc-per-node N -m splatfield.vae.train CONFIG OUT``: :func:`init_from_env`
joins the process group that torchrun's environment describes.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable
from typing import Any

import torch
import torch.distributed as dist

_RANK_SEED_STRIDE = 1_000_003


def world() -> tuple[int, int]:
    """(rank, world size) of this process: (0, 1) outside a process group."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def rank_seed(data_seed: int, rank: int) -> int:
    """The data-stream seed of ``rank`` (rank 0: ``data_seed`` itself)."""
    return data_seed + _RANK_SEED_STRIDE * rank


def backend_for(device: torch.device) -> str:
    return "nccl" if device.type == "cuda" else "gloo"


def init_from_env(device_name: str = "auto") -> bool:
    """Join the process group described by torchrun's environment (``WORLD_SIZE`` > 1); False if there is
    none to join or one is joined already."""
    if dist.is_initialized() or int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return False
    cuda = device_name == "cuda" or (device_name == "auto" and torch.cuda.is_available())
    if cuda:
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
    dist.init_process_group("nccl" if cuda else "gloo", init_method="env://")
    return True


def average_gradients(model: torch.nn.Module) -> None:
    """Replace every gradient by its mean over the ranks (one all-reduce of all gradients flattened)."""
    rank, size = world()
    if size == 1:
        return
    params = [p for p in model.parameters() if p.requires_grad]
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat, op=dist.ReduceOp.SUM)
    flat /= size
    offset = 0
    for p, g in zip(params, grads, strict=True):
        n = g.numel()
        p.grad = flat[offset : offset + n].view_as(g).clone()
        offset += n


def mean_over_ranks(values: list[float], flags: list[bool]) -> tuple[list[float], list[bool]]:
    """The ranks' mean of ``values`` and whether any rank raised each of ``flags`` (one small all-reduce)."""
    _, size = world()
    if size == 1:
        return values, flags
    t = torch.tensor([*values, *(1.0 if f else 0.0 for f in flags)], dtype=torch.float64)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    n = len(values)
    return [v / size for v in t[:n].tolist()], [v > 0 for v in t[n:].tolist()]


def gather_tensors(t: torch.Tensor) -> list[torch.Tensor]:
    """Every rank's copy of ``t`` (same shape and dtype on all ranks), in rank order."""
    _, size = world()
    if size == 1:
        return [t]
    out = [torch.empty_like(t) for _ in range(size)]
    dist.all_gather(out, t.contiguous())
    return out


def broadcast_parameters(model: torch.nn.Module) -> None:
    """Make every rank's parameters rank 0's."""
    if world()[1] > 1:
        for p in model.parameters():
            dist.broadcast(p.data, 0)


def barrier() -> None:
    if world()[1] > 1:
        dist.barrier()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rank_main(rank: int, nproc: int, port: int, backend: str, threads: int, fn: Callable, args: tuple,
               kwargs: dict) -> None:
    torch.set_num_threads(threads)
    if backend == "nccl":
        torch.cuda.set_device(rank)
    dist.init_process_group(backend, init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=nproc)
    try:
        fn(*args, **kwargs)
    finally:
        dist.destroy_process_group()


def launch(fn: Callable[..., Any], nproc: int, backend: str, *args: Any, **kwargs: Any) -> None:
    """Run ``fn(*args, **kwargs)`` on ``nproc`` new processes joined in one process group on this machine.

    Each CPU rank gets an equal share of the cores as its torch threads. A rank that fails makes this raise
    (the other ranks are stopped).
    """
    import torch.multiprocessing as mp

    threads = max(1, (os.cpu_count() or 1) // nproc)
    mp.spawn(_rank_main, args=(nproc, _free_port(), backend, threads, fn, args, kwargs), nprocs=nproc, join=True)


__all__ = ["average_gradients", "backend_for", "barrier", "broadcast_parameters", "gather_tensors",
           "init_from_env", "launch", "mean_over_ranks", "rank_seed", "world"]
