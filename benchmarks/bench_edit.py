"""Benchmark: `splatfield edit` against @playcanvas/splat-transform 3.7 (`-g cpu`) on the same files.

Agreement (issue 11's bar), per scene file: ``splatfield edit IN OUT --frame playcanvas --rotate 30,45,60``
(run in-process through ``splatfield.cli.main``) against ``splat-transform -w -q -g cpu IN -r 30,45,60 OUT``:
mean PSNR / SSIM / LPIPS of our output against splat-transform's over 8 orbit views of 640x480 framed on
splat-transform's (``compare_scenes``; bar >= 45 dB on an SH-3 scene); ``--crop-box`` / ``--crop-sphere`` against
``-B`` / ``-S``: the counts (bar: equal) and whether the kept splats are the same ones; ``--translate
0.5,-1.25,2`` / ``--scale 1.7`` against ``-t`` / ``-s``: the largest difference of any stored value. The box is
the scene's 2-98% box shrunk to its central half, the sphere centred there with 0.3 of its diagonal as radius,
both given in splat-transform's frame. Every run of ours passes ``--frame playcanvas`` (not the default of
``splatfield edit``, which is the file's own frame), so both tools read the same numbers in the same frame.
Times: ours in-process (load, edit, write), splat-transform's CLI wall time (node start included, ~0.3 s); the
machine is shared, so both are upper bounds.
Scenes: a generated capture-like SH-3 scene (validation) and fruit_drops_sh3.ply, the shared SH-3 scene, which
is measured here once, as the bar's evaluation, and used for nothing else.

Floaters (``--floaters``, validation scenes only): generated scenes with known floaters (capture-like scenes,
whose generator marks its floaters, and the example scene with injected specks and blobs), on other seeds
than the ones the defaults were chosen on (11-14); for
``remove_floaters`` at its defaults: the share of floaters removed, the other splats removed, and the PSNR
against the floater-free scene over 8 orbit views of 320x240 before and after. splat-transform's
``--filter-floaters`` needs a WebGPU adapter; it is run where one exists and reported as unavailable otherwise.

    .venv/bin/python benchmarks/bench_edit.py [--agreement] [--floaters] [--scenes NAME ...]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from validation_scenes import capture_like

import splatfield as sf
from splatfield.cli import main as cli_main
from splatfield.compare import compare_scenes
from splatfield.edit import floater_tests, remove_floaters
from splatfield.edit.frames import PLAYCANVAS_FROM_PLY
from splatfield.example import example_scene
from splatfield.metrics import psnr
from splatfield.orbit import robust_bounds

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("SPLATFIELD_DATA", REPO.parent / "shared" / "data")) / "scenes"
SPLAT_TRANSFORM = REPO / "node_modules" / ".bin" / "splat-transform"
EVALUATION_SCENE = "fruit_drops_sh3.ply"
MIN_ROTATE_PSNR = 45.0


def _load() -> str:
    return "/".join(f"{v:.1f}" for v in os.getloadavg())


def _fmt(values) -> str:
    return ",".join(f"{v:.6g}" for v in values)


def _splat_transform(args: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    res = subprocess.run([str(SPLAT_TRANSFORM), "-w", "-q", "-g", "cpu", *args], capture_output=True, text=True)
    return time.perf_counter() - start, res


def _ours(src: Path, dst: Path, actions: list[str]) -> float:
    """Seconds for ``splatfield edit src dst --frame playcanvas actions``: splat-transform's numbers, its frame."""
    start = time.perf_counter()
    status = cli_main(["edit", str(src), str(dst), "--frame", "playcanvas", *actions])
    if status != 0:
        raise RuntimeError(f"splatfield edit {' '.join(actions)} failed with status {status}")
    return time.perf_counter() - start


def _max_difference(a: sf.Splats, b: sf.Splats) -> float:
    if len(a) != len(b) or a.sh_degree != b.sh_degree:
        return math.inf
    qa, qb = (torch.nn.functional.normalize(s.quats, dim=-1) for s in (a, b))
    quat = torch.minimum((qa - qb).abs().amax(1), (qa + qb).abs().amax(1)).max()  # q and -q: one rotation
    others = [(getattr(a, f) - getattr(b, f)).abs().max() for f in ("means", "log_scales", "opacity_logits", "sh")]
    return float(max([quat, *others])) if len(a) else 0.0


