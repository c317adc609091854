"""Benchmark of the CPU renderer: forward and forward+backward on the biker scene at 1280x720.

    .venv/bin/python benchmarks/bench_render.py [--scene PATH] [--repeats 5] [--json]

Uses ``sf.load`` on the scene file; if no reader handles it yet, a synthetic scene of the same
size (152,746 splats, SH degree 3) stands in. Prints one markdown table row (or JSON with --json).
Timings are medians over ``--repeats`` runs after one warm-up run (which also compiles numba
kernels on a first use).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numba
import torch

import splatfield as sf

DEFAULT_SCENE = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "scenes" / "biker.compressed.ply"
SYNTHETIC_N = 152_746


def synthetic_scene(n: int = SYNTHETIC_N, seed: int = 0) -> sf.Splats:
    """A blob of n splats with scales, opacities and SH spreads like a trained scene's."""
    g = torch.Generator().manual_seed(seed)
    means = torch.randn(n, 3, generator=g) * torch.tensor([1.0, 0.6, 1.0])
    quats = torch.randn(n, 4, generator=g)
    log_scales = torch.randn(n, 3, generator=g) * 0.6 - 4.5
    logits = torch.randn(n, generator=g) * 2.0 + 1.0
    sh = torch.randn(n, 16, 3, generator=g) * 0.1
    sh[:, 0] = torch.randn(n, 3, generator=g) * 0.8
    return sf.Splats(means=means, quats=quats, log_scales=log_scales, opacity_logits=logits, sh=sh)


def load_scene(path: Path) -> tuple[sf.Splats, str]:
    try:
        return sf.load(path), path.name
    except Exception as e:  # noqa: BLE001 - any reader failure falls back to the synthetic stand-in
        print(f"# sf.load({path.name}) failed ({type(e).__name__}: {e}); using a synthetic scene")
        return synthetic_scene(), f"synthetic-{SYNTHETIC_N}"


def median_time(fn, repeats: int) -> tuple[float, float]:
    """Median wall and process-CPU seconds per call; CPU time shows the work done when other jobs
    share the cores (then wall time over-states it)."""
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print a JSON object instead of a table row")
    args = ap.parse_args()

    splats, scene_name = load_scene(args.scene)
    cam = sf.orbit_cameras(splats, 1, args.width, args.height)[0]
    leaf = splats.requires_grad_()
    target = sf.render(splats, cam).rgb.detach() * 0.9

    def forward() -> None:
        with torch.no_grad():
            sf.render(splats, cam)

    def forward_backward() -> None:
        for t in leaf.tensors().values():
            t.grad = None
        out = sf.render(leaf, cam)
        (out.rgb - target).abs().mean().backward()

    fwd, fwd_cpu = median_time(forward, args.repeats)
    fwd_bwd, fwd_bwd_cpu = median_time(forward_backward, args.repeats)
    out = sf.render(splats, cam)
    result = {
        "scene": scene_name, "n_splats": len(splats), "width": args.width, "height": args.height,
        "n_visible": out.n_visible, "n_blends": out.n_blends,
        "forward_s": round(fwd, 4), "forward_backward_s": round(fwd_bwd, 4),
        "forward_cpu_s": round(fwd_cpu, 4), "forward_backward_cpu_s": round(fwd_bwd_cpu, 4),
        "threads": numba.get_num_threads(), "load_avg_1min": os.getloadavg()[0],
    }
    if args.json:
        print(json.dumps(result))
        return
    print("| scene | splats | size | visible | blends/frame | forward (s) | forward+backward (s) "
          "| CPU s: fwd / fwd+bwd | load |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    print(f"| {scene_name} | {len(splats):,} | {args.width}x{args.height} | {out.n_visible:,} | "
          f"{out.n_blends:,} | {fwd:.3f} | {fwd_bwd:.3f} | {fwd_cpu:.2f} / {fwd_bwd_cpu:.2f} "
          f"| {result['load_avg_1min']:.1f} |")


if __name__ == "__main__":
    main()
