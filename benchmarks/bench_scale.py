"""Scale-out bars on this machine: batches on Ray against a local process pool, and scenes larger than memory.

Usage: python benchmarks/bench_scale.py [--splats-convert N] [--splats-codec N] [--scenes N] [--codec-chunks]

- Ray overhead: ``splatfield batch info`` over ``--scenes`` (100) small generated scenes with ``--engine local``
  and ``--engine ray`` (each twice, the faster run kept; the ray run includes starting and stopping the local Ray
  instance), and ``batch reconstruct`` over 8 scenes with both engines, outputs compared byte for byte.
- Conversion in bounded memory: a generated SH-3 PLY of ``--splats-convert`` (20M, ~5 GB) splats converted to
  SPZ, compressed PLY and back, each ``splatfield convert`` a process of its own whose peak resident memory
  (ru_maxrss) is reported.
- Encode / reconstruct in bounded memory: the same for ``splatfield encode`` and ``reconstruct`` of a
  ``--splats-codec`` (2M) splat SH-3 scene with the default model (sfvae-sh3).
- ``--codec-chunks``: instead, reconstruct of a 100k-splat SH-3 scene at codec chunk sizes 1024 / 4096 / 16384
  (twice each), the measurement behind ``splatfield.vae.codec.DEFAULT_CHUNK``.

Generated files go to a temporary folder under ``$SPLATFIELD_SCRATCH`` (default: the system's), removed after.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Runs a command and prints its peak resident memory: ru_maxrss of RUSAGE_CHILDREN covers only that command.
_PEAK = ("import resource, subprocess, sys; rc = subprocess.call(sys.argv[1:]); "
         "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(rc)")


def peak_run(args: list[str]) -> tuple[float, float]:
    """(seconds, peak resident MB) of ``splatfield ARGS`` run as its own process."""
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", _PEAK, sys.executable, "-m", "splatfield", *args],
                         capture_output=True, text=True, cwd=ROOT)
    if res.returncode != 0:
        raise RuntimeError(f"`splatfield {' '.join(args)}` failed: {res.stderr.strip()[-800:]}")
    return time.perf_counter() - t, int(res.stdout.strip().splitlines()[-1]) / 1024


def timed(args: list[str], ok_status: tuple[int, ...] = (0,)) -> float:
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "splatfield", *args], capture_output=True, text=True, cwd=ROOT)
    if res.returncode not in ok_status:
        raise RuntimeError(f"`splatfield {' '.join(args)}` failed: {res.stderr.strip()[-800:]}")
    return time.perf_counter() - t


def generate(path: Path, n: int, degree: int = 3, seed: int = 0) -> None:
    """A random scene of ``n`` splats written a chunk at a time (memory stays that of one chunk)."""
    from splatfield.example import random_splats
    from splatfield.io.ply import ChunkWriter

    step = 1 << 18
    with ChunkWriter(path, n, degree) as out:
        for i, start in enumerate(range(0, n, step)):
            s = random_splats(min(step, n - start), degree, seed=seed + i)
            out.append(s.replace(means=s.means * 3.0))


def ray_overhead(tmp: Path, scenes: int) -> list[str]:
    folder = tmp / "small"
    folder.mkdir()
    for i in range(scenes):
        generate(folder / f"scene{i:03d}.ply", 2000, 0, seed=i)
    seconds = {}
    for engine in ("local", "ray"):
        runs = []
        for attempt in range(2):
            out = tmp / f"info_{engine}_{attempt}"
            runs.append(timed(["batch", "info", str(folder), "--out", str(out), "--engine", engine]))
        seconds[engine] = min(runs)
    eight = tmp / "eight"
    eight.mkdir()
    for i in range(8):
        generate(eight / f"scene{i}.ply", 3000 + 500 * i, 3, seed=100 + i)
    recon = {e: timed(["batch", "reconstruct", str(eight), "--out", str(tmp / f"recon_{e}"), "--engine", e])
             for e in ("local", "ray")}
    same = all((tmp / "recon_local" / p.name).read_bytes() == (tmp / "recon_ray" / p.name).read_bytes()
               for p in eight.iterdir())
    ratio = seconds["ray"] / seconds["local"]
    return [
        "### Ray against the local process pool",
        "",
        "| batch | `--engine local` (s) | `--engine ray` (s) | ray / local | bar |",
        "|---|---|---|---|---|",
        f"| `splatfield batch info` over {scenes} scenes of 2,000 splats | {seconds['local']:.1f} | "
        f"{seconds['ray']:.1f} | {ratio:.2f} | <= 2 ({'met' if ratio <= 2 else 'missed'}) |",
        f"| `splatfield batch reconstruct` over 8 SH-3 scenes of 3,000-6,500 splats | {recon['local']:.1f} | "
        f"{recon['ray']:.1f} | {recon['ray'] / recon['local']:.2f} | outputs byte-identical: "
        f"{'yes' if same else 'NO'} |",
        "",
        f"Both engines run {os.cpu_count()} tasks at a time (one per core); each wall time is the whole command "
        "(Python start-up, the pool's or Ray's start and stop included), the faster of two runs for `info`.",
        "",
    ]


def memory_table(title: str, rows: list[tuple[str, float, float]]) -> list[str]:
    out = [title, "", "| command | seconds | peak memory (MB) | bar (< 2048 MB) |", "|---|---|---|---|"]
    out += [f"| `{cmd}` | {s:.0f} | {mb:,.0f} | {'met' if mb < 2048 else 'missed'} |" for cmd, s, mb in rows]
    return out + [""]


def conversion(tmp: Path, n: int) -> list[str]:
    src = tmp / "big.ply"
    t = time.perf_counter()
    generate(src, n)
    made = time.perf_counter() - t
    rows = []
    for args in (["convert", "big.ply", "big.spz"], ["convert", "big.ply", "big.compressed.ply"],
                 ["convert", "big.spz", "back.ply"], ["info", "big.spz"]):
        full = [str(tmp / a) if a.startswith(("big", "back")) else a for a in args]
        seconds, mb = peak_run(full)
        rows.append(("splatfield " + " ".join(args), seconds, mb))
    size = src.stat().st_size / 1e9
    return memory_table(f"### Converting a {n:,}-splat SH-3 scene ({size:.1f} GB of PLY, generated in {made:.0f} s)",
                        rows)


def codec(tmp: Path, n: int) -> list[str]:
    src = tmp / "codec.ply"
    generate(src, n, seed=7)
    rows = []
    for args in (["encode", "codec.ply", "codec.latents.npz"], ["reconstruct", "codec.ply", "codec_recon.ply"]):
        full = [str(tmp / a) if a.startswith("codec") else a for a in args]
        seconds, mb = peak_run(full)
        rows.append(("splatfield " + " ".join(args), seconds, mb))
    return memory_table(f"### Encoding and reconstructing a {n:,}-splat SH-3 scene (model sfvae-sh3)", rows)


def codec_chunks(tmp: Path) -> list[str]:
    src = tmp / "chunks.ply"
    generate(src, 100_000, seed=9)
    script = ("import sys; from splatfield import vae; from splatfield.vae.files import reconstruct_file; "
              "reconstruct_file(vae.load('sfvae-sh3', chunk_size=int(sys.argv[1])), sys.argv[2], sys.argv[3])")
    lines = ["### Codec chunk size (reconstruct, 100,000 SH-3 splats)", "",
             "| chunk | seconds (two runs) | peak memory MB (two runs) |", "|---|---|---|"]
    for chunk in (1024, 4096, 16384):
        runs = []
        for _ in range(2):
            t = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", _PEAK, sys.executable, "-c", script, str(chunk), str(src),
                                  str(tmp / "out.ply")], capture_output=True, text=True, cwd=ROOT, check=True)
            runs.append((time.perf_counter() - t, int(res.stdout.strip().splitlines()[-1]) / 1024))
        lines.append(f"| {chunk} | {runs[0][0]:.0f}, {runs[1][0]:.0f} | {runs[0][1]:,.0f}, {runs[1][1]:,.0f} |")
    return lines + [""]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--splats-convert", type=int, default=20_000_000)
    p.add_argument("--splats-codec", type=int, default=2_000_000)
    p.add_argument("--scenes", type=int, default=100)
    p.add_argument("--codec-chunks", action="store_true")
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="splatfield-scale-", dir=os.environ.get("SPLATFIELD_SCRATCH")))
    try:
        if a.codec_chunks:
            lines = codec_chunks(tmp)
        else:
            lines = ray_overhead(tmp, a.scenes)
            lines += conversion(tmp, a.splats_convert)
            for f in tmp.glob("big*"):
                f.unlink()
            lines += codec(tmp, a.splats_codec)
        print("\n".join(lines))
        print(json.dumps({"cpu_count": os.cpu_count()}), file=sys.stderr)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
