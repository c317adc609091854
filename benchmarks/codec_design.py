"""Design experiments of the .sfz codec on the validation scenes (benchmarks/validation_scenes.py) only.

    python benchmarks/codec_design.py allocation   # each attribute's distortion and bits, others exact
    python benchmarks/codec_design.py sweep        # PSNR / bytes over the quality knob, per scene
    python benchmarks/codec_design.py rd           # bytes at 38 / 45 / 52 dB for a variant (--set, --settings)
    python benchmarks/codec_design.py coders       # bytes per stream: zstd, rANS, the smaller
    python benchmarks/codec_design.py predict      # bytes per stream: unpredicted and predicted
    python benchmarks/codec_design.py prune        # bytes at the presets' PSNR per pruning threshold offset
    python benchmarks/codec_design.py search       # the presets' sizes with the old and the new target search
    python benchmarks/codec_design.py finetune     # fidelity before / after fine-tuning
    python benchmarks/codec_design.py premerge     # bytes at a preset's target after merging to a fraction first
    python benchmarks/codec_design.py tuned        # bytes at a preset's target fine-tuned at lower qualities
    python benchmarks/codec_design.py pipeline     # the pipeline's file at a preset, fine-tuning off and default

Printed as markdown; docs/COMPRESSION.md quotes these tables with the command beside each.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from validation_scenes import validation_set  # noqa: E402

import splatfield as sf  # noqa: E402
from splatfield import metrics  # noqa: E402
from splatfield.compress import codec, container  # noqa: E402

ATTRS = {"positions": ("means",), "scales": ("log_scales",), "rotations": ("quats",),
         "colors": ("sh0",), "opacities": ("opacity_logits",), "sh": ("shN",)}


def _renders(s, cams):
    with torch.no_grad():
        return [sf.render(s, c).rgb.clamp(0, 1) for c in cams]


def _mse(a, b):
    return float(np.mean([float(((x - y) ** 2).mean()) for x, y in zip(a, b, strict=True)]))


def _psnr(mse: float) -> float:
    return -10 * np.log10(max(mse, 1e-12))


def _mixed(original, pred, src, attr):
    """The original splats (rows ``src``) with ``attr`` taken from ``pred``."""
    o = original[torch.from_numpy(src)].to(dtype=torch.float32)
    f = dict(means=o.means, quats=o.quats, log_scales=o.log_scales, opacity_logits=o.opacity_logits,
             sh=o.sh[:, : pred.sh.shape[1]].clone())
    if attr == "colors":
        f["sh"][:, 0] = pred.sh[:, 0]
    elif attr == "sh":
        f["sh"][:, 1:] = pred.sh[:, 1:]
    else:
        name = ATTRS[attr][0]
        f[name] = getattr(pred, name)
    if attr != "sh" and pred.sh.shape[1] < o.sh.shape[1]:
        f["sh"] = o.sh
        if attr == "colors":
            f["sh"][:, 0] = pred.sh[:, 0]
    return sf.Splats(**f)


def allocation(args) -> None:
    scenes = validation_set(small=True)
    print("| scene | q | attribute | bits/splat | PSNR of this attribute alone (dB) |")
    print("|---|---|---|---|---|")
    measured: dict[tuple[str, str], dict[float, tuple[float, float]]] = {}
    for name, scene in scenes.items():
        a = codec.analyse(scene, codec.Settings(prune=False, views=12, view_width=320, view_height=240))
        cams = sf.orbit_cameras(scene, 4, 480, 360)
        for q in args.q:
            qs = codec.quantize(a, q)
            pred = codec.dequantize(qs)
            # the reference: the same splats unquantised (opacities quantised to 0 drop splats: not measured here)
            ref = _renders(a.splats[torch.from_numpy(qs.source)].to(dtype=torch.float32), cams)
            sizes = dict(codec.to_streams(qs))
            for attr in ATTRS:
                if attr == "sh" and scene.sh_degree == 0:
                    continue
                bits = 8 * len(sizes.get(attr, b"")) / len(qs)
                if attr == "sh":
                    bits += 8 * len(sizes.get("sh_degrees", b"")) / len(qs)
                mse = _mse(_renders(_mixed(a.splats, pred, qs.source, attr), cams), ref)
                measured.setdefault((name, attr), {})[q] = (bits, mse)
                print(f"| {name} | {q} | {attr} | {bits:.2f} | {_psnr(mse):.2f} |", flush=True)
    if len(args.q) == 2:  # rate-distortion slopes between the two qualities, relative to the colours'
        lo, hi = sorted(args.q)
        print(f"\nSlope -dMSE/dbits between q = {lo:g} and {hi:g}, relative to the colours' (1 = balanced; above 1: "
              "the attribute should get finer steps):\n")
        print("| scene | " + " | ".join(ATTRS) + " |")
        print("|---|" + "---|" * len(ATTRS))
        for name in scenes:
            def slope(attr, name=name):
                (b0, m0), (b1, m1) = measured[(name, attr)][lo], measured[(name, attr)][hi]
                return (m0 - m1) / max(b1 - b0, 1e-9)
            ref_slope = slope("colors")
            cells = [f"{slope(a) / ref_slope:.2f}" if (name, a) in measured else "" for a in ATTRS]
            print(f"| {name} | " + " | ".join(cells) + " |")


def sweep(args) -> None:
    scenes = validation_set(small=args.small)
    print("| scene | splats | q | kept | bytes | bytes/splat | PSNR (dB) | LPIPS | encode s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, scene in scenes.items():
        a = codec.analyse(scene, codec.Settings(views=args.views, view_width=args.width, view_height=args.height))
        cams = sf.orbit_cameras(scene, 8, 640, 480)
        ref = _renders(scene, cams)
        for q in args.q:
            t = time.perf_counter()
            qs = codec.quantize(a, q)
            data = container.to_bytes(len(qs), qs.sh_degree, "quantized", codec.settings_record(qs, a.settings),
                                      codec.to_streams(qs))
            dt = time.perf_counter() - t
            dec = _renders(codec.dequantize(qs), cams)
            lp = float(np.mean([float(metrics.lpips(x, y)) for x, y in zip(dec, ref, strict=True)]))
            psnr = float(np.mean([float(metrics.psnr(x, y)) for x, y in zip(dec, ref, strict=True)]))
            print(f"| {name} | {len(scene)} | {q} | {len(qs)} | {len(data)} | {len(data) / len(scene):.2f} | "
                  f"{psnr:.2f} | {lp:.4f} | {dt:.2f} |", flush=True)


def _interp_bytes(points: list[tuple[float, int]], target: float) -> float:
    """Bytes at PSNR ``target`` by linear interpolation of log(bytes) over PSNR (nan outside the sweep)."""
    pts = sorted(points)
    for (p0, b0), (p1, b1) in zip(pts, pts[1:], strict=False):
        if p0 <= target <= p1 and p1 > p0:
            t = (target - p0) / (p1 - p0)
            return float(np.exp(np.log(b0) + t * (np.log(b1) - np.log(b0))))
    return float("nan")


def rd(args) -> None:
    """Bytes at 38 / 45 / 52 dB of each validation scene for one variant of the codec's constants."""
    overrides = {k: (int(v) if v.isdigit() else v == "True" if v in ("True", "False") else float(v))
                 for k, v in (item.split("=") for item in args.settings)}
    scenes = validation_set(small=args.small)
    targets = (38.0, 45.0, 52.0)
    print(f"variant: {' '.join(args.set + args.settings) or 'default'}")
    print("| scene | " + " | ".join(f"bytes/splat at {t:g} dB" for t in targets) + " | sweep (q: PSNR, B/splat) |")
    print("|---|" + "---|" * (len(targets) + 1))
    totals = {t: [] for t in targets}
    for name, scene in scenes.items():
        a = codec.analyse(scene, codec.Settings(views=12, view_width=320, view_height=240, **overrides))
        cams = sf.orbit_cameras(scene, 4, 480, 360)
        ref = _renders(scene, cams)
        points, desc = [], []
        for q in args.q:
            qs = codec.quantize(a, q)
            size = sum(len(b) for _, b in codec.to_streams(qs))
            psnr = _psnr(_mse(_renders(codec.dequantize(qs), cams), ref))
            points.append((psnr, size))
            desc.append(f"{q:g}: {psnr:.1f}, {size / len(scene):.2f}")
        row = [_interp_bytes(points, t) / len(scene) for t in targets]
        for t, v in zip(targets, row, strict=True):
            totals[t].append(v)
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in row) + f" | {'; '.join(desc)} |", flush=True)
    print("| **geometric mean** | " + " | ".join(
        f"**{float(np.exp(np.nanmean(np.log(totals[t])))):.2f}**" for t in targets) + " | |")


