"""Zero-shot bars of the embedding models: ``splatfield reconstruct`` + ``splatfield compare`` on real scenes.

For every (scene, model) pair this runs the two commands exactly as a user would, as subprocesses:

    splatfield reconstruct SCENE OUT.ply --model MODEL      (wall time and peak RSS of that process)
    splatfield compare SCENE OUT.ply --json                 (8 orbit views at 640x480, framed on SCENE)

and then times encode and decode separately in-process on the largest scene (Gaussians per second).
Models are the shipped ones (``--model-dir`` points at a folder of other ``NAME.safetensors`` instead).

Bars (issue 3): sfvae-sh0 on biker.compressed.ply >= 40 dB and LPIPS <= 0.01; sfvae-sh3 on
tile_lod1_sh3.ply and fruit_drops_sh3.ply >= 32 dB; reconstruct of biker <= 60 s wall, <= 4 GB peak.

    .venv/bin/python benchmarks/bench_zeroshot.py [--json] [--model-dir DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

import splatfield as sf
from splatfield import vae

REPO = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "splatfield"]
# (scene, models); every model runs at the codec's default precision ("auto": bfloat16 matrix products where
# the CPU has bfloat16 units), and the speed case runs once more in float32 to show what bfloat16 costs.
CASES = (
    ("biker.compressed.ply", ("sfvae-sh0", "param-sh0")),
    ("tile_lod1_sh3.ply", ("sfvae-sh3", "param-sh3")),
    ("fruit_drops_sh3.ply", ("sfvae-sh3", "param-sh3")),
)
PSNR_BARS = {("biker.compressed.ply", "sfvae-sh0"): 40.0, ("tile_lod1_sh3.ply", "sfvae-sh3"): 32.0,
             ("fruit_drops_sh3.ply", "sfvae-sh3"): 32.0}
LPIPS_BARS = {("biker.compressed.ply", "sfvae-sh0"): 0.01}
SPEED_SCENE, SPEED_MODEL, SPEED_BAR_S, MEMORY_BAR_BYTES = "biker.compressed.ply", "sfvae-sh0", 60.0, 4 << 30


def run_measured(cmd: list[str]) -> tuple[float, int]:
    """Run ``cmd``; (wall seconds, peak RSS bytes of that process). Its stderr (progress bars) goes to a file."""
    with tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{err.read().decode()[-2000:]}")
    return wall, usage.ru_maxrss * 1024


def compare(a: Path, b: Path) -> dict:
    out = subprocess.run([*CLI, "compare", str(a), str(b), "--json"], cwd=REPO, check=True, capture_output=True,
                         text=True)
    return json.loads(out.stdout)


def codec_rates(scene: Path, model: str) -> dict:
    splats = sf.load(scene)
    codec = vae.load(model)
    codec.encode(splats[:2048])  # warm-up: numba kernels, allocator
    t0 = time.perf_counter()
    latents = codec.encode(splats)
    t1 = time.perf_counter()
    codec.decode(latents)
    t2 = time.perf_counter()
    return {"scene": scene.name, "model": model, "count": len(splats),
            "encode_per_s": len(splats) / (t1 - t0), "decode_per_s": len(splats) / (t2 - t1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--model-dir", type=Path, default=None, help="folder of NAME.safetensors to use instead")
    args = ap.parse_args()
    data = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data")) / "scenes"

    def model_ref(name: str) -> str:
        return str(args.model_dir / f"{name}.safetensors") if args.model_dir else name

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for scene_name, models in CASES:
            scene = data / scene_name
            if not scene.exists():
                print(f"skipping {scene_name}: not in {data}", file=sys.stderr)
                continue
            runs = [(m, "auto") for m in models]
            if scene_name == SPEED_SCENE:
                runs.append((SPEED_MODEL, "float32"))
            for model, precision in runs:
                out = Path(tmp) / f"{scene.stem}.{model}.{precision}.ply"
                wall, peak = run_measured([*CLI, "reconstruct", str(scene), str(out), "--model", model_ref(model),
                                           "--precision", precision])
                res = compare(scene, out)
                rows.append({"scene": scene_name, "model": model, "precision": precision, "psnr": res["psnr"],
                             "ssim": res["ssim"], "lpips": res["lpips"], "reconstruct_s": wall,
                             "peak_rss_bytes": peak})
    rates = codec_rates(data / SPEED_SCENE, model_ref(SPEED_MODEL)) if (data / SPEED_SCENE).exists() else None

    bars = {}
    for r in (r for r in rows if r["precision"] == "auto"):
        key = (r["scene"], r["model"])
        if key in PSNR_BARS:
            bars[f"{r['model']} {r['scene']} PSNR >= {PSNR_BARS[key]}"] = r["psnr"] >= PSNR_BARS[key]
        if key in LPIPS_BARS:
            bars[f"{r['model']} {r['scene']} LPIPS <= {LPIPS_BARS[key]}"] = r["lpips"] <= LPIPS_BARS[key]
        if key == (SPEED_SCENE, SPEED_MODEL):
            bars[f"reconstruct {SPEED_SCENE} <= {SPEED_BAR_S:.0f} s"] = r["reconstruct_s"] <= SPEED_BAR_S
            bars[f"reconstruct {SPEED_SCENE} peak <= 4 GB"] = r["peak_rss_bytes"] <= MEMORY_BAR_BYTES
    result = {"rows": rows, "codec_rates": rates, "bars": bars, "threads": torch.get_num_threads(),
              "cpus": os.cpu_count()}
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"Zero-shot round trips (`splatfield reconstruct` then `splatfield compare --json`: 8 orbit views, "
          f"640x480; {os.cpu_count()} CPUs)\n")
    print(f"Codec precision `auto` is {vae.load(model_ref(SPEED_MODEL)).precision} on this CPU.\n")
    print("| scene | model | precision | PSNR (dB) | SSIM | LPIPS | reconstruct wall (s) | peak RSS (MB) |")
    print("|---|---|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['scene']} | {r['model']} | {r['precision']} | {r['psnr']:.2f} | {r['ssim']:.4f} "
              f"| {r['lpips']:.4f} | {r['reconstruct_s']:.1f} | {r['peak_rss_bytes'] / 1e6:.0f} |")
    if rates:
        print(f"\n{rates['model']} on {rates['scene']} ({rates['count']} Gaussians, in-process, after warm-up): "
              f"encode {rates['encode_per_s']:.0f} Gaussians/s, decode {rates['decode_per_s']:.0f} Gaussians/s")
    print("\nBars:\n")
    for name, ok in bars.items():
        print(f"- {name}: {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
