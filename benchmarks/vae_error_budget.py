"""Where a VAE's scene error comes from: the original scene with one decoded component swapped in.

For each scene and model, reconstructs the scene and renders (8 orbit views, 640x480, the cameras of
``splatfield compare``) the original with one part of the reconstruction put in at a time: the PSNR of
each hybrid against the original says how much that part alone costs. Scales are compared axis by axis
in canonical order (sorted descending, see ``splatfield.geometry.canonical_rotation``). Also prints the
log-scale error per sorted axis, and, for SH-3 models, how much of each SH band the latent carries at all:
the R^2 of a linear probe z -> band coefficients on random training Gaussians (fit on 20,000, scored on
4,000 others), beside the R^2 of the decoded coefficients.

    .venv/bin/python benchmarks/vae_error_budget.py [--scenes fruit_drops_sh3.ply] [--models sfvae-sh3 ...]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

import splatfield as sf
from splatfield import vae
from splatfield.compare import compare_scenes
from splatfield.geometry import canonical_rotation
from splatfield.orbit import orbit_cameras
from splatfield.splats import Splats

REPO = Path(__file__).resolve().parents[1]


def budget(original: Splats, recon: Splats, views: int, width: int, height: int) -> dict[str, float]:
    """PSNR (dB) of the original with each decoded component swapped in, and of the full reconstruction."""
    cams = orbit_cameras(original, views, width, height)
    q0, ls0 = canonical_rotation(original.quats, original.log_scales)
    q1, ls1 = canonical_rotation(recon.quats, recon.log_scales)

    def hybrid(**parts: torch.Tensor) -> float:
        base = {"means": original.means, "quats": q0, "log_scales": ls0,
                "opacity_logits": original.opacity_logits, "sh": original.sh}
        return compare_scenes(original, Splats(**{**base, **parts}), cams).psnr

    rows = {"full reconstruction": compare_scenes(original, recon, cams).psnr, "rotation": hybrid(quats=q1)}
    for axis, name in enumerate(("largest", "middle", "smallest")):
        ls = ls0.clone()
        ls[:, axis] = ls1[:, axis]
        rows[f"{name} scale"] = hybrid(log_scales=ls)
    rows["opacity"] = hybrid(opacity_logits=recon.opacity_logits)
    dc = original.sh.clone()
    dc[:, 0] = recon.sh[:, 0]
    rows["DC colour"] = hybrid(sh=dc)
    if original.sh_degree > 0:
        rest = original.sh.clone()
        rest[:, 1:] = recon.sh[:, 1:]
        rows["SH bands 1-3"] = hybrid(sh=rest)
        zero = original.sh.clone()
        zero[:, 1:] = 0
        rows["(SH bands 1-3 zeroed)"] = hybrid(sh=zero)
    err = (ls1 - ls0).abs().mean(0)
    axes = ("largest", "middle", "smallest")
    rows.update({f"log-scale MAE, {n} axis": float(e) for n, e in zip(axes, err, strict=True)})
    return rows


def band_probe(name: str, n_fit: int = 20000, n_test: int = 4000) -> dict[str, tuple[float, float]]:
    """Per SH band: (R^2 of a linear probe from the latent, R^2 of the decoded coefficients)."""
    from splatfield.vae.data import random_training_splats

    codec = vae.load(name, precision="float32")
    fit = random_training_splats(n_fit, codec.sh_degree, torch.Generator().manual_seed(5))
    test = random_training_splats(n_test, codec.sh_degree, torch.Generator().manual_seed(6))
    z_fit, latents = codec.encode(fit).z, codec.encode(test)
    decoded = codec.decode(latents)
    ones = torch.ones(n_fit, 1), torch.ones(n_test, 1)
    x_fit, x_test = torch.cat([z_fit, ones[0]], 1), torch.cat([latents.z, ones[1]], 1)

    def r2(pred: torch.Tensor, true: torch.Tensor) -> float:
        return float(1 - (pred - true).pow(2).sum() / (true - true.mean(0)).pow(2).sum())

    out = {}
    for band in range(codec.sh_degree + 1):
        sl = slice(band * band, (band + 1) ** 2)
        y_fit, y_test = fit.sh[:, sl].reshape(n_fit, -1), test.sh[:, sl].reshape(n_test, -1)
        weights = torch.linalg.lstsq(x_fit, y_fit).solution
        out[f"band {band}"] = (r2(x_test @ weights, y_test), r2(decoded.sh[:, sl].reshape(n_test, -1), y_test))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", default="fruit_drops_sh3.ply")
    p.add_argument("--models", nargs="+", default=["sfvae-sh3", "param-sh3"])
    p.add_argument("--views", type=int, default=8)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    a = p.parse_args()
    data = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data")) / "scenes"
    for scene in a.scenes.split(","):
        if not (data / scene).exists():
            raise SystemExit(f"{data / scene} not found (set SPLATFIELD_DATA)")
        original = sf.io.load(data / scene).to("cpu", torch.float32)
        results = {m: budget(original, vae.load(m).reconstruct(original), a.views, a.width, a.height)
                   for m in a.models}
        print(f"\n{scene}: PSNR (dB) of the original with one decoded part swapped in\n")
        print("| part | " + " | ".join(a.models) + " |")
        print("|---|" + "---:|" * len(a.models))
        for key in next(iter(results.values())):
            print(f"| {key} | " + " | ".join(f"{results[m][key]:.2f}" for m in a.models) + " |")
    probes = {m: band_probe(m) for m in a.models if vae.load(m).sh_degree > 0}
    if probes:
        print("\nSH information in the latent (random training Gaussians): R^2 of a linear probe z -> band "
              "coefficients / R^2 of the decoded coefficients\n")
        print("| band | " + " | ".join(probes) + " |")
        print("|---|" + "---:|" * len(probes))
        for band in next(iter(probes.values())):
            print(f"| {band} | " + " | ".join(f"{probes[m][band][0]:.3f} / {probes[m][band][1]:.3f}"
                                              for m in probes) + " |")


if __name__ == "__main__":
    main()
