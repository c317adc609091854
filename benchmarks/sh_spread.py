"""Spread of the SH bands 1-3 on scenes that are not evaluation data: what the VAE training generator imitates.

Per scene and band: the std of the band's coefficients (all splats, coefficients and channels; the
generator's ``band_sh_std``), the mean correlation between the three colour channels of a coefficient (the
generator's ``sh_channel_corr``), the median per-splat band norm and the share of splats whose band is
(near) zero. Scenes: ``tiny_sh3.compressed.ply`` from the shared data (a real trained scene, PlayCanvas's test
asset; not one of the four evaluation scenes), the SH-3 validation scenes of ``validation_scenes.py`` and the
procedural example scene. The evaluation scenes (biker, tile_lod1, tile_lod2, fruit_drops) are never read.

    .venv/bin/python benchmarks/sh_spread.py            # prints a markdown table (docs/VIEW_COLOUR.md)
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import torch

import splatfield as sf
from splatfield.example import example_scene

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from validation_scenes import capture_like  # noqa: E402

DATA = Path(os.environ.get("SPLATFIELD_DATA", HERE.parents[1] / "shared" / "data")) / "scenes"
ZERO = 1e-3  # a band whose norm is below this shows no view dependence


def band_stats(sh: torch.Tensor) -> list[dict]:
    """Per band 1..degree of (N, K, 3) coefficients: std, channel correlation, median norm, zero share."""
    sh = sh.double()
    rows = []
    for band in range(1, int(sh.shape[1] ** 0.5)):
        coeffs = sh[:, band * band:(band + 1) ** 2]                # (N, 2b+1, 3)
        corr = torch.corrcoef(coeffs.reshape(-1, 3).T)
        norm = coeffs.flatten(1).norm(dim=1)
        rows.append({"band": band, "std": float(coeffs.std()),
                     "channel_corr": float((corr[0, 1] + corr[0, 2] + corr[1, 2]) / 3),
                     "median_norm": float(norm.median()), "zero_share": float((norm < ZERO).double().mean())})
    return rows


def scenes() -> dict[str, sf.Splats]:
    out = {}
    tiny = DATA / "tiny_sh3.compressed.ply"
    if tiny.exists():
        out["tiny_sh3.compressed.ply (real, 64 splats)"] = sf.load(tiny)
    else:
        print(f"(no {tiny}: set SPLATFIELD_DATA; the real scene is left out)", file=sys.stderr)
    out["validation capture_like(12000, 3, seed=2)"] = capture_like(12000, 3, seed=2)
    out["validation capture_like(3000, 3, seed=3)"] = capture_like(3000, 3, seed=3)
    out["splatfield.example.example_scene(3, seed=6)"] = example_scene(3, seed=6)
    return out


def main() -> None:
    print("| scene | band | coefficient std | channel correlation | median band norm | zero share |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, s in scenes().items():
        for r in band_stats(s.sh):
            print(f"| {name} | {r['band']} | {r['std']:.4f} | {r['channel_corr']:.3f} | {r['median_norm']:.4f} | "
                  f"{r['zero_share']:.3f} |")


if __name__ == "__main__":
    main()
