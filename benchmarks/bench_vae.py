"""Throughput of the VAE package on this machine: losses, training steps, encode + decode.

    .venv/bin/python benchmarks/bench_vae.py [--batch 256] [--repeat 3] [--quick]

Reports wall-clock rates and, beside them, rates per CPU-second of this process (``cpu/s``), which are
less disturbed when other jobs share the cores. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from splatfield import vae
from splatfield.field import sample
from splatfield.vae import VAECodec
from splatfield.vae.data import random_training_splats
from splatfield.vae.losses import chamfer, cost_matrix, sinkhorn_w2
from splatfield.vae.models import SFVAE, ParamVAE, count_parameters
from splatfield.vae.train import TrainConfig, batch_losses


def rate(fn: Callable[[], object], items: int, repeat: int) -> tuple[float, float]:
    """(items per wall second, items per process CPU second), after one warm-up call."""
    fn()
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(repeat):
        fn()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return items * repeat / wall, items * repeat / max(cpu, 1e-9)


def show(name: str, r: tuple[float, float], unit: str) -> None:
    print(f"  {name:<52s} {r[0]:10.0f} {unit}/s   {r[1]:10.0f} {unit}/cpu-s")


def bench_losses(batch: int, repeat: int) -> None:
    print(f"losses: {batch} pairs of field clouds, P = 144, 7 channels, forward + backward")
    g = torch.Generator().manual_seed(0)
    x = sample(random_training_splats(batch, 0, g)).cloud().float()
    y = sample(random_training_splats(batch, 0, g)).cloud().float()

    def fb(loss: Callable[[torch.Tensor], torch.Tensor]) -> Callable[[], None]:
        def run() -> None:
            xg = x.clone().requires_grad_()
            loss(xg).sum().backward()
        return run

    show("chamfer (lam 1)", rate(fb(lambda a: chamfer(a, y)), batch, repeat), "pairs")
    show("sinkhorn W2 debiased, blur 0.02 (training default)", rate(fb(lambda a: sinkhorn_w2(a, y)), batch, repeat),
         "pairs")
    show("sinkhorn W2 plain, blur 0.02", rate(fb(lambda a: sinkhorn_w2(a, y, debias=False)), batch, repeat), "pairs")
    show("sinkhorn W2 debiased, autograd unrolled", rate(fb(lambda a: sinkhorn_w2(a, y, backprop="unroll")),
                                                         batch, max(1, repeat // 2)), "pairs")
    show("sinkhorn W2 eval (blur 0.01, scaling 0.7, 3/50 it), fwd",
         rate(lambda: sinkhorn_w2(x, y, lam=0.01, blur=0.01, scaling=0.7, iters_per_stage=3, final_iters=50,
                                  debias=False), batch, repeat), "pairs")

    # accuracy against the exact optimum on near pairs (a perturbed Gaussian: the late-training regime)
    n = 48
    s = random_training_splats(n, 0, g)
    s2 = s.replace(quats=s.quats + 0.05 * torch.randn(n, 4, generator=g),
                   log_scales=s.log_scales + 0.1 * torch.randn(n, 3, generator=g),
                   sh=s.sh + 0.05 * torch.randn(s.sh.shape, generator=g))
    for label, b in (("near", sample(s2).cloud().float()), ("far", y[:n])):
        a = sample(s).cloud().float()
        c = cost_matrix(a, b).double().numpy()
        exact = np.array([ci[linear_sum_assignment(ci)].mean() for ci in c])
        for name, kw in (("default", {}), ("plain blur 0.05", dict(blur=0.05, debias=False)),
                         ("eval", dict(blur=0.01, scaling=0.7, iters_per_stage=3, final_iters=50, debias=False))):
            v = sinkhorn_w2(a, b, **kw).numpy()
            err = (v - exact) / exact
            print(f"  accuracy {label:4s} (exact W2^2 mean {exact.mean():.4f}) {name:<16s}: "
                  f"rel. error mean {err.mean():+.3f}, |max| {np.abs(err).max():.3f}")


def _train_step(model: SFVAE | ParamVAE, opt: torch.optim.Optimizer, cfg: TrainConfig, g: torch.Generator,
                batch: int) -> Callable[[], None]:
    field_loss = cfg.field_loss()

    def step() -> None:
        terms = batch_losses(model, random_training_splats(batch, 0, g), cfg, field_loss, torch.device("cpu"))
        opt.zero_grad()
        terms["loss"].backward()
        opt.step()
    return step


def bench_training(batch: int, repeat: int) -> None:
    print(f"training steps (batch {batch}, sample fields + forward + backward + AdamW)")
    shipped = dict(geometry="affine", matching="direction", pooling="max+mean")  # docs/TRAINING.md
    cases = (("sfvae", "chamfer", {}), ("sfvae", "chamfer", shipped), ("sfvae", "w2", {}), ("param", "none", {}),
             ("param", "w2", {}))
    for model_name, loss, extra in cases:
        cfg = TrainConfig(model=model_name, loss=loss, batch_size=batch, **extra)
        torch.manual_seed(0)
        model = cfg.build_model()
        opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
        step = _train_step(model, opt, cfg, torch.Generator().manual_seed(1), batch)
        label = f"{model_name} ({count_parameters(model)} params), loss {loss}" + (" (shipped recipe)" if extra else "")
        show(label, rate(step, batch, repeat), "samples")


def bench_codec(n: int, repeat: int) -> None:
    print(f"encode + decode of {n} Gaussians (SH 0; SF-VAE includes sampling and inversion)")
    s = random_training_splats(n, 0, torch.Generator().manual_seed(2))
    codecs = [(f"{name} (shipped)", vae.load(name)) for name in ("sfvae-sh0", "param-sh0")]
    codecs.append(("sfvae, per-point geometry (untrained)", VAECodec(SFVAE(pooling="max+mean"), "bench")))
    for label, codec in codecs:
        show(f"{label} encode+decode", rate(lambda c=codec: c.decode(c.encode(s)), n, repeat), "Gaussians")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--quick", action="store_true", help="small sizes, one repeat")
    a = p.parse_args()
    batch, repeat = (64, 1) if a.quick else (a.batch, a.repeat)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    bench_losses(batch, repeat)
    bench_training(batch, repeat)
    bench_codec(batch * 16, repeat)


if __name__ == "__main__":
    main()