def agreement_rows(path: Path, folder: Path) -> list[str]:
    """Table rows for one scene file (see the module docstring)."""
    original = sf.load(path)
    lo, hi = robust_bounds(original.means)
    centre_pc = PLAYCANVAS_FROM_PLY @ ((lo + hi) / 2)  # the box's centre in splat-transform's frame
    half = np.abs(PLAYCANVAS_FROM_PLY @ (hi - lo)) / 4
    box = _fmt([*(centre_pc - half), *(centre_pc + half)])
    sphere = _fmt([*centre_pc, 0.3 * float(np.linalg.norm(hi - lo))])
    cases = [
        ("rotate 30,45,60", ["--rotate", "30,45,60"], ["-r", "30,45,60"]),
        (f"crop-box {box}", ["--crop-box", box], ["-B", box]),
        (f"crop-sphere {sphere}", ["--crop-sphere", sphere], ["-S", sphere]),
        ("translate 0.5,-1.25,2", ["--translate", "0.5,-1.25,2"], ["-t", "0.5,-1.25,2"]),
        ("scale 1.7", ["--scale", "1.7"], ["-s", "1.7"]),
    ]
    rows = []
    for label, ours_args, theirs_args in cases:
        ours_path, theirs_path = folder / "ours.ply", folder / "theirs.ply"
        ours_s = _ours(path, ours_path, ours_args)
        theirs_s, res = _splat_transform([str(path), *theirs_args, str(theirs_path)])
        if res.returncode != 0:
            rows.append(f"| {path.name} | {label} | splat-transform failed: {res.stderr.strip()[-200:]} | | | |")
            continue
        ours, theirs = sf.load(ours_path), sf.load(theirs_path)
        if label.startswith("rotate"):
            cmp = compare_scenes(theirs, ours, sf.orbit_cameras(theirs, 8, 640, 480))
            verdict = "ok" if cmp.psnr >= MIN_ROTATE_PSNR else "MISSED"
            result = (f"PSNR {cmp.psnr:.2f} dB {verdict} (SSIM {cmp.ssim:.5f}, LPIPS {cmp.lpips:.5f}); "
                      f"largest value difference {_max_difference(ours, theirs):.2g}")
        elif label.startswith("crop"):
            same = len(ours) == len(theirs) and torch.equal(ours.means, theirs.means)
            verdict = "ok" if len(ours) == len(theirs) else "MISSED"
            result = (f"{len(ours):,} / {len(theirs):,} of {len(original):,} kept {verdict}; "
                      f"{'the same splats' if same else 'different splats'}")
        else:
            diff = _max_difference(ours, theirs)
            result = f"largest value difference {diff:.2g} {'ok' if diff <= 1e-5 else 'MISSED'}"
        rows.append(f"| {path.name} ({len(original):,} / SH {original.sh_degree}) | {label} | {result} | "
                    f"{ours_s:.2f} / {theirs_s:.2f} | {_load()} |")
    return rows


