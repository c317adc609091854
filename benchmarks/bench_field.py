"""Benchmark: ``invert(sample(s))`` against ``s`` on the shared scenes, SH degrees 0-3.

Per scene, degree and field precision (float64, the default, and float32, what a float32 network sees):
parameter agreement (covariance relative to the largest variance, sorted log-scales, SH, opacity
logits, means) and, when the renderer exists, PSNR through ``compare_scenes(orig, inverted,
orbit_cameras(orig, views, 640, 480))``; then the time of sample and of invert per 100k Gaussians on real
scenes (SH 3: ``tile_lod1_sh3.ply``, SH 0: ``biker.compressed.ply``), float64 and float32 fields.

Bars (docs/FIELD.md): PSNR >= 60 dB on every scene and degree (float64 fields); SH to ~1e-5.

    .venv/bin/python benchmarks/bench_field.py [--views 8] [--no-render] [--json] [--scenes a.ply ...]
    .venv/bin/python benchmarks/bench_field.py --timing-only [--timing-splats 20000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numba
import torch

import splatfield as sf
from splatfield.field import invert, sample

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("SPLATFIELD_DATA", ROOT.parent / "shared" / "data")) / "scenes"


def param_errors(a: sf.Splats, b: sf.Splats) -> dict:
    """Max abs differences of b against a, computed in float64; opacity logits compared where finite."""
    a, b = a.to(dtype=torch.float64), b.to(dtype=torch.float64)
    size2 = (2 * a.log_scales.amax(-1)).exp()[:, None, None]
    finite = torch.isfinite(a.opacity_logits) & torch.isfinite(b.opacity_logits)
    return {
        "means": float((a.means - b.means).abs().max()),
        "cov_rel": float(((a.covariances - b.covariances).abs() / size2).max()),
        "log_scales": float((a.log_scales.sort(-1, descending=True).values - b.log_scales).abs().max()),
        "sh": float((a.sh - b.sh).abs().max()),
        "opacity": float((a.opacities - b.opacities).abs().max()),
        "opacity_logit": float((a.opacity_logits - b.opacity_logits)[finite].abs().max()),
    }


def psnr(a: sf.Splats, b: sf.Splats, views: int) -> float | None:
    try:
        from splatfield.compare import compare_scenes
        from splatfield.render import render  # noqa: F401  (only checks that the renderer exists)
    except ImportError:
        return None
    return compare_scenes(a, b, sf.orbit_cameras(a, views, 640, 480)).psnr


# real scenes for the timing table: (file, SH degree timed); tile_lod1 is SH 3 throughout, biker SH 0
TIMING_SCENES = (("tile_lod1_sh3.ply", 3), ("biker.compressed.ply", 0))


def timing(n: int = 20_000, repeats: int = 3) -> list[dict]:
    """Median seconds per 100k Gaussians of ``sample`` and ``invert``, per timing scene, degree and field dtype.

    Wall-clock and process CPU time (all threads): on a loaded machine the wall time mostly measures the
    wait for a core, the CPU time what the work costs. Up to ``n`` Gaussians of each scene (fewer if the
    scene is smaller); the first call of each kind is a warm-up (numba compilation or cache load).
    """
    rows = []
    for name, degree in TIMING_SCENES:
        path = DATA / name
        if not path.exists():
            print(f"skipped {name}: not found in {DATA}")
            continue
        s = sf.load(path).with_sh_degree(degree)[:n]
        for dtype in (torch.float64, torch.float32):
            invert(sample(s[:64], dtype=dtype))
            times: dict[str, list[float]] = {"sample_s": [], "sample_cpu_s": [], "invert_s": [], "invert_cpu_s": []}
            for _ in range(repeats):
                w0, c0 = time.perf_counter(), time.process_time()
                f = sample(s, dtype=dtype)
                w1, c1 = time.perf_counter(), time.process_time()
                invert(f)
                w2, c2 = time.perf_counter(), time.process_time()
                for key, value in (("sample_s", w1 - w0), ("sample_cpu_s", c1 - c0), ("invert_s", w2 - w1),
                                   ("invert_cpu_s", c2 - c1)):
                    times[key].append(value)
            rows.append({"scene": name, "degree": degree, "field": str(dtype).removeprefix("torch."), "n": len(s),
                         **{key: statistics.median(v) * 1e5 / len(s) for key, v in times.items()}})
    return rows


def print_timing(rows: list[dict]) -> None:
    print(f"\ntorch threads {torch.get_num_threads()}, numba threads {numba.get_num_threads()}; "
          "seconds per 100k Gaussians (median; CPU = process time of all threads)")
    print("\n| scene | SH | field | N timed | sample wall | sample CPU | invert wall | invert CPU |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['degree']} | {r['field']} | {r['n']} | {r['sample_s']:.3f} | "
              f"{r['sample_cpu_s']:.3f} | {r['invert_s']:.3f} | {r['invert_cpu_s']:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", type=Path, default=None)
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--timing-splats", type=int, default=20_000, help="Gaussians per scene timed")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per case (median reported)")
    ap.add_argument("--timing-only", action="store_true", help="only the timing table")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.timing_only:
        rows = timing(args.timing_splats, args.repeats)
        if args.json:
            print(json.dumps(rows, indent=1))
        else:
            print_timing(rows)
        return
    paths = args.scenes if args.scenes is not None else sorted(DATA.glob("*"))
    rows = []
    for path in paths:
        try:
            scene = sf.load(path)
        except Exception as e:  # noqa: BLE001 - readers for some formats may not exist yet
            print(f"skipped {path.name}: {type(e).__name__}: {e}")
            continue
        cases = [(path.name, degree, scene.with_sh_degree(degree)) for degree in range(scene.sh_degree + 1)]
        if scene.sh_degree > 0 and not scene.sh[:, 1:].any():
            # flat scenes whose higher bands are all zero: also try real view dependence (std 0.05, about
            # fruit_drops_sh3.ply's mean |coefficient|), the case where thin splats lose it in float32
            g = torch.Generator().manual_seed(0)
            sh = scene.sh.clone()
            sh[:, 1:] = torch.randn(sh[:, 1:].shape, generator=g) * 0.05
            cases.append((path.name + " +SH", scene.sh_degree, scene.replace(sh=sh)))
        for name, degree, orig in cases:
            for dtype in (torch.float64, torch.float32):
                t0 = time.perf_counter()
                back = invert(sample(orig, dtype=dtype), dtype=orig.dtype)
                elapsed = time.perf_counter() - t0
                row = {"scene": name, "n": len(orig), "degree": degree,
                       "field": str(dtype).removeprefix("torch."), "seconds": elapsed,
                       **param_errors(orig, back)}
                row["psnr"] = None if args.no_render else psnr(orig, back, args.views)
                rows.append(row)
                if not args.json:  # progress on stderr: stdout is the markdown report
                    print(json.dumps(row), file=sys.stderr, flush=True)
    result = {"rows": rows, "timing_per_100k": timing(args.timing_splats, args.repeats)}
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print("\n| scene | N | SH | field | PSNR (dB) | max SH err | max cov err / size^2 | max log-scale err |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        p = "n/a" if r["psnr"] is None else f"{r['psnr']:.2f}"
        print(f"| {r['scene']} | {r['n']} | {r['degree']} | {r['field']} | {p} | {r['sh']:.1e} | "
              f"{r['cov_rel']:.1e} | {r['log_scales']:.1e} |")
    print_timing(result["timing_per_100k"])


if __name__ == "__main__":
    main()
