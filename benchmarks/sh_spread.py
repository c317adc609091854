"""Spread of the SH bands 1-3 on scenes that are not evaluation data: what the VAE training generator imitates.

Per scene and band: the std of the band's coefficients (all splats, coefficients and channels; the
generator's ``band_sh_std``), the mean correlation between the three colour channels of a coefficient (the
generator's ``sh_channel_corr``), the median per-splat band norm and the share of splats whose band is
(near) zero. Scenes: ``tiny_sh3.compressed.ply`` from the shared data (a real trained scene, PlayCanvas's test
asset; not one of the four evaluation scenes), the SH-3 validation scenes of ``validation_scenes.py`` and the
procedural example scene. The evaluation scenes (biker, tile_lod1, tile_lod2, fruit_drops) are never read.

    .venv/bin/python benchmarks/sh_spread.py            # prints a markdown table (docs/VIEW_COLOUR.md)
    .venv/bin/python benchmarks/sh_spread.py --val-dir runs/val    # with the fitted scenes of PROTOCOL.md

With ``--val-dir``, the fitted validation scenes there (``temple.ply``, ``figurine.ply``: PROTOCOL.md section 1)
are measured too, and the spread over the real scenes (tiny_sh3 and the fitted ones; the generated scenes'
spread was set by hand, so it is left out) is printed as the ``--band-sh-std`` / ``--sh-channel-corr`` /
``--sh-spread-range`` values of ``benchmarks/beta_sweep.py`` (PROTOCOL.md section 2; the rule is
:func:`training_spread`).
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


def real_scenes(val_dir: Path | None) -> dict[str, sf.Splats]:
    """The real non-evaluation SH-3 scenes present: tiny_sh3 and the fitted scenes in ``val_dir``."""
    from splatfield.vae.validation_set import fitted_paths

    out = {}
    tiny = DATA / "tiny_sh3.compressed.ply"
    if tiny.exists():
        out["tiny_sh3.compressed.ply (real, 64 splats)"] = sf.load(tiny)
    else:
        print(f"(no {tiny}: set SPLATFIELD_DATA; the real scene is left out)", file=sys.stderr)
    for path in fitted_paths(val_dir).values():
        s = sf.load(path)
        out[f"{path} (fitted, {len(s):,} splats)"] = s
    return out


def scenes(val_dir: Path | None = None) -> dict[str, sf.Splats]:
    out = real_scenes(val_dir)
    out["validation capture_like(12000, 3, seed=2)"] = capture_like(12000, 3, seed=2)
    out["validation capture_like(3000, 3, seed=3)"] = capture_like(3000, 3, seed=3)
    out["splatfield.example.example_scene(3, seed=6)"] = example_scene(3, seed=6)
    return out


def training_spread(stats: dict[str, list[dict]]) -> str:
    """The generator's band spread from per-scene band statistics (docs/VIEW_COLOUR.md, "Measured spread").

    Scenes count one each, not by splat count: the fitted scenes hold a thousand times tiny_sh3's splats, and
    their band 3 is zero because `splatfield fit` unlocks it only at its last step (``sh_interval`` 1000 of
    3000 steps), so pooled values would describe our short fits rather than finished captures. The stds are
    those of the scene with the most view-dependent colour; ``--sh-spread-range`` reaches down to the ratio of
    the least one's (mean std of the bands it uses) to that, so both ends are inside the training distribution;
    the channel correlation is the mean over scenes and used bands."""
    used = {name: [r for r in rows if r["zero_share"] < 1.0] for name, rows in stats.items()}
    level = {name: sum(r["std"] for r in rows) / len(rows) for name, rows in used.items() if rows}
    if not level:
        raise ValueError("no real scene with view-dependent colour to measure")
    top = max(level, key=level.get)
    corr = [r["channel_corr"] for rows in used.values() for r in rows]
    std = " ".join(f"{r['std']:.3f}" for r in stats[top])
    low = min(level.values()) / level[top]
    return (f"per scene over the {len(stats)} real scene(s) (stds of {top}): --band-sh-std {std} "
            f"--sh-channel-corr {sum(corr) / len(corr):.2f} --sh-spread-range {low:.2f} 1")


def main() -> None:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--val-dir", type=Path, default=None, help="folder of the fitted validation scenes (runs/val)")
    a = p.parse_args()
    print("| scene | band | coefficient std | channel correlation | median band norm | zero share |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, s in scenes(a.val_dir).items():
        for r in band_stats(s.sh):
            print(f"| {name} | {r['band']} | {r['std']:.4f} | {r['channel_corr']:.3f} | {r['median_norm']:.4f} | "
                  f"{r['zero_share']:.3f} |")
    if a.val_dir is not None:
        real = {name: band_stats(s.sh) for name, s in real_scenes(a.val_dir).items() if s.sh_degree == 3}
        if real:
            print("\n" + training_spread(real))


if __name__ == "__main__":
    main()
