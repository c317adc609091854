"""Benchmark of the CPU renderer: forward and forward+backward on the biker scene at 1280x720, then
the peak memory of forward+backward on biker and on a generated 3M-splat scene.

    .venv/bin/python benchmarks/bench_render.py [--scene PATH] [--repeats 5] [--json]
        [--big-n 3000000] [--big-width 960] [--big-height 540] [--big-threads 8] [--no-memory]

Uses ``sf.load`` on the scene file (default: biker under ``$SPLATFIELD_DATA``, else ../shared/data
beside the checkout); if no reader handles it yet, a synthetic scene of the same
size (152,746 splats, SH degree 3) stands in. Prints markdown tables (or JSON with --json).
Timings are medians over ``--repeats`` runs after one warm-up run (which also compiles numba
kernels on a first use).

Memory: each case runs in a fresh subprocess (numba's allocations are invisible to tracemalloc), which
warms the kernels up on a small scene, resets the process's peak-RSS mark (``/proc/self/clear_refs``)
once the scene is built and then reports VmHWM - VmRSS over one forward+backward: the most memory the
step added, whatever allocated it. Beside it: what the backward's gradient scratch was before it was
bounded (one float64 (M, 10) copy per numba thread, M = visible splats) and what it is now. The
generated case runs at 960x540 so that it stays within a couple of minutes on 2 cores, once with
numba's default threads and once with ``--big-threads`` (8: more threads than these 2 cores, which
is what makes the old scratch grow; its times are then oversubscribed, not a speed figure).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numba
import torch

import splatfield as sf
from splatfield.render import project_gaussians

DATA = Path(os.environ.get("SPLATFIELD_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
DEFAULT_SCENE = DATA / "scenes" / "biker.compressed.ply"
SYNTHETIC_N = 152_746
BIG_N = 3_000_000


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


def _status_kib(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise KeyError(field)


def _measured(fn) -> tuple[float, float, float]:
    """Wall seconds, process-CPU seconds and MiB of peak RSS that ``fn()`` added."""
    gc.collect()
    Path("/proc/self/clear_refs").write_text("5")  # VmHWM := VmRSS (Linux >= 4.0)
    rss0 = _status_kib("VmRSS")
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall, cpu, (_status_kib("VmHWM") - rss0) / 1024


def memory_case(scene: str, width: int, height: int, repeats: int) -> dict:
    """Peak RSS added and time of one forward+backward, and of the rasteriser's backward alone; run in
    a fresh process (see the module docstring).

    ``scene``: a scene path, or ``synthetic:N`` for :func:`synthetic_scene` with N splats.
    """
    # compile / load every kernel on a small scene first, so that their one-time memory is not counted
    warm = synthetic_scene(2000, seed=1).requires_grad_()
    warm_cam = sf.orbit_cameras(warm, 1, 64, 48)[0]
    sf.render(warm, warm_cam).rgb.sum().backward()
    if scene.startswith("synthetic:"):
        n = int(scene.split(":")[1])
        splats, name = synthetic_scene(n), f"synthetic-{n:,}"
    else:
        splats, name = load_scene(Path(scene))
    cam = sf.orbit_cameras(splats, 1, width, height)[0]
    leaf = splats.requires_grad_()
    with torch.no_grad():
        target = sf.render(splats, cam).rgb * 0.9

    raster = importlib.import_module("splatfield.render.rasterize")
    plans: list = []
    if hasattr(raster, "plan_backward"):  # the backward's own account of its scratch, where it keeps one
        real_plan = raster.plan_backward
        raster.plan_backward = lambda *a, **k: plans.append(real_plan(*a, **k)) or plans[-1]

    full, n_visible = [], 0
    for _ in range(repeats):
        for t in leaf.tensors().values():
            t.grad = None

        def step() -> None:
            nonlocal n_visible
            out = sf.render(leaf, cam)
            (out.rgb - target).abs().mean().backward()
            n_visible = out.n_visible

        full.append(_measured(step))
    # the rasteriser's backward alone: its inputs are leaves, so nothing else runs in it
    with torch.no_grad():
        proj = project_gaussians(splats, cam)
    inputs = [t.detach().requires_grad_() for t in (proj.means2d, proj.conics, proj.opacities, proj.colors,
                                                    proj.depths)]
    raster_bwd = []
    for _ in range(repeats):
        out = raster.rasterize_gaussians(*inputs, proj.radii, width, height, torch.zeros(3, dtype=torch.float64))
        loss = (out.rgb - target).abs().mean()
        raster_bwd.append(_measured(loss.backward))
        del out, loss
        for t in inputs:
            t.grad = None
    threads = numba.get_num_threads()

    def med(runs: list, i: int) -> float:
        return round(statistics.median(r[i] for r in runs), 3)

    result = {
        "scene": name, "n_splats": len(splats), "width": width, "height": height, "n_visible": n_visible,
        "threads": threads, "forward_backward_s": med(full, 0), "forward_backward_cpu_s": med(full, 1),
        "forward_backward_peak_mib": round(max(r[2] for r in full), 1),
        "raster_backward_s": med(raster_bwd, 0), "raster_backward_cpu_s": med(raster_bwd, 1),
        "raster_backward_peak_mib": round(max(r[2] for r in raster_bwd), 1),
        "old_scratch_mib": round(threads * n_visible * 10 * 8 / 2**20, 1),
        "old_scratch_32_threads_mib": round(32 * n_visible * 10 * 8 / 2**20, 1),
        "load_avg_1min": os.getloadavg()[0],
    }
    if plans:
        plan = plans[-1]
        result.update(new_scratch_mib=round(plan.scratch_nbytes / 2**20, 1), passes=plan.n_passes,
                      intersections=plan.n_intersections)
    return result


def run_memory_case(scene: str, width: int, height: int, repeats: int, threads: int | None = None) -> dict:
    """:func:`memory_case` in a fresh process, with ``threads`` numba threads (default: numba's own)."""
    cmd = [sys.executable, __file__, "--memory-child", scene, "--width", str(width), "--height", str(height),
           "--repeats", str(repeats)]
    env = dict(os.environ)
    if threads:
        env["NUMBA_NUM_THREADS"] = str(threads)
    res = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    return json.loads(res.stdout.strip().splitlines()[-1])


def print_memory_table(rows: list[dict]) -> None:
    print("\nMemory, one fresh process per row. Peak RSS added (VmHWM - VmRSS at the start) by a whole "
          "forward+backward of `sf.render`, and by the rasteriser's backward alone (projected splats as "
          "leaves). Gradient scratch of that backward: before the bound, one float64 (visible, 10) copy per "
          "numba thread (shown also for 32 threads); now, a buffer of at most 2^20 rows x 10 float64 plus "
          "per-tile state when the scene takes several passes. Times: wall (process CPU).\n")
    print("| scene | splats | size | threads | fwd+bwd s | fwd+bwd peak added (MiB) | raster bwd s "
          "| raster bwd peak added (MiB) | old scratch (MiB) | old at 32 threads (MiB) | new scratch (MiB) "
          "| passes | intersections | load |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        new = (f"{r['new_scratch_mib']:.1f} | {r['passes']} | {r['intersections']:,}" if "passes" in r
               else "- | - | -")
        print(f"| {r['scene']} | {r['n_splats']:,} | {r['width']}x{r['height']} | {r['threads']} "
              f"| {r['forward_backward_s']:.2f} ({r['forward_backward_cpu_s']:.2f}) "
              f"| {r['forward_backward_peak_mib']:.0f} "
              f"| {r['raster_backward_s']:.2f} ({r['raster_backward_cpu_s']:.2f}) "
              f"| {r['raster_backward_peak_mib']:.0f} | {r['old_scratch_mib']:.0f} "
              f"| {r['old_scratch_32_threads_mib']:.0f} | {new} | {r['load_avg_1min']:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print a JSON object instead of tables")
    ap.add_argument("--big-n", type=int, default=BIG_N, help="splats of the generated memory case")
    ap.add_argument("--big-width", type=int, default=960)
    ap.add_argument("--big-height", type=int, default=540)
    ap.add_argument("--big-threads", type=int, default=8,
                    help="numba threads of a second run of the generated case, to show what grows with "
                         "threads (more threads than cores is allowed: only its memory column means much); "
                         "0 skips it")
    ap.add_argument("--no-memory", action="store_true", help="skip the peak-memory cases")
    ap.add_argument("--memory-child", metavar="SCENE", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        print(json.dumps(memory_case(args.memory_child, args.width, args.height, args.repeats)))
        return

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
    memory = []
    if not args.no_memory:
        big = f"synthetic:{args.big_n}"
        memory = [run_memory_case(str(args.scene), args.width, args.height, 3),
                  run_memory_case(big, args.big_width, args.big_height, 1)]
        if args.big_threads and args.big_threads != numba.get_num_threads():
            memory.append(run_memory_case(big, args.big_width, args.big_height, 1, args.big_threads))
    if args.json:
        print(json.dumps({**result, "memory": memory}))
        return
    print("| scene | splats | size | visible | blends/frame | forward (s) | forward+backward (s) "
          "| CPU s: fwd / fwd+bwd | load |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    print(f"| {scene_name} | {len(splats):,} | {args.width}x{args.height} | {out.n_visible:,} | "
          f"{out.n_blends:,} | {fwd:.3f} | {fwd_bwd:.3f} | {fwd_cpu:.2f} / {fwd_bwd_cpu:.2f} "
          f"| {result['load_avg_1min']:.1f} |")
    if memory:
        print_memory_table(memory)


if __name__ == "__main__":
    main()