def coders(args) -> None:
    """Bytes of each stream with zstd only, rANS only and the smaller of the two (the codec's choice)."""
    from splatfield.compress import entropy

    scenes = validation_set(small=args.small)
    print("| scene | q | stream | zstd | rANS | chosen |")
    print("|---|---|---|---|---|---|")
    original = entropy.encode_ints
    for name, scene in scenes.items():
        a = codec.analyse(scene)
        for q in args.q:
            qs = codec.quantize(a, q)
            sizes = {}
            for coder in ("zstd", "rans", "auto"):
                def forced(values, contexts=None, n_contexts=1, coder=coder, **_):
                    try:
                        return original(values, contexts, n_contexts, coder=coder)
                    except ValueError:  # rANS cannot take a context spanning 2^24 values: zstd then
                        return original(values, contexts, n_contexts, coder="zstd")
                codec.encode_ints = forced
                codec.positions.encode_ints = forced
                sizes[coder] = {k: len(v) for k, v in codec.to_streams(qs)}
            codec.encode_ints = codec.positions.encode_ints = original
            for stream in sizes["auto"]:
                print(f"| {name} | {q:g} | {stream} | {sizes['zstd'][stream]} | {sizes['rans'][stream]} | "
                      f"{sizes['auto'][stream]} |", flush=True)
            print(f"| {name} | {q:g} | **all** | {sum(sizes['zstd'].values())} | {sum(sizes['rans'].values())} | "
                  f"{sum(sizes['auto'].values())} |", flush=True)


