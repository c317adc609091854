"""Quick scene PSNR of VAE runs, for choosing a training recipe from short probe runs.

Reconstructs each scene with each model (a shipped name, a model file or a training folder) and prints
the PSNR of 8 orbit views at 320x240 against the original (``splatfield compare``'s cameras, smaller).
The probes in docs/VAE.md were compared with it; the bars themselves come from bench_zeroshot.py.

    .venv/bin/python benchmarks/recipe_probe.py MODEL... [--scenes tile_lod2_sh3.ply,fruit_drops_sh3.ply]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

import splatfield as sf
from splatfield import vae
from splatfield.compare import compare_scenes
from splatfield.orbit import orbit_cameras

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+")
    p.add_argument("--scenes", default="tile_lod2_sh3.ply,fruit_drops_sh3.ply")
    p.add_argument("--views", type=int, default=8)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    a = p.parse_args()
    data = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data")) / "scenes"
    scenes = a.scenes.split(",")
    missing = [s for s in scenes if not (data / s).exists()]
    if missing:
        raise SystemExit(f"scenes not found in {data}: {', '.join(missing)} (set SPLATFIELD_DATA)")
    print("| model | " + " | ".join(scenes) + " |")
    print("|---|" + "---:|" * len(scenes))
    originals = {s: sf.io.load(data / s).to("cpu", torch.float32) for s in scenes}
    for model in a.models:
        codec = vae.load(model)
        row = []
        for splats in originals.values():
            cams = orbit_cameras(splats, a.views, a.width, a.height)
            row.append(f"{compare_scenes(splats, codec.reconstruct(splats), cams).psnr:.2f}")
        print(f"| {model} | " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
