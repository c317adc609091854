"""Gaussian embeddings: the submanifold-field VAE (Xin et al., ICLR 2026) and a parametric baseline.

Public API::

    codec = splatfield.vae.load("sfvae-sh0")        # a shipped name, a model file or a training folder
    latents = codec.encode(splats)                  # Latents: centers (N, 3), log_size (N,), z (N, D)
    splats2 = codec.decode(latents)                 # Splats
    latents.save("scene.latents.npz"); Latents.load("scene.latents.npz")

Training: :func:`splatfield.vae.train.train` with a :class:`~splatfield.vae.train.TrainConfig`.
"""

from .codec import DEFAULT_CHUNK, NETWORK_BATCH, PRECISIONS, Latents, VAECodec, bf16_matmul_supported, load
from .dataset import LatentDataset, save_latents
from .latent_space import generate, interpolate, reparameterisations, robustness, smoothness, uniqueness
from .model_file import SHIPPED_NAMES, available_models
from .models import SFVAE, ParamVAE, count_parameters, model_from_config

__all__ = [
    "DEFAULT_CHUNK", "NETWORK_BATCH", "PRECISIONS", "SHIPPED_NAMES", "LatentDataset", "Latents", "ParamVAE", "SFVAE",
    "VAECodec", "available_models", "bf16_matmul_supported", "count_parameters", "generate", "interpolate", "load",
    "model_from_config", "reparameterisations", "robustness", "save_latents", "smoothness", "uniqueness",
]
