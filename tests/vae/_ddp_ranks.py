"""What each rank of the distributed tests runs (a module of its own: spawned ranks import it by name)."""

from __future__ import annotations

import torch

from splatfield.vae import distributed
from splatfield.vae.data import SplatStream
from splatfield.vae.train import TrainConfig, batch_losses


def rank_batch(config: TrainConfig, rank: int, size: int):
    """The first batch that ``rank`` of ``size`` draws in training."""
    stream = SplatStream(config.batch_size // size, config.sh_degree, distributed.rank_seed(config.seed + 1, rank),
                         config.distribution())
    return next(stream)


def gradients(config: TrainConfig, splats) -> dict[str, torch.Tensor]:
    """Gradients of one step's loss on ``splats`` (the model in eval mode: no reparameterisation noise), averaged
    over the ranks when run in a process group."""
    torch.manual_seed(config.seed)
    model = config.build_model().eval()
    batch_losses(model, splats, config, config.field_loss(), torch.device("cpu"))["loss"].backward()
    distributed.average_gradients(model)
    return {name: p.grad.clone() for name, p in model.named_parameters()}


def save_rank_gradients(config: TrainConfig, path: str) -> None:
    rank, size = distributed.world()
    grads = gradients(config, rank_batch(config, rank, size))
    if rank == 0:
        torch.save(grads, path)