def pruning(args) -> None:
    """Bytes at the small and balanced presets' PSNR for offsets of the pruning threshold (PRUNE_MARGIN +
    offset), from a quality sweep per offset: how much a per-scene choice of the offset would save."""
    from validation_scenes import tile_like

    scenes = validation_set(small=args.small)
    scenes["tile_like_s7"] = tile_like(12000 if args.small else 20000, seed=7)
    targets = (38.5, 45.5)
    offsets = (-1.5, -0.75, 0.0, 0.75, 1.5)
    default = codec.PRUNE_MARGIN
    print("| scene | target dB | " + " | ".join(f"offset {o:+g}" for o in offsets) + " | best / default |")
    print("|---|---|" + "---|" * (len(offsets) + 1))
    for name, scene in scenes.items():
        a = codec.analyse(scene)
        cams = sf.orbit_cameras(scene, 4, 480, 360)
        ref = _renders(scene, cams)
        table = {}
        for o in offsets:
            codec.PRUNE_MARGIN = default + o
            points = []
            for q in args.q:
                qs = codec.quantize(a, q)
                points.append((_psnr(_mse(_renders(codec.dequantize(qs), cams), ref)),
                               sum(len(b) for _, b in codec.to_streams(qs))))
            table[o] = [_interp_bytes(points, t) / len(scene) for t in targets]
        codec.PRUNE_MARGIN = default
        for i, t in enumerate(targets):
            row = [table[o][i] for o in offsets]
            best = np.nanmin(row) if np.isfinite(row).any() else float("nan")
            print(f"| {name} | {t:g} | " + " | ".join(f"{v:.2f}" for v in row) +
                  f" | {best / table[0.0][i]:.3f} |", flush=True)