# ---------------------------------------------------------------- floaters
def _with_injected_floaters(clean: sf.Splats, seed: int) -> sf.Splats:
    """``clean`` (part 0) plus small specks in empty space (part 2) and large faint blobs (part 3)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    means = clean.means.double().numpy()
    lo, hi = robust_bounds(means)
    extent = float(np.linalg.norm(hi - lo))
    tree = cKDTree(means)
    spacing = float(np.median(tree.query(means, k=9)[0][:, 8]))
    size = float(np.median(clean.scales.max(1).values.double().numpy()))
    pad = 0.1 * (hi - lo)
    candidates = rng.uniform(lo - pad, hi + pad, (20 * max(len(clean) // 100, 10), 3))
    specks = candidates[tree.query(candidates)[0] > 5 * spacing][: max(len(clean) // 100, 10)]
    blobs = rng.uniform(lo, hi, (max(len(clean) // 2000, 5), 3))
    n_s, n_b = len(specks), len(blobs)
    log_size = np.concatenate([np.log(size * rng.uniform(0.5, 2.0, (n_s, 3))),
                               np.log(extent * rng.uniform(0.05, 0.25, (n_b, 1))) + rng.normal(0, 0.2, (n_b, 3))])
    opacity = np.concatenate([rng.uniform(0.1, 0.8, n_s), rng.uniform(0.02, 0.2, n_b)])
    k = clean.sh.shape[1]
    sh = np.zeros((n_s + n_b, k, 3))
    sh[:, 0] = (rng.uniform(0, 1, (n_s + n_b, 3)) - 0.5) / 0.28209479177387814
    extra = sf.Splats.from_numpy(means=np.concatenate([specks, blobs]), quats=rng.normal(size=(n_s + n_b, 4)),
                                 log_scales=log_size, opacity_logits=np.log(opacity / (1 - opacity)), sh=sh)
    parts = torch.cat([torch.zeros(len(clean), dtype=torch.int64), torch.full((n_s,), 2), torch.full((n_b,), 3)])
    return sf.Splats.concat([clean.without_extras(), extra]).with_extras(part=parts)


def _psnr(a: sf.Splats, b: sf.Splats, cams) -> float:
    with torch.no_grad():
        return float(np.mean([float(psnr(sf.render(a, c).rgb.clamp(0, 1), sf.render(b, c).rgb.clamp(0, 1)))
                              for c in cams]))


def _splat_transform_floaters(scene: sf.Splats, folder: Path) -> tuple[sf.Splats | None, str]:
    src, dst = folder / "floaters_in.ply", folder / "floaters_st.ply"
    sf.save(scene, src)
    res = subprocess.run([str(SPLAT_TRANSFORM), "-w", "-q", str(src), "-F", str(dst)], capture_output=True,
                         text=True)
    if res.returncode != 0:
        text = res.stderr + res.stdout
        lines = [ln.strip(" ✗") for ln in text.splitlines() if "Error" in ln]
        why = (lines[0] if lines else f"exit {res.returncode}")[:120]
        no_gpu = "Vulkan" in text or "adapter" in text or "reading 'features'" in text
        return None, f"no WebGPU adapter on this machine ({why})" if no_gpu else why
    return sf.load(dst), ""


def floater_rows(folder: Path) -> list[str]:
    scenes = {
        "capture-like SH0 (seed 21)": capture_like(30000, 0, seed=21, with_parts=True),
        "capture-like SH3 (seed 22)": capture_like(15000, 3, seed=22, with_parts=True),
        "capture-like SH1 (seed 24)": capture_like(20000, 1, seed=24, with_parts=True),
        "example SH0 (seed 23) + injected": _with_injected_floaters(example_scene(0, seed=23), seed=23),
    }
    rows = []
    for name, scene in scenes.items():
        part = scene.extras["part"]
        floater = part >= 2
        clean = scene[~floater]
        cams = sf.orbit_cameras(clean, 8, 320, 240)
        before = _psnr(scene, clean, cams)
        start = time.perf_counter()
        tests = floater_tests(scene)
        removed = tests["faint"] | tests["huge"] | tests["isolated"]
        out, _ = remove_floaters(scene)
        seconds = time.perf_counter() - start
        by_kind = "; ".join(f"{label} {int((removed & (part == p)).sum())}/{int((part == p).sum())}"
                            for p, label in ((2, "small"), (3, "blobs")) if (part == p).any())
        others = int((removed & ~floater).sum())
        invisible = int((tests["faint"] & ~floater).sum())
        genuine = int((~floater).sum())
        rows.append(f"| {name} | {len(scene):,} | ours (defaults) | {by_kind} | {others:,} of {genuine:,} "
                    f"({invisible:,} invisible: opacity < 1/255) | {before:.2f} -> {_psnr(out, clean, cams):.2f} | "
                    f"{seconds:.2f} |")
        theirs, why = _splat_transform_floaters(scene.without_extras(), folder)
        if theirs is None:
            rows.append(f"| {name} | {len(scene):,} | splat-transform -F | unavailable: {why} | | | |")
        else:
            rows.append(f"| {name} | {len(scene):,} | splat-transform -F | {len(scene) - len(theirs):,} removed "
                        f"(which ones is not reported) | | {before:.2f} -> {_psnr(theirs, clean, cams):.2f} | |")
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agreement", action="store_true", help="only the agreement table")
    parser.add_argument("--floaters", action="store_true", help="only the floater table")
    parser.add_argument("--scenes", nargs="*", default=None, help="agreement scene files in the shared data "
                        f"(default: a generated validation scene and {EVALUATION_SCENE})")
    args = parser.parse_args()
    both = not (args.agreement or args.floaters)
    if not SPLAT_TRANSFORM.exists():
        print(f"skipped: splat-transform not installed at {SPLAT_TRANSFORM} (npm install)")
        return 0
    print(f"torch threads {torch.get_num_threads()}; load averages (1/5/15 min) at start {_load()}: the machine "
          "is shared, so times are upper bounds.\n")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if args.agreement or both:
            generated = folder / "validation_capture_sh3.ply"
            sf.save(capture_like(20000, 3, seed=31), generated)
            paths = [generated] + [DATA / n for n in (args.scenes if args.scenes is not None else [EVALUATION_SCENE])]
            print("| scene (splats / SH) | action | ours vs splat-transform | s: ours / splat-transform | load |")
            print("|---|---|---|---|---|")
            for path in paths:
                if not path.exists():
                    print(f"| {path.name} | not found at {path} | | | |")
                    continue
                for row in agreement_rows(path, folder):
                    print(row, flush=True)
        if args.floaters or both:
            print("\n| scene | splats | remover | floaters removed | other splats removed | PSNR vs floater-free, "
                  "dB: before -> after | s |")
            print("|---|---|---|---|---|---|---|")
            for row in floater_rows(folder):
                print(row, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
