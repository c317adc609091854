"""Training data for the VAEs: an infinite stream of random Gaussians and a fixed validation set.

The embedding is trained on random Gaussians only (Xin et al.): the distribution below covers the
shapes, opacities and colours of real scenes, so the model generalises to scenes zero-shot. Positions
are never encoded (the centre is stored beside the latent), so every generated Gaussian sits at the
origin. Optionally a fraction of each batch is drawn from a pool of real Gaussians; which scenes go into
that pool is the caller's choice and must never include the scenes the model is evaluated on.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass

import torch

from ..example import random_quats
from ..sh import num_sh_coeffs
from ..splats import Splats


@dataclass(frozen=True)
class GaussianDistribution:
    """Distribution of one random training Gaussian (defaults: the authors' generator).

    Attributes:
        log_scale_range: each of the three log standard deviations is U(lo, hi), independently.
        opacity_logit_range: the opacity logit is U(lo, hi).
        dc_std: std of the DC SH coefficients (N(0, dc_std^2) per channel).
        higher_sh_std: std of every coefficient of bands 1..3 (unless ``band_sh_std`` is given).
        band_sh_std: per-band std of the coefficients of bands 1, 2, 3 (None: ``higher_sh_std`` for all);
            ``benchmarks/sh_spread.py`` measures it on scenes.
        sh_channel_corr: correlation rho between the three colour channels of each coefficient of bands
            1..3 (each is std (sqrt(rho) common + sqrt(1 - rho) own), common and own N(0, 1)); real
            view-dependent colour is mostly the same in every channel (specular highlights), which makes
            it cheaper to encode than three independent channels.
        sh_spread_range: each Gaussian's bands 1..3 are scaled by one factor drawn log-uniformly from
            [lo, hi] (default (1, 1): no scaling). Real scenes differ by an order of magnitude in how much
            view-dependent colour they carry (a short fit against a finished capture), and a model trained
            on one spread sees the others as out of distribution.
    """

    log_scale_range: tuple[float, float] = (-8.0, 0.0)
    opacity_logit_range: tuple[float, float] = (-5.0, 10.0)
    dc_std: float = 1.0
    higher_sh_std: float = 0.05
    band_sh_std: tuple[float, float, float] | None = None
    sh_channel_corr: float = 0.0
    sh_spread_range: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        if self.band_sh_std is not None and (len(self.band_sh_std) != 3 or min(self.band_sh_std) < 0):
            raise ValueError(f"band_sh_std needs 3 non-negative stds (bands 1, 2, 3), got {self.band_sh_std!r}")
        if not 0.0 <= self.sh_channel_corr <= 1.0:
            raise ValueError(f"sh_channel_corr must be in [0, 1], got {self.sh_channel_corr}")
        lo, hi = self.sh_spread_range
        if not 0.0 < lo <= hi:
            raise ValueError(f"sh_spread_range needs 0 < lo <= hi, got {self.sh_spread_range!r}")

    def coefficient_std(self, sh_degree: int) -> torch.Tensor:
        """((sh_degree + 1)^2,) std of each coefficient of bands >= 1 (entry 0, the DC, is ``higher_sh_std``
        too; it is drawn separately with ``dc_std``)."""
        k = num_sh_coeffs(sh_degree)
        std = torch.full((k,), float(self.higher_sh_std))
        if self.band_sh_std is not None:
            for band in range(1, sh_degree + 1):
                std[band * band:(band + 1) ** 2] = float(self.band_sh_std[band - 1])
        return std

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> GaussianDistribution:
        return cls(
            log_scale_range=tuple(d.get("log_scale_range", cls.log_scale_range)),
            opacity_logit_range=tuple(d.get("opacity_logit_range", cls.opacity_logit_range)),
            dc_std=float(d.get("dc_std", cls.dc_std)),
            higher_sh_std=float(d.get("higher_sh_std", cls.higher_sh_std)),
            band_sh_std=None if d.get("band_sh_std") is None else tuple(float(x) for x in d["band_sh_std"]),
            sh_channel_corr=float(d.get("sh_channel_corr", cls.sh_channel_corr)),
            sh_spread_range=tuple(float(x) for x in d.get("sh_spread_range", cls.sh_spread_range)),
        )


def random_training_splats(
    n: int,
    sh_degree: int,
    generator: torch.Generator,
    distribution: GaussianDistribution | None = None,
    pool: Splats | None = None,
    pool_fraction: float = 0.0,
) -> Splats:
    """``n`` random Gaussians centred at the origin.

    Args:
        n: number of Gaussians.
        sh_degree: SH degree of the result (0..3).
        generator: CPU generator all randomness is drawn from (deterministic for its state).
        distribution: the synthetic distribution (default :class:`GaussianDistribution`).
        pool: optional real Gaussians; ``round(pool_fraction * n)`` of the result are drawn from it with
            replacement (their means set to zero, SH truncated / zero-padded to ``sh_degree``). Never put
            evaluation scenes in the pool.
        pool_fraction: share of the batch taken from ``pool`` (0..1).

    Returns:
        Splats with means (n, 3) = 0, unit quats (n, 4) uniform over SO(3), log_scales (n, 3),
        opacity_logits (n,), sh (n, (sh_degree+1)^2, 3); float32 on the CPU.
    """
    dist = distribution or GaussianDistribution()
    if not 0.0 <= pool_fraction <= 1.0:
        raise ValueError(f"pool_fraction must be in [0, 1], got {pool_fraction}")
    n_pool = round(pool_fraction * n) if pool is not None and len(pool) else 0
    n_syn = n - n_pool
    k = num_sh_coeffs(sh_degree)
    lo, hi = dist.log_scale_range
    olo, ohi = dist.opacity_logit_range
    sh = torch.randn(n_syn, k, 3, generator=generator)
    if dist.sh_channel_corr > 0:  # drawn only then: the default distribution's stream is unchanged
        rho = dist.sh_channel_corr
        sh = sh * (1 - rho) ** 0.5 + torch.randn(n_syn, k, 1, generator=generator) * rho ** 0.5
    sh = sh * dist.coefficient_std(sh_degree)[:, None]
    slo, shi = dist.sh_spread_range
    if shi > slo:  # drawn only then: the stream of a distribution without a spread range is unchanged
        log_factor = math.log(slo) + (math.log(shi) - math.log(slo)) * torch.rand(n_syn, 1, 1, generator=generator)
        sh = sh * log_factor.exp()
    sh[:, 0] = torch.randn(n_syn, 3, generator=generator) * dist.dc_std
    synthetic = Splats(
        means=torch.zeros(n_syn, 3),
        quats=random_quats(n_syn, generator),
        log_scales=lo + (hi - lo) * torch.rand(n_syn, 3, generator=generator),
        opacity_logits=olo + (ohi - olo) * torch.rand(n_syn, generator=generator),
        sh=sh,
    )
    if n_pool == 0:
        return synthetic
    idx = torch.randint(len(pool), (n_pool,), generator=generator)
    real = pool[idx].to("cpu", torch.float32).with_sh_degree(sh_degree)
    # Real opacity logits may be +-inf (opacity exactly 1 or 0): clamp to the synthetic range's scale.
    # Built afresh, without the pool's extras, which the synthetic half lacks and training does not use.
    real = Splats(means=torch.zeros(n_pool, 3), quats=torch.nn.functional.normalize(real.quats, dim=-1),
                  log_scales=real.log_scales, opacity_logits=real.opacity_logits.clamp(-20.0, 20.0), sh=real.sh)
    mixed = Splats.concat([synthetic, real])
    # Shuffle so BatchNorm statistics never see a batch split into two populations by position.
    return mixed[torch.randperm(n, generator=generator)]


class SplatStream:
    """Infinite iterator of fresh random training batches, resumable from its generator state.

    Each ``next()`` draws a new batch of ``batch_size`` Gaussians from ``generator``; saving
    :meth:`state` and restoring it with :meth:`set_state` continues with exactly the same batches.
    """

    def __init__(
        self,
        batch_size: int,
        sh_degree: int,
        seed: int,
        distribution: GaussianDistribution | None = None,
        pool: Splats | None = None,
        pool_fraction: float = 0.0,
    ) -> None:
        self.batch_size = batch_size
        self.sh_degree = sh_degree
        self.distribution = distribution or GaussianDistribution()
        self.pool = pool
        self.pool_fraction = pool_fraction
        self.generator = torch.Generator().manual_seed(seed)

    def __iter__(self) -> Iterator[Splats]:
        return self

    def __next__(self) -> Splats:
        return random_training_splats(self.batch_size, self.sh_degree, self.generator, self.distribution,
                                      self.pool, self.pool_fraction)

    def state(self) -> torch.Tensor:
        """(uint8 bytes) generator state; store it in a checkpoint."""
        return self.generator.get_state()

    def set_state(self, state: torch.Tensor) -> None:
        self.generator.set_state(state)


def validation_splats(
    n: int,
    sh_degree: int,
    seed: int = 1234,
    distribution: GaussianDistribution | None = None,
) -> Splats:
    """A fixed validation set: ``n`` synthetic Gaussians, identical for the same arguments.

    Uses its own generator so validation never disturbs the training stream.
    """
    return random_training_splats(n, sh_degree, torch.Generator().manual_seed(seed), distribution)
