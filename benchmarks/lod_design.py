"""The design choices of `splatfield.lod.decimate`, measured on the generated validation scenes
(benchmarks/validation_scenes.py: never the shared evaluation scenes).

Each variant changes one choice of the default's merging-only candidate (deletion share 0; the rows of the
default's three candidates alone show what choosing among them adds) and decimates every validation scene to 50%,
25% and 10% of its splats; fidelity is the mean PSNR over compare's default views (8 orbit views, 640x480, framed
on the original) of the decimated scene against the original, as `splatfield compare` computes it (without its SSIM
/ LPIPS, which the choices were not made on). Peers for context: splat-transform 3.7 `-d` and
`--decimate-adaptive`, and pruning to the same count by opacity and by significance (LightGaussian's score,
splatfield.compress.significance). The table's last column is the worst margin over the better of splat-transform
-d and significance pruning.

    python benchmarks/lod_design.py [--resume] [--finetune]

Results are kept in docs/lod/design.json after each variant (``--resume`` keeps those there).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
OUT = ROOT / "docs" / "lod"
ST = Path(os.environ.get("SPLAT_TRANSFORM", ROOT / "node_modules" / ".bin" / "splat-transform"))
FRACTIONS = (0.5, 0.25, 0.1)


def psnr_of(reference_renders: list[torch.Tensor], cams, scene) -> float:
    import splatfield as sf
    from splatfield import metrics

    with torch.no_grad():
        vals = [float(metrics.psnr(sf.render(scene, c).rgb.clamp(0, 1), ref)) for c, ref in
                zip(cams, reference_renders, strict=True)]
    return sum(vals) / len(vals)


def variants() -> dict[str, Callable]:
    from splatfield.lod import build_kd_tree, decimate, merge_pairwise
    from splatfield.lod.decimate import NEGLIGIBLE, _deleted, _merged, _without_negligible, significance

    def pairwise(s, n, sig, *, negligible=NEGLIGIBLE, use_mass=True, **kw):
        keep = _without_negligible(sig, len(s) - n, negligible)
        kept = s[torch.from_numpy(keep)]
        tree = merge_pairwise(kept, target=n, mass=sig[keep] if use_mass else None, **kw)
        return tree.splats(tree.roots)

    def kd(s, n, sig):
        keep = _without_negligible(sig, len(s) - n)
        tree = build_kd_tree(s[torch.from_numpy(keep)], mass=sig[keep])
        return tree.splats(tree.frontier(n))

    def with_views(s, n, views, size):
        from splatfield.compress.significance import global_significance, significance_cameras

        sig = global_significance(s, significance_cameras(s, views, *size))
        return pairwise(s, n, sig)

    def one_share(s, n, sig, share):
        keep = _deleted(sig, len(s) - n, share)
        return _merged(s[torch.from_numpy(keep)], sig[keep], n, "pairwise", lambda *_: None)

    def selected_on_every_view(s, n, sig):
        module = importlib.import_module("splatfield.lod.decimate")  # the package attribute is the function
        stride, module.SELECTION_STRIDE = module.SELECTION_STRIDE, 1
        try:
            return decimate(s, n)
        finally:
            module.SELECTION_STRIDE = stride

    del significance  # the variants get the default significance from run()
    return {
        "default (decimate)": lambda s, n, sig: decimate(s, n),
        "default, candidates compared on all 24 views": selected_on_every_view,
        "merging only (deletion share 0)": lambda s, n, sig: one_share(s, n, sig, 0.0),
        "deletion share 0.5 only": lambda s, n, sig: one_share(s, n, sig, 0.5),
        "deletion only (share 1: pruning by significance)": lambda s, n, sig: one_share(s, n, sig, 1.0),
        "half per generation": lambda s, n, sig: pairwise(s, n, sig, per_generation=0.5),
        "a tenth per generation": lambda s, n, sig: pairwise(s, n, sig, per_generation=0.1),
        "merge weights as mass (no views)": lambda s, n, sig: pairwise(s, n, sig, use_mass=False),
        "no deletion of negligible splats": lambda s, n, sig: pairwise(s, n, sig, negligible=0.0),
        "deletion below 1% of the mean significance": lambda s, n, sig: pairwise(s, n, sig, negligible=0.01),
        "12 significance views (320x240)": lambda s, n, sig: with_views(s, n, 12, (320, 240)),
        "24 significance views at 160x120": lambda s, n, sig: with_views(s, n, 24, (160, 120)),
        "spread 0 (plain clamp)": lambda s, n, sig: pairwise(s, n, sig, spread=0.0),
        "spread 0.5": lambda s, n, sig: pairwise(s, n, sig, spread=0.5),
        "spread 1 (weight conserved)": lambda s, n, sig: pairwise(s, n, sig, spread=1.0),
        "k-d tree cut (Hierarchical 3DGS)": kd,
    }


def peers(s, n, work: Path, name: str) -> dict[str, Callable]:
    import splatfield as sf
    from splatfield.compress.significance import significance_cameras, significance_scores

    def st(mode):
        def run(*_):
            src = work / f"{name}.ply"
            if not src.exists():
                sf.save(s, src)
            out = work / f"{name}_{n}{mode}.ply"
            subprocess.run([str(ST), "-g", "cpu", "-q", "-w", str(src), mode, str(n), str(out)], check=True)
            return sf.load(out)
        return run

    def by_score(score):
        return s[torch.from_numpy(np.argsort(-score, kind="stable")[:n].copy())]

    return {
        "splat-transform -d": st("-d"),
        "splat-transform --decimate-adaptive": st("--decimate-adaptive"),
        "opacity pruning": lambda *_: by_score(s.opacity_logits.numpy()),
        "significance pruning": lambda *_: by_score(significance_scores(s, significance_cameras(s))),
    }


def run(args) -> dict:
    from validation_scenes import tile_like, validation_set

    import splatfield as sf
    from splatfield.lod.decimate import significance

    saved = OUT / "design.json"
    results = json.loads(saved.read_text()) if args.resume and saved.exists() else {}
    scenes = validation_set()
    scenes["tile_like_s7"] = tile_like(20000, seed=7)  # the codec's design scene too (benchmarks/codec_design.py)
    with tempfile.TemporaryDirectory() as tmp:
        for name, s in scenes.items():
            cams = sf.orbit_cameras(s, 8, 640, 480)
            with torch.no_grad():
                refs = [sf.render(s, c).rgb.clamp(0, 1) for c in cams]
            sig = significance(s)
            for f in FRACTIONS:
                n = int(round(f * len(s)))
                todo = {**peers(s, n, Path(tmp), name), **variants()}
                for label, fn in todo.items():
                    key = f"{name}|{f}|{label}"
                    if key in results:
                        continue
                    t = time.perf_counter()
                    out = fn(s, n, sig)
                    dt = time.perf_counter() - t
                    assert len(out) == n, (label, len(out), n)
                    results[key] = {"psnr": psnr_of(refs, cams, out), "seconds": dt}
                    print(f"{name} {f:.0%} {label}: {results[key]['psnr']:.2f} dB ({dt:.1f} s)", file=sys.stderr,
                          flush=True)
                    OUT.mkdir(parents=True, exist_ok=True)
                    tmp_file = saved.with_suffix(".tmp")
                    tmp_file.write_text(json.dumps(results, indent=1))
                    tmp_file.replace(saved)
            if args.finetune and name in ("capture_sh3_s2", "example_sh3_s6"):
                finetune_rows(name, s, cams, refs, results, saved)
    return results


def finetune_rows(name, s, cams, refs, results, saved) -> None:
    from splatfield.lod import decimate, self_distill
    from splatfield.lod.finetune import RATE_FACTOR

    for f in (0.25, 0.1):
        n = int(round(f * len(s)))
        base = decimate(s, n)
        for factor in (1.0, RATE_FACTOR):
            key = f"{name}|{f}|finetune 150 steps at {factor:g} x graphdeco's rates"
            if key in results:
                continue
            t = time.perf_counter()
            out = self_distill(base, s, 150, lr_scale=factor / RATE_FACTOR)
            results[key] = {"psnr": psnr_of(refs, cams, out), "seconds": time.perf_counter() - t,
                            "before": psnr_of(refs, cams, base)}
            print(f"{key}: {results[key]['before']:.2f} -> {results[key]['psnr']:.2f} dB", file=sys.stderr, flush=True)
            tmp_file = saved.with_suffix(".tmp")
            tmp_file.write_text(json.dumps(results, indent=1))
            tmp_file.replace(saved)


def report(results: dict) -> str:
    keys = [k.split("|") for k in results]
    scenes = list(dict.fromkeys(k[0] for k in keys))
    labels = list(dict.fromkeys(k[2] for k in keys if not k[2].startswith("finetune")))
    cells = [(s, float(f)) for s in scenes for f in FRACTIONS if f"{s}|{f}|default (decimate)" in results]
    lines = ["| variant | " + " | ".join(f"{s} {f:.0%}" for s, f in cells) + " | mean | worst margin |",
             "|---|" + "---|" * (len(cells) + 2)]
    for label in labels:
        vals = [results.get(f"{s}|{f}|{label}", {}).get("psnr") for s, f in cells]
        if any(v is None for v in vals):
            continue
        bars = [max(results[f"{s}|{f}|splat-transform -d"]["psnr"], results[f"{s}|{f}|significance pruning"]["psnr"])
                for s, f in cells]
        margin = min(v - b for v, b in zip(vals, bars, strict=True))
        cols = " | ".join(f"{v:.2f}" for v in vals)
        lines.append(f"| {label} | {cols} | {np.mean(vals):.2f} | {margin:+.2f} |")
    ft = [(k, v) for k, v in results.items() if "finetune" in k]
    if ft:
        lines += ["", "| scene | fraction | fine-tuning | before (dB) | after (dB) | seconds |",
                  "|---|---|---|---|---|---|"]
        for k, v in ft:
            s, f, label = k.split("|")
            lines.append(f"| {s} | {float(f):.0%} | {label} | {v['before']:.2f} | {v['psnr']:.2f} | "
                         f"{v['seconds']:.0f} |")
    return "\n".join(lines) + "\n"


def publish(text: str) -> None:
    """Print the report and put it into docs/LOD.md between the lod_design markers."""
    from bench_lod import write_doc

    write_doc(text, "<!-- lod_design:begin -->", "<!-- lod_design:end -->")
    print(text)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--resume", action="store_true")
    p.add_argument("--finetune", action="store_true", help="also the fine-tuning learning-rate rows (slow)")
    p.add_argument("--report-only", action="store_true")
    args = p.parse_args()
    if args.report_only:
        publish(report(json.loads((OUT / "design.json").read_text())))
        return
    if not ST.exists():
        print(f"skipped: {ST} not found (npm install)")
        return
    publish(report(run(args)))


if __name__ == "__main__":
    main()