def search(args) -> None:
    """The presets' file sizes with the target search as it was (one pruning threshold, bisection to 0.1 in
    quality) and as it is (pruning offsets searched, bisection to 0.05), through ``compress`` itself."""
    import functools

    from validation_scenes import tile_like

    from splatfield.compress import pipeline

    scenes = validation_set(small=args.small)
    scenes["tile_like_s7"] = tile_like(12000 if args.small else 20000, seed=7)
    search_quality, steps = pipeline.search_quality, pipeline.MAX_PRUNE_STEPS
    print("| scene | preset | before: bytes | PSNR | probes | s | after: bytes | PSNR | offset | probes | s | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, scene in scenes.items():
        for preset in ("small", "balanced"):
            rows = []
            for old in (True, False):
                pipeline.search_quality = functools.partial(search_quality, tolerance=0.1) if old else search_quality
                pipeline.MAX_PRUNE_STEPS = 0 if old else steps
                t = time.perf_counter()
                r = pipeline.compress(scene, preset)
                rows.append((len(r.data), r.psnr, r.record["prune_offset"], len(r.probes),
                             time.perf_counter() - t))
            (b0, p0, _, n0, t0), (b1, p1, o1, n1, t1) = rows
            print(f"| {name} | {preset} | {b0} | {p0:.2f} | {n0} | {t0:.0f} | {b1} | {p1:.2f} | {o1:+g} | {n1} | "
                  f"{t1:.0f} | {b1 / b0:.3f} |", flush=True)
    pipeline.search_quality, pipeline.MAX_PRUNE_STEPS = search_quality, steps


def premerge(args) -> None:
    """Bytes at a preset's target (PSNR and LPIPS against the *original* on compare's default views, through the
    pipeline's own search) when the scene is first merged to a fraction of its splats by ``lod.decimate``:
    whether fewer, merged splats code smaller than the codec's pruning alone at equal fidelity. A merged scene
    that cannot reach the target (the search's fallback: its best plateau) is marked: only met rows count."""
    from validation_scenes import merged_tile, tile_like

    from splatfield.compress import pipeline
    from splatfield.compress.result import fidelity_cameras
    from splatfield.compress.search import Fidelity, render_all
    from splatfield.lod import decimate

    scenes = {"merged_tile_s8": merged_tile(), "tile_like_s7": tile_like(20000, seed=7),
              **validation_set(small=args.small)}
    preset = pipeline.PRESETS[args.preset]
    print("| scene | splats | preset | merged to | PSNR (dB) | target met | bytes | bytes / splat | ratio | "
          "pruning offset | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, scene in scenes.items():
        if args.scenes and name not in args.scenes:
            continue
        cams = fidelity_cameras(scene)
        reference = render_all(scene, cams)
        first = None
        for f in args.fractions:
            t = time.perf_counter()
            merged = scene if f == 1.0 else decimate(scene, int(round(f * len(scene))))
            fid = Fidelity(cams, reference)
            offset, q, _, cache = pipeline._search(codec.analyse(merged), fid, preset.psnr, preset.lpips,
                                                   preset.start, lambda _: None)
            final = [p for p in fid.probes if not p.screening and p.quality == q]
            met = any(p.passed for p in final)
            size = sum(len(b) for _, b in codec.to_streams(cache[q]))
            first = first or size
            print(f"| {name} | {len(scene)} | {args.preset} | {f:g} | "
                  f"{final[-1].psnr if final else float('nan'):.2f} | {'yes' if met else '**no**'} | "
                  f"{size} | {size / len(scene):.2f} | {size / first:.3f} | "
                  f"{offset:+g} | {time.perf_counter() - t:.0f} |", flush=True)


def prediction(args) -> None:
    """Bytes of each predicted stream with no prediction and with the codec's choice of predictor (lossless:
    the fidelity is the same, so at equal PSNR the file shrinks by exactly these bytes)."""
    from splatfield.compress import predict

    scenes = validation_set(small=args.small)
    print("| scene | q | stream | direct | chosen | predictor |")
    print("|---|---|---|---|---|---|")
    names = {predict.DIRECT: "none", predict.PREVIOUS: "previous", predict.MEDIAN3: "median of 3"}
    original = predict.MODES
    for name, scene in scenes.items():
        a = codec.analyse(scene)
        for q in args.q:
            qs = codec.quantize(a, q)
            predict.MODES = (predict.DIRECT,)
            direct = dict(codec.to_streams(qs))
            predict.MODES = original
            chosen = dict(codec.to_streams(qs))
            for stream in ("scales", "rotations", "colors", "opacities"):
                print(f"| {name} | {q:g} | {stream} | {len(direct[stream])} | {len(chosen[stream])} | "
                      f"{names[chosen[stream][0]]} |", flush=True)
            total = [sum(len(b) for b in d.values()) for d in (direct, chosen)]
            print(f"| {name} | {q:g} | **file** | {total[0]} | {total[1]} | {total[1] / total[0] - 1:+.1%} |",
                  flush=True)


def finetuning(args) -> None:
    """PSNR / LPIPS / bytes before and after fine-tuning (compare-style views; training uses others)."""
    from splatfield.compress import finetune

    scenes = validation_set(small=True)
    print("| scene | q | steps | PSNR before | PSNR after | LPIPS before | LPIPS after | bytes before | bytes after |"
          " seconds |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in ("capture_sh0_s1", "capture_sh3_s2", "capture_sh1_s4"):
        scene = scenes[name]
        a = codec.analyse(scene)
        cams = sf.orbit_cameras(scene, 8, 640, 480)
        ref = _renders(scene, cams)
        for q in args.q:
            qs = codec.quantize(a, q)
            before = _renders(codec.dequantize(qs), cams)
            t = time.perf_counter()
            tuned = finetune.finetune(qs, args.steps, scene)
            dt = time.perf_counter() - t
            after = _renders(codec.dequantize(tuned), cams)
            lp = [float(np.mean([float(metrics.lpips(x, y)) for x, y in zip(im, ref, strict=True)]))
                  for im in (before, after)]
            size = [sum(len(b) for _, b in codec.to_streams(x)) for x in (qs, tuned)]
            print(f"| {name} | {q:g} | {args.steps} | {_psnr(_mse(before, ref)):.2f} | {_psnr(_mse(after, ref)):.2f} | "
                  f"{lp[0]:.4f} | {lp[1]:.4f} | {size[0]} | {size[1]} | {dt:.0f} |", flush=True)


def _extra_scenes(paths: list[str]) -> dict[str, sf.Splats]:
    """Scene files given on the command line (e.g. scenes fitted from photos, kept apart from the evaluation
    scenes), each as a level-of-detail tile: merged to 30% of its splats, bands 1-3 zeroed."""
    from validation_scenes import as_tile

    return {f"{Path(p).stem}_tile": as_tile(sf.load(p)) for p in paths}


def pipeline_preset(args) -> None:
    """The pipeline's own file at a preset, without fine-tuning and with the preset's default (``--extra`` scenes
    as tiles, plus ``--scenes`` of the validation set): what `splatfield compress --preset P` writes."""
    from validation_scenes import merged_tile, tile_like

    from splatfield.compress import pipeline

    scenes = {"merged_tile_s8": merged_tile(), "tile_like_s7": tile_like(20000, seed=7),
              **_extra_scenes(args.extra), **validation_set(small=True)}
    print("| scene | splats | fine-tuning | bytes | PSNR (dB) | LPIPS | quality | s |")
    print("|---|---|---|---|---|---|---|---|")
    for name, scene in scenes.items():
        if args.scenes and name not in args.scenes:
            continue
        for steps in (0, None) if args.finetunes is None else args.finetunes:
            t = time.perf_counter()
            r = pipeline.compress(scene, args.preset, finetune=steps)
            label = "preset default" if steps is None else "none" if steps == 0 else f"{steps} steps"
            print(f"| {name} | {len(scene)} | {label} | {len(r.data)} | "
                  f"{r.psnr:.2f} | {r.lpips:.4f} | {r.quality:.3f} | {time.perf_counter() - t:.0f} |", flush=True)
            tuned = [f"q {p.quality:.3f} offset {p.prune_offset:+g}: {p.psnr:.2f} dB, {p.lpips or 0:.4f}, {p.bytes} B"
                     f"{'' if p.passed else ' (missed)'}" for p in r.probes if p.finetuned]
            if tuned:
                print(f"|   fine-tuned probes: {'; '.join(tuned)} |", flush=True)


def tuned_preset(args) -> None:
    """Bytes at a preset's target with fine-tuning: the preset's search as the pipeline runs it (merged
    candidates included), then ``--steps`` of fine-tuning at each quality ``--headroom`` below the searched one;
    fidelity against the original on compare's default views. Which headroom still meets the target, and what
    it saves, is what a fine-tuned preset would gain."""
    from validation_scenes import merged_tile, tile_like

    from splatfield.compress import finetune, pipeline
    from splatfield.compress.result import fidelity_cameras
    from splatfield.compress.search import Fidelity, mean_lpips, mean_psnr, render_all
    from splatfield.lod import decimate

    scenes = {"merged_tile_s8": merged_tile(), "tile_like_s7": tile_like(20000, seed=7),
              **_extra_scenes(args.extra), **validation_set(small=True)}
    preset = pipeline.PRESETS[args.preset]
    print("| scene | splats | merged to | headroom | PSNR (dB) | LPIPS | target met | bytes | ratio | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, scene in scenes.items():
        if args.scenes and name not in args.scenes:
            continue
        t = time.perf_counter()
        cams = fidelity_cameras(scene)
        fid = Fidelity(cams, render_all(scene, cams))
        best = None
        for f in (1.0, *preset.merge_fractions):
            merged = scene if f == 1.0 else decimate(scene, int(round(f * len(scene))))
            a = codec.analyse(merged)
            before = len(fid.probes)
            offset, q, _, cache = pipeline._search(a, fid, preset.psnr, preset.lpips, preset.start, lambda _: None)
            if not any(p.passed and not p.screening and p.quality == q for p in fid.probes[before:]):
                continue
            size = sum(len(b) for _, b in codec.to_streams(cache[q]))
            if best is None or size < best[0]:
                best = (size, f, a, offset, q, cache[q])
        if best is None:
            print(f"| {name} | {len(scene)} | - | - | - | - | **no** | - | - | - |", flush=True)
            continue
        size0, f, a, offset, q, qs = best
        imgs = render_all(codec.dequantize(qs), cams)
        print(f"| {name} | {len(scene)} | {f:g} | untuned | {mean_psnr(imgs, fid.reference):.2f} | "
              f"{mean_lpips(imgs, fid.reference):.4f} | yes | {size0} | 1.000 | {time.perf_counter() - t:.0f} |",
              flush=True)
        targets = render_all(scene, finetune.training_cameras(scene, ()))
        for h in args.headroom:
            t = time.perf_counter()
            tuned = finetune.finetune(codec.quantize(a, q - h, offset), args.steps, scene, (), targets)
            imgs = render_all(codec.dequantize(tuned), cams)
            psnr, lp = mean_psnr(imgs, fid.reference), mean_lpips(imgs, fid.reference)
            met = psnr >= preset.psnr and lp <= preset.lpips
            size = sum(len(b) for _, b in codec.to_streams(tuned))
            print(f"| {name} | {len(scene)} | {f:g} | {h:g} | {psnr:.2f} | {lp:.4f} | {'yes' if met else 'no'} | "
                  f"{size} | {size / size0:.3f} | {time.perf_counter() - t:.0f} |", flush=True)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("experiment", choices=["allocation", "sweep", "rd", "coders", "predict", "prune", "search",
                                           "finetune", "premerge", "tuned", "pipeline"])
    p.add_argument("--preset", default="small", help="premerge: the preset whose target is met")
    p.add_argument("--fractions", type=float, nargs="+", default=[1.0, 0.55, 0.35, 0.25],
                   help="premerge: fractions of the splats to merge to first (1 = no merging; first = reference)")
    p.add_argument("--scenes", nargs="*", default=[], help="premerge: only these scenes")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--headroom", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75],
                   help="tuned: qualities below the searched one to fine-tune at")
    p.add_argument("--extra", nargs="*", default=[], help="tuned: scene files to add, as tiles (as_tile)")
    p.add_argument("--finetunes", type=int, nargs="*", default=None,
                   help="pipeline: fine-tuning steps to compress with (default: none, then the preset's)")
    p.add_argument("--set", nargs="*", default=[],
                   help="constants, e.g. STEP_POSITION=0.0156 (codec) or finetune.LOSS_POWER=2 (any mode)")
    p.add_argument("--settings", nargs="*", default=[], help="Settings fields, e.g. levels=1")
    p.add_argument("--q", type=float, nargs="+", default=[0.0])
    p.add_argument("--small", action="store_true")
    p.add_argument("--views", type=int, default=24)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    args = p.parse_args()
    for item in args.set:  # NAME=VALUE (a codec constant) or MODULE.NAME=VALUE (of another splatfield.compress module)
        key, value = item.split("=")
        module, _, name = key.rpartition(".")
        target = importlib.import_module(f"splatfield.compress.{module}") if module else codec
        setattr(target, name, type(getattr(target, name))(value))  # an int constant stays an int
    experiments = {"allocation": allocation, "sweep": sweep, "rd": rd, "coders": coders, "predict": prediction,
                   "prune": pruning, "search": search,
                   "finetune": finetuning, "premerge": premerge,
                   "tuned": tuned_preset, "pipeline": pipeline_preset}
    experiments[args.experiment](args)


if __name__ == "__main__":
    main()
