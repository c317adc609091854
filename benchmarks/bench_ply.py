"""Benchmark: graphdeco PLY reading, ``splatfield.load`` (torch tensors) vs ``gsply.plyread`` (numpy).

Files: the shared scenes (when present) and a generated SH-3 scene (default 1M splats, 248 MB, written to a
temporary folder with splatfield's writer). Each reader is timed on each file in a fresh process of its own
(two warm-up reads, then ``--runs`` timed reads; the median is reported), with the file warm in the page
cache: a long-lived process whose heap already holds large freed blocks serves small reads without page
faults, which changed the small-file ratios by up to 2.5x depending on what ran before, so neither reader
inherits the other's (or the generator's) heap. Peak memory of loading the generated file is measured
in a fresh subprocess per reader: RSS high-water mark (``VmHWM``, else ``ru_maxrss``) after the load minus the
mark after imports and a warm-up load of a tiny file (numba's cached kernel is loaded by then).

Bars: splatfield reads at least as fast as gsply on every file; its peak memory is under 2x the file size.

    .venv/bin/python benchmarks/bench_ply.py [--runs 5] [--splats 1000000] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import splatfield as sf
from splatfield.example import random_splats
from splatfield.io import ply

REPO = Path(__file__).resolve().parents[1]
SCENES = ("fruit_drops_sh3.ply", "tile_lod1_sh3.ply", "tile_lod2_sh3.ply")

_TIMING_PROBE = """
import json, statistics, sys, time
reader, path, runs = sys.argv[1], sys.argv[2], int(sys.argv[3])
if reader == "splatfield":
    import splatfield as sf
    load = sf.load
else:
    import gsply
    load = gsply.plyread
for _ in range(2):
    load(path)
times = []
for _ in range(runs):
    start = time.perf_counter()
    result = load(path)
    times.append(time.perf_counter() - start)
    del result
print(json.dumps({"median_s": statistics.median(times)}))
"""

# VmHWM (this process's RSS high-water mark) where /proc exists: ru_maxrss of a child started by a process
# that has been big already reports the parent's high-water mark on Linux.
_MEMORY_PROBE = """
import json, resource, sys
def high_water():
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
reader, path, tiny = sys.argv[1:4]
if reader == "splatfield":
    import splatfield as sf
    load = sf.load
else:
    import gsply
    load = gsply.plyread
load(tiny)
base = high_water()
result = load(path)
peak = high_water()
print(json.dumps({"peak_increase_bytes": (peak - base) * 1024}))
"""


def _probe(script: str, *args: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", script, *args],
        check=True, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(REPO / "src")},
    )
    return json.loads(out.stdout)


def _median_seconds(reader: str, path: Path, runs: int) -> float:
    return _probe(_TIMING_PROBE, reader, str(path), str(runs))["median_s"]


def _peak_memory(reader: str, path: Path, tiny: Path) -> int:
    return _probe(_MEMORY_PROBE, reader, str(path), str(tiny))["peak_increase_bytes"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=21, help="reads per reader and file (median reported)")
    parser.add_argument("--splats", type=int, default=1_000_000, help="splats in the generated SH-3 file")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a markdown table")
    args = parser.parse_args()

    data = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data")) / "scenes"
    files = [data / name for name in SCENES if (data / name).exists()]
    with tempfile.TemporaryDirectory() as tmp:
        generated = Path(tmp) / f"generated_{args.splats}_sh3.ply"
        ply.write(random_splats(args.splats, 3, seed=0), generated)
        tiny = Path(tmp) / "tiny.ply"
        ply.write(random_splats(2, 0, seed=0), tiny)
        files.append(generated)

        rows = []
        for path in files:
            sf.load(path)  # warms the page cache (and numba's on-disk kernel cache)
            ours = _median_seconds("splatfield", path, args.runs)
            theirs = _median_seconds("gsply", path, args.runs)
            rows.append({
                "file": path.name, "splats": len(sf.load(path)), "bytes": path.stat().st_size,
                "splatfield_s": ours, "gsply_s": theirs, "speedup": theirs / ours,
            })
        size = generated.stat().st_size
        memory = {}
        for reader in ("splatfield", "gsply"):
            peak = _peak_memory(reader, generated, tiny)
            memory[reader] = {"peak_increase_bytes": peak, "x_file_size": peak / size}

    result = {
        "reads": rows, "memory": {"file": generated.name, "bytes": size, **memory},
        "bars_met": {
            "speed": all(r["speedup"] >= 1 for r in rows),
            "memory": memory["splatfield"]["x_file_size"] < 2,
        },
        "runs": args.runs, "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"PLY read, median of {args.runs} runs in a fresh process per reader and file, warm page cache "
          f"({os.cpu_count()} CPUs)\n")
    print("| file | splats | MB | splatfield.load (ms) | gsply.plyread (ms) | speedup |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['file']} | {r['splats']} | {r['bytes'] / 1e6:.1f} | {r['splatfield_s'] * 1e3:.1f} "
              f"| {r['gsply_s'] * 1e3:.1f} | {r['speedup']:.2f}x |")
    print(f"\nPeak memory loading {generated.name} ({size / 1e6:.0f} MB) in a fresh process:\n")
    print("| reader | peak RSS increase (MB) | x file size |")
    print("|---|---:|---:|")
    for reader, m in memory.items():
        print(f"| {reader} | {m['peak_increase_bytes'] / 1e6:.0f} | {m['x_file_size']:.2f} |")
    print(f"\nbars met: speed {result['bars_met']['speed']}, memory {result['bars_met']['memory']}")


if __name__ == "__main__":
    main()
