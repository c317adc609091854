"""Collision bench: constructed pairs whose margin is known, and the speed of a 150k vs 150k collide.

The bar (issue 11): on constructed pairs (a scene and its translated copy: disjoint, touching, overlapping by
a known depth; crossing thin slabs) the verdict is right and the margin matches the construction within 5%
of the scene's size. Expected margins are analytic where the geometry gives them; otherwise "reference":
the margin by its definition, maximised by brute force over directions of the exact supports, without hulls
or LPs (tests/edit/_collide_cases.py). A translated copy's touching length is the minimum over directions of
width / cosine (same file); overlapping copies are moved 0.1 scene sizes closer, disjoint ones 0.1 farther.
"Scene size" is the largest side of the bounding box of the first scene's significant 2-sigma extents.

Scenes: generated (the box, plates and balls of _collide_cases, splatfield.example, the validation scenes'
capture_like), and, with the shared data present, one shared scene and its translated copy (a construction
whose answer is known: measured once here, nothing tuned on it).

Usage: python benchmarks/bench_collide.py [--no-shared]   (prints markdown)
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests" / "edit"))

from _collide_cases import (  # noqa: E402
    FACING,
    ball_shell,
    box_shell,
    extent_size,
    moved,
    plate,
    reference_margin,
    touching_length,
)
from validation_scenes import capture_like  # noqa: E402

import splatfield as sf  # noqa: E402
from splatfield.edit import collide  # noqa: E402
from splatfield.example import example_scene, random_splats  # noqa: E402
from splatfield.orbit import robust_bounds  # noqa: E402

K, SIGMA, THICK = 2.0, 0.03, 0.003
DIAGONAL = np.array([1.0, 0.5, -0.3]) / np.linalg.norm([1.0, 0.5, -0.3])
SHARED = Path(os.environ.get("SPLATFIELD_DATA", HERE.parent.parent / "shared" / "data")) / "scenes"


def timed(a, b, repeats: int = 1):
    best, result = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        result = collide(a, b)
        best = min(best, time.perf_counter() - t)
    return result, best


def row(name: str, a, b, expected: float, verdict: str, how: str) -> dict:
    r, seconds = timed(a, b)
    size = extent_size(a)
    return {"name": name, "expected": expected, "how": how, "measured": r.margin,
            "error": 100 * abs(r.margin - expected) / size, "verdict": r.verdict, "want": verdict,
            "contacts": r.contacts, "seconds": seconds, "n": f"{len(a):,} + {len(b):,}"}


def copies(name: str, a, u: np.ndarray) -> list[dict]:
    """a and its copies moved along u: 0.1 sizes beyond touching, touching, 0.1 sizes into it."""
    size = extent_size(a)
    touch = touching_length(a, u)
    rows = []
    for offset, verdict in ((0.1, "disjoint"), (0.0, "touching"), (-0.1, "overlapping")):
        b = moved(a, (touch + offset * size) * u)
        expected = 0.0 if offset == 0 else reference_margin(a, b)
        label = {0.1: "apart by 0.1 size", 0.0: "touching", -0.1: "0.1 size into it"}[offset]
        rows.append(row(f"{name}, copy {label}", a, b, expected, verdict, "reference" if offset else "construction"))
    return rows


def constructions() -> list[dict]:
    rows = []
    box = box_shell()
    width = 2 * (1 + K * SIGMA)
    for gap, verdict in ((0.3, "disjoint"), (0.0, "touching"), (-0.2, "overlapping")):
        rows.append(row(f"box shell, copy along x, gap {gap:+g}", box, moved(box, [width + gap, 0, 0]), gap, verdict,
                        "analytic"))
    rows += copies("box shell, diagonal", box, DIAGONAL)
    rows += copies("random Gaussians in a cube (3k)", random_splats(3000, seed=1, log_scale_range=(-4.5, -2.5)),
                   DIAGONAL)
    rows += copies("example scene (42k), along x", example_scene(0), np.array([1.0, 0, 0]))
    rows += copies("example scene (42k), diagonal", example_scene(0), DIAGONAL)
    rows += copies("capture_like (40k), diagonal", capture_like(40000, 0, seed=7), DIAGONAL)
    a = plate()
    rows.append(row("thin plates crossing at 90 deg", a, plate(rotation=FACING["x"]), -(1 + K * SIGMA + K * THICK),
                    "overlapping", "analytic"))
    tilt = math.radians(40)
    rot = np.array([[math.cos(tilt), 0, math.sin(tilt)], [0, 1, 0], [-math.sin(tilt), 0, math.cos(tilt)]])
    b = plate(rotation=rot @ FACING["x"], centre=(0.2, 0.1, 0.0))
    rows.append(row("thin plates crossing at 50 deg", a, b, reference_margin(a, b), "overlapping", "reference"))
    rows.append(row("thin plates in a T, 0.2 apart", a, plate(rotation=FACING["x"], centre=(0, 0, 1.2)),
                    0.2 - K * SIGMA - K * THICK, "disjoint", "analytic"))
    flat = plate(thickness=0)
    rows.append(row("flat coplanar plates, 0.1 apart", flat, moved(flat, [2 + 2 * K * SIGMA + 0.1, 0, 0]), 0.1,
                    "disjoint", "analytic"))
    rows.append(row("flat coplanar plates, overlapping in-plane", flat, moved(flat, [1.0, 0, 0]), 0.0, "touching",
                    "analytic (no volume)"))
    outer, inner = ball_shell(1500, 1.0), ball_shell(600, 0.4)
    rows.append(row("ball shell inside a ball shell", outer, inner, reference_margin(outer, inner), "hulls-overlap",
                    "reference"))
    return rows


def table(rows: list[dict]) -> str:
    lines = ["| construction | splats | expected margin | measured margin | error (% of size) | verdict | contacts | "
             "time (s) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ok = "right" if r["verdict"] == r["want"] else f"WRONG (want {r['want']})"
        lines.append(f"| {r['name']} | {r['n']} | {r['expected']:.6g} ({r['how']}) | {r['measured']:.6g} | "
                     f"{r['error']:.2g} | {r['verdict']}: {ok} | {r['contacts']:,} | {r['seconds']:.2f} |")
    return "\n".join(lines)


def speed(shared: bool) -> str:
    s = capture_like(150_000, 0, seed=11)
    size = extent_size(s)
    lo, hi = robust_bounds(s.means)  # the surfaces, without the far background sphere
    inner = float((hi - lo).max())
    cases = [
        ("capture_like 150k vs its copy 0.1 size beyond touching", s,
         moved(s, (touching_length(s, DIAGONAL) + 0.1 * size) * DIAGONAL)),
        ("capture_like 150k vs its copy moved 1/3 of its surfaces' extent along the diagonal (surfaces cross)", s,
         moved(s, inner / 3 * DIAGONAL)),
        ("capture_like 150k vs its copy moved 2% of its size (superimposed: worst case)", s,
         moved(s, [0.02 * size, 0, 0])),
    ]
    if shared and (SHARED / "biker.compressed.ply").exists():
        biker = sf.load(SHARED / "biker.compressed.ply")
        bsize = extent_size(biker)
        cases.append(("biker vs its copy moved 5% of its size along the diagonal", biker,
                      moved(biker, 0.05 * bsize * DIAGONAL)))
    lines = ["| pair | splats | verdict | margin | contacts | time (s), best of 2 |", "|---|---|---|---|---|---|"]
    for name, a, b in cases:
        r, seconds = timed(a, b, repeats=2)
        lines.append(f"| {name} | {len(a):,} + {len(b):,} | {r.verdict} | {r.margin:.4g} | {r.contacts:,} | "
                     f"{seconds:.2f} |")
    return "\n".join(lines)


def shared_rows() -> list[dict]:
    path = SHARED / "biker.compressed.ply"
    if not path.exists():
        return []
    return copies("biker (shared), diagonal", sf.load(path), DIAGONAL)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-shared", action="store_true", help="Skip the shared scene.")
    args = parser.parse_args()
    warm = random_splats(200, seed=0)
    collide(warm, moved(warm, [0.5, 0, 0]))  # compiles (or loads) the numba kernels outside the timings
    load = os.getloadavg()[0]
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores (shared with other developers; load average "
          f"{load:.1f} at the start), torch threads {torch.get_num_threads()}, numba threads "
          f"{numba.get_num_threads()}. k = 2, min_opacity = 0.1 (the defaults). Times are wall times of "
          "`collide(a, b)` and upper bounds under that load.\n")
    rows = constructions() + ([] if args.no_shared else shared_rows())
    print("### Constructed pairs\n")
    print(table(rows))
    right = sum(r["verdict"] == r["want"] for r in rows)
    worst = max(r["error"] for r in rows)
    print(f"\nVerdicts right: {right} of {len(rows)}; largest margin error {worst:.2g}% of the scene's size "
          "(bar: 5%).\n")
    print("### Speed, 150k vs 150k\n")
    print(speed(not args.no_shared))
    return 0 if right == len(rows) and worst <= 5 else 1


if __name__ == "__main__":
    sys.exit(main())
