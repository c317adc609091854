"""Benchmark: PlayCanvas SOG v2 written by splatfield vs @playcanvas/splat-transform 3.7 at equal settings.

For each shared scene (biker.compressed.ply, tile_lod1_sh3.ply, tile_lod2_sh3.ply, fruit_drops_sh3.ply) both
tools write a bundled ``.sog`` with the same settings (10 SH k-means iterations, splat-transform's palette
size, libwebp's default lossless effort; splat-transform with ``-g cpu``). Reported: file bytes, write time
(ours: ``sog.write`` in this process, after a warm-up write that loads numba's cached kernels; splat-transform:
the wall time of its CLI, node start included, about 0.3 s) and fidelity, i.e. what ``splatfield compare
ORIGINAL DECODED`` reports: mean PSNR / SSIM / LPIPS over 8 orbit views of 640x480 framed on the original
(``sf.orbit_cameras(original, 8, 640, 480)``), each SOG decoded by our reader (whose decode of splat-transform's
files equals splat-transform's own, tests/io/test_sog.py). Then our write time for a generated 1M-splat SH-3
scene (``random_splats(1_000_000, sh_degree=3)``: 65536 palette entries); splat-transform is not run on it
(its CPU k-means takes over an hour at that size, splat-transform issue #238).

Bars (issue 10): our bytes within +5% of splat-transform's; our PSNR at least splat-transform's; the 1M SH-3
scene written in at most 10 minutes. splat-transform seeds its k-means from Math.random, so its SH-scene
sizes and PSNRs vary a little from run to run.

    .venv/bin/python benchmarks/bench_sog.py [--splats 1000000] [--scenes NAME ...]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

import splatfield as sf
from splatfield.compare import compare_scenes
from splatfield.example import random_splats
from splatfield.io import sog

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data")) / "scenes"
SPLAT_TRANSFORM = REPO / "node_modules" / ".bin" / "splat-transform"
SCENES = ("biker.compressed.ply", "tile_lod1_sh3.ply", "tile_lod2_sh3.ply", "fruit_drops_sh3.ply")
MAX_SECONDS_1M = 600.0
MAX_SIZE_RATIO = 1.05


def _load() -> str:
    return "/".join(f"{v:.1f}" for v in os.getloadavg())


def _fidelity(original: sf.Splats, decoded: sf.Splats) -> tuple[float, float, float]:
    result = compare_scenes(original, decoded, sf.orbit_cameras(original, 8, 640, 480))
    return result.psnr, result.ssim, result.lpips


def scene_rows(names: list[str], folder: Path) -> list[str]:
    rows = []
    sog.write(random_splats(2000, sh_degree=3), folder / "warmup.sog")
    for name in names:
        src = DATA / name
        if not src.exists():
            rows.append(f"| {name} | not found at {src} | | | | | | |")
            continue
        original = sf.load(src)
        ours, theirs = folder / f"ours_{name}.sog", folder / f"theirs_{name}.sog"
        start = time.perf_counter()
        sog.write(original, ours)
        our_s = time.perf_counter() - start
        start = time.perf_counter()
        subprocess.run([str(SPLAT_TRANSFORM), "-w", "-q", "-g", "cpu", str(src), str(theirs)], check=True,
                       capture_output=True)
        their_s = time.perf_counter() - start
        our_b, their_b = ours.stat().st_size, theirs.stat().st_size
        our_f, their_f = _fidelity(original, sf.load(ours)), _fidelity(original, sf.load(theirs))
        size_ok = our_b <= MAX_SIZE_RATIO * their_b
        fidelity_ok = our_f[0] >= their_f[0]
        rows.append(
            f"| {name} | {len(original):,} / SH {original.sh_degree} | {our_b:,} / {their_b:,} "
            f"({100 * (our_b / their_b - 1):+.1f}%) {'ok' if size_ok else 'MISSED'} | {our_s:.1f} / {their_s:.1f} | "
            f"{our_f[0]:.2f} / {their_f[0]:.2f} {'ok' if fidelity_ok else 'MISSED'} | "
            f"{our_f[1]:.4f} / {their_f[1]:.4f} | {our_f[2]:.4f} / {their_f[2]:.4f} | {_load()} |"
        )
    return rows


def large_row(n: int, folder: Path) -> str:
    splats = random_splats(n, sh_degree=3, seed=0)
    passes: list[float] = []
    start = time.perf_counter()
    sog.write(splats, folder / "large.sog", progress=lambda done, total: passes.append(time.perf_counter()))
    seconds = time.perf_counter() - start
    kmeans = passes[-1] - start if passes else 0.0
    verdict = "ok" if seconds <= MAX_SECONDS_1M else "MISSED"
    return (f"| generated, seed 0 | {n:,} / SH 3 | {(folder / 'large.sog').stat().st_size:,} | {seconds:.0f} "
            f"({verdict}; palette done at {kmeans:.0f}) | {_load()} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--splats", type=int, default=1_000_000, help="splats of the generated SH-3 scene (0: skip)")
    parser.add_argument("--scenes", nargs="*", default=list(SCENES))
    args = parser.parse_args()
    if not SPLAT_TRANSFORM.exists():
        print(f"skipped: splat-transform not installed at {SPLAT_TRANSFORM} (npm install)")
        return 0
    print(f"torch threads {torch.get_num_threads()}; load averages (1/5/15 min) at start {_load()}: the machine "
          "is shared, so times are upper bounds.\n")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print("| scene | splats / SH | bytes: ours / splat-transform | write s: ours / splat-transform | "
              "PSNR dB: ours / splat-transform | SSIM | LPIPS | load |")
        print("|---|---|---|---|---|---|---|---|")
        for row in scene_rows(args.scenes, folder):
            print(row, flush=True)
        if args.splats:
            print("\n| scene | splats / SH | our bytes | our write s (bar 600) | load |")
            print("|---|---|---|---|---|")
            print(large_row(args.splats, folder), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
