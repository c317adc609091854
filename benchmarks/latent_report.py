"""Every number and figure of docs/LATENT.md: noise robustness, interpolation smoothness, clustering ARI,
uniqueness, generation and the latents-as-a-dataset example, for an SF-VAE and the parametric baseline.

    .venv/bin/python benchmarks/latent_report.py --sfvae sfvae-sh0 --param param-sh0 --out docs/latent/ \
        --markdown docs/LATENT.md

Writes the figures and results.json under --out and the markdown to --markdown (or stdout). The bars
(robustness on the full biker scene) are only claimed when --robust-subsample is 0 (the default).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, RandomSampler, TensorDataset, random_split

import splatfield as sf
from splatfield import vae
from splatfield.edit import colour_by_label, side_by_side
from splatfield.imageio import contact_sheet, save_image
from splatfield.orbit import orbit_cameras
from splatfield.plots import line_plot
from splatfield.render import render
from splatfield.segment import standardise
from splatfield.vae import latent_space as ls
from splatfield.vae.dataset import LatentDataset, save_latents

SCENES = Path(__file__).resolve().parents[2] / "shared" / "data" / "scenes"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def rel(path: Path, md: Path | None) -> str:
    """Path of a figure as the markdown links it."""
    if md is None:
        return str(path)
    try:
        return str(path.resolve().relative_to(md.resolve().parent))
    except ValueError:
        return str(path.resolve())


# ---------------------------------------------------------------------------------------------- studies
def run_robustness(codecs: dict, args, out: Path) -> dict:
    splats = sf.load(args.robust_scene)
    if args.robust_subsample:
        idx = torch.randperm(len(splats), generator=torch.Generator().manual_seed(0))[:args.robust_subsample]
        splats = splats[idx]
    cams = orbit_cameras(splats, args.views, args.width, args.height)
    last = [0.0]

    def progress(stage: str, done: int, total: int) -> None:
        if time.perf_counter() - last[0] > 30 or done == total:
            last[0] = time.perf_counter()
            log(f"  robustness: {stage} {done}/{total}")

    t0 = time.perf_counter()
    res = ls.robustness(codecs, splats, cams, args.sigmas, seed=0, progress=progress)
    res["total_seconds"] = time.perf_counter() - t0
    res["scene"] = Path(args.robust_scene).name
    res["subsample"] = args.robust_subsample
    save_image(line_plot(res["sigmas"], {n: res[n] for n in codecs}, f"latent noise: {res['scene']}",
                            "sigma (x per-dimension spread)", "PSNR vs original (dB)"), out / "robustness.png")
    return res


def run_interpolation(codecs: dict, args, out: Path) -> dict:
    degree = max(c.sh_degree for c in codecs.values())
    scene = sf.load(SCENES / args.interp_scene).with_sh_degree(degree)
    a, b = ls.random_pairs(scene, args.pairs, seed=0)
    t0 = time.perf_counter()
    study = ls.interpolation_study(a, b, codecs, steps=args.steps)
    study["seconds"] = time.perf_counter() - t0
    frames = study.pop("frames")
    study.pop("per_pair")
    # strips: the pairs whose ends are both the most opaque (the others are faint on the renders)
    visible = torch.minimum(a.opacities, b.opacities).argsort(descending=True)[:args.strips].tolist()
    study["strips"] = []
    for k, i in enumerate(visible):
        path = out / f"interpolation_{k}.png"
        save_image(ls.morph_strip(frames, index=i, tile=96), path)
        study["strips"].append(path.name)
    study["scene"] = args.interp_scene
    return study


def run_clustering(codecs: dict, args, out: Path) -> dict:
    a, b = (sf.load(SCENES / n) for n in args.cluster_scenes)
    splats, truth = side_by_side([a, b])
    t0 = time.perf_counter()
    study = ls.cluster_study(splats, truth, codecs, seed=0, position_weight=1.0)
    study["seconds"] = time.perf_counter() - t0
    labels = study.pop("labels")
    cam = orbit_cameras(splats, 1, 320, 240, elevation_degrees=35.0)[0]
    panels, names = [], []
    for name, lab in [("truth", {"features": truth})] + list(labels.items()):
        for key, value in lab.items():
            panels.append(render(colour_by_label(splats, value), cam).rgb.clamp(0, 1))
            names.append(name if key == "features" else f"{name} +position")
    save_image(contact_sheet(panels, names, columns=4, max_tile_width=320), out / "clusters.png")
    study["scenes"] = list(args.cluster_scenes)
    study["count"] = len(splats)
    return study


def run_uniqueness(codecs: dict, args) -> dict:
    degree = max(c.sh_degree for c in codecs.values())
    t0 = time.perf_counter()
    res = ls.uniqueness(codecs, n=args.uniq_n, seed=0, sh_degree=degree)
    res["seconds"] = time.perf_counter() - t0
    return res


def run_generation(codecs: dict, args, out: Path) -> dict:
    res = {}
    tiles, names = [], []
    for name, codec in codecs.items():
        g = ls.generate(codec, args.gen_n, seed=0, log_size=-2.0)
        cam = ls.framing_camera([g], 320, 320)
        tiles.append(render(g, cam, background=(0.08, 0.08, 0.08)).rgb.clamp(0, 1))
        names.append(name)
        res[name] = {"count": len(g), "finite": bool(all(torch.isfinite(t).all() for t in g.tensors().values())),
                     "median_opacity": float(g.opacities.median()),
                     "median_anisotropy": float((g.log_scales.amax(-1) - g.log_scales.amin(-1)).exp().median())}
    save_image(contact_sheet(tiles, names, columns=len(tiles), max_tile_width=320), out / "generation.png")
    return res


def _train_classifier(x: torch.Tensor, y: torch.Tensor, seed: int = 0, epochs: int = 20) -> dict:
    """A 2-layer MLP on (N, D) inputs, 80 / 20 split; test accuracy and the majority-class baseline.

    Runs on one thread: for a 64-wide MLP the intra-op threading overhead outweighs the work (30x slower
    with 2 threads on a busy 2-core machine).
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _fit_mlp(x, y, seed, epochs)
    finally:
        torch.set_num_threads(threads)


def _fit_mlp(x: torch.Tensor, y: torch.Tensor, seed: int, epochs: int) -> dict:
    torch.manual_seed(seed)
    ds = TensorDataset(x.float(), y)
    n_test = len(ds) // 5
    train_set, test_set = random_split(ds, [len(ds) - n_test, n_test], generator=torch.Generator().manual_seed(seed))
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], 64), torch.nn.ReLU(), torch.nn.Linear(64, 64),
                              torch.nn.ReLU(), torch.nn.Linear(64, int(y.max()) + 1))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    # batches of indices fetched in one indexing call each (item-by-item collation is ~100x slower here)
    sampler = BatchSampler(RandomSampler(train_set, generator=torch.Generator().manual_seed(seed)), 256, False)
    loader = DataLoader(train_set, sampler=sampler, batch_size=None)
    for _ in range(epochs):
        for xb, yb in loader:
            opt.zero_grad()
            torch.nn.functional.cross_entropy(net(xb), yb).backward()
            opt.step()
    xt, yt = test_set[list(range(len(test_set)))]
    with torch.no_grad():
        acc = float((net(xt).argmax(1) == yt).float().mean())
    majority = float(torch.bincount(yt).max()) / len(yt)
    return {"test_accuracy": acc, "majority_baseline": majority, "train": len(train_set), "test": n_test}


def run_dataset_example(codecs: dict, args) -> dict:
    """Which scene does a Gaussian come from? A classifier on latents loaded through LatentDataset."""
    scenes = [sf.load(SCENES / n) for n in args.cluster_scenes]
    res = {"scenes": list(args.cluster_scenes)}
    with tempfile.TemporaryDirectory() as work:
        for name, codec in codecs.items():
            files = []
            for label, s in enumerate(scenes):
                path = Path(work) / f"{name}_{label}.npz"
                save_latents(codec.encode(s), path, labels=label)
                files.append(path)
            ds = LatentDataset(files)
            res[name] = _train_classifier(ds.z, ds.labels)
    degree = max(c.sh_degree for c in codecs.values())
    theta = standardise(torch.cat([ls.theta_features(s.with_sh_degree(degree)) for s in scenes]))
    labels = torch.cat([torch.full((len(s),), i, dtype=torch.int64) for i, s in enumerate(scenes)])
    res["theta"] = _train_classifier(theta, labels)
    return res


# ---------------------------------------------------------------------------------------------- markdown
def fmt(v: float, nd: int = 3) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def markdown(results: dict, out: Path, md: Path | None) -> str:
    r = results
    L = ["# The latent space: robustness, interpolation, clustering, uniqueness, generation", "",
         "Generated by `benchmarks/latent_report.py` (do not edit by hand: rerun it). Models: "
         + ", ".join(f"`{k}` = `{v}`" for k, v in r["models"].items()) + f". Total time {r['seconds']:.0f} s on "
         f"{r['machine']}.", "",
         "Library: `splatfield.vae.latent_space` (`robustness`, `interpolate`, `smoothness`, `interpolation_study`, "
         "`cluster_study` (its k-means, features and ARI are `splatfield.segment`'s: `cluster_labels`, "
         "`theta_features`, `adjusted_rand_index`; `segment.cluster` clusters whole scenes, see "
         "[SEGMENT.md](SEGMENT.md)), `reparameterisations`, `uniqueness`, `generate`, "
         "`line_plot`, `morph_strip`, `false_colour`), `splatfield.vae.dataset` (`LatentDataset`, "
         "`save_latents`) and `splatfield.io.ply` (`write(splats.with_extras(cluster=labels), path)`, `read_extra`). "
         "CLI: `splatfield vae robustness | interpolate | cluster | uniqueness | sample` "
         "(each with `--help` and an example).", "",
         "Reproduce: `" + r["command"] + "`", ""]
    if "robustness" in r:
        ro = r["robustness"]
        L += ["## Noise robustness", "",
              f"Scene `{ro['scene']}` ({ro['count']:,} splats{', SUBSAMPLED: not the bar' if ro['subsample'] else ''}"
              f"), {ro['views']} orbit views at {ro['width']}x{ro['height']} (the cameras of `splatfield compare`). "
              "Each model encodes the scene once; one standard-normal draw (seed 0) of shape (N, D) is scaled by "
              "sigma times each latent dimension's standard deviation over the scene's latents and added to every "
              "latent; PSNR of the decoded scene's renders against the original's. sigma = 0 is the plain "
              "reconstruction.", "",
              "| sigma | " + " | ".join(f"{n} PSNR (dB)" for n in r["models"]) + " |",
              "|---|" + "---|" * len(r["models"])]
        for i, s in enumerate(ro["sigmas"]):
            L.append(f"| {s:g} | " + " | ".join(fmt(ro[n][i], 2) for n in r["models"]) + " |")
        L += [""]
        sig = ro["sigmas"]
        if 0.0 in sig:
            i0 = sig.index(0.0)
            for target, bar in ((0.1, 1.5), (0.3, 6.0)):
                if target in sig:
                    j = sig.index(target)
                    drops = ", ".join(f"{n} {ro[n][i0] - ro[n][j]:.2f} dB" for n in r["models"])
                    ok = ro["sfvae"][i0] - ro["sfvae"][j] < bar if "sfvae" in ro else False
                    verdict = "n/a (subsampled)" if ro["subsample"] else ("met" if ok else "NOT met")
                    L.append(f"- Loss from sigma 0 to {target:g}: {drops} (bar for the SF-VAE: < {bar} dB: {verdict}).")
        t = ro["seconds"]
        L += ["- Time: " + "; ".join(
            f"{n}: encode {t[n]['encode']:.1f} s, decode {np.mean(t[n]['decode']):.1f} s per sigma "
            f"({ro['count'] / np.mean(t[n]['decode']):,.0f} Gaussians/s), render {np.mean(t[n]['render']):.1f} s per "
            "sigma" for n in r["models"])
            + f"; total {ro['total_seconds']:.0f} s.",
            "", f"![robustness]({rel(out / 'robustness.png', md)})", ""]
    if "interpolation" in r:
        it = r["interpolation"]
        L += ["## Interpolation", "",
              "`interpolate(a, b, steps, method, codec)` morphs Gaussian i of `a` into Gaussian i of `b` (single "
              "Gaussians or whole scenes of equal count):", "",
              "- `latent`: lerp of z (and of the centre and log_size kept beside it), decoded; frame 0 is "
              "decode(encode(a)).",
              "- `theta`: lerp of means, log-scales, opacity logits and SH; quaternions by **slerp along the shorter "
              "arc** (q1 -> -q1 when q0.q1 < 0). Frames 0 and T-1 are `a` and `b` exactly.",
              "- `theta_linear`: as `theta` but the raw quaternion components are lerped too: the naive "
              "interpolation of raw parameters that the paper says jitters.", "",
              "**Smoothness** of a morph g_0..g_T: max_t W2(g_t, g_t+1) / mean_t W2(g_t, g_t+1); 1.0 means perfectly "
              "even steps. W2 is the *exact* Wasserstein-2 distance (optimal assignment, `scipy` "
              "`linear_sum_assignment`: uniform clouds of equal size) between the 96-point fields (`field.sample`) of "
              "consecutive Gaussians in the normalised frame (centre and size removed: what the SF-VAE encodes), "
              f"ground cost |dx|^2 + {it['lam']:g} (|d rgb|^2 + |d opacity|^2). Size and position are excluded "
              "because they move the same way (log-linearly / linearly) in every method, and an e-fold size change "
              "per step would swamp every other change. "
              f"{it['pairs']} random pairs of distinct Gaussians of `{it['scene']}` (moved to the origin), "
              f"{it['steps']} frames each ({it['seconds']:.0f} s).", "",
              "| method | median | mean | p90 | max |", "|---|---|---|---|---|"]
        for name, s in it["smoothness"].items():
            L.append(f"| {name} | {fmt(s['median'])} | {fmt(s['mean'])} | {fmt(s['p90'])} | {fmt(s['max'])} |")
        L += ["", "Rows: " + ", ".join(it["smoothness"]) + "; columns: frames (one fixed camera per strip).", ""]
        L += [f"![morph {k}]({rel(out / p, md)})" for k, p in enumerate(it["strips"])] + [""]
    if "clustering" in r:
        cl = r["clustering"]
        L += ["## Clustering", "",
              f"Ground truth: `{cl['scenes'][0]}` and `{cl['scenes'][1]}` side by side ({cl['count']:,} splats), each "
              "scaled to unit robust extent (so absolute splat size is no trivial cue for theta) and separated "
              f"along x. k-means (k = {cl['k']}, k-means++ init, best of 3) on standardised features: SF latents, "
              "baseline latents, raw theta (unit quaternion with w >= 0, log-scales, opacity logit, SH: theta minus "
              "position); and each with the position appended (weight 1: the same total variance as the "
              "features) - position alone separates the two scenes, so the +position column is near-trivial. "
              "Adjusted Rand index against the scene of origin (1 = perfect, 0 = chance):", "",
              "| features | ARI | ARI with position |", "|---|---|---|"]
        for name, a in cl["ari"].items():
            L.append(f"| {name} | {fmt(a['features'])} | {fmt(a['features+position'])} |")
        L += ["", "False colour by cluster (first: the truth). `splatfield vae cluster A B --out DIR` also writes "
              "`clusters_<method>.ply`: the splats with a `property int cluster` (graphdeco layout otherwise).", "",
              f"![clusters]({rel(out / 'clusters.png', md)})", ""]
    if "uniqueness" in r:
        un = r["uniqueness"]
        L += ["## Uniqueness (embedding collisions)", "",
              f"{un['n']} random Gaussians of the training distribution; for each, re-parameterisations that describe "
              "the same Gaussian (same covariance, opacity and world-frame SH): `negate_quat` (q -> -q), "
              "`cycle_axes` (axes and scales permuted cyclically), `swap_axes` (two axes swapped, the third "
              "negated), `flip_axes` (two axes negated), `combined`. Distance between the embeddings of a Gaussian "
              "and of its copy, relative to the median distance between different Gaussians' embeddings. Raw theta: "
              "(q, log-scales, opacity logit, SH) as stored, standardised. The ParamVAE canonicalises the "
              "rotation of its input (`canonical_rotation`), so its latents are invariant by construction too; "
              "the SF-VAE's template is closed under these symmetries and its encoder max-pools, so its latents are "
              "invariant without a canonical form.", "",
              "| method | " + " | ".join(un["variants"]) + " | max over all |",
              "|---|" + "---|" * (len(un["variants"]) + 1)]
        for name, m in un["methods"].items():
            L.append(f"| {name} | " + " | ".join(f"{m['relative'][v]['median']:.2g}" for v in un["variants"])
                     + f" | {m['all']['max']:.2g} |")
        if "sfvae" in un["methods"]:
            mx = un["methods"]["sfvae"]["all"]["max"]
            L += ["", f"Medians per variant. Bar: SF latents of equivalent re-parameterisations closer than 1% of the "
                  f"median inter-Gaussian distance: max {mx:.2g} ({'met' if mx < 0.01 else 'NOT met'})."]
        L += [""]
    if "generation" in r:
        ge = r["generation"]
        L += ["## Generation", "",
              "`generate(codec, n, seed, centers=None, log_size=-2)` decodes z ~ N(0, I) at grid centres "
              "(`splatfield vae sample N OUT`). All outputs are valid Gaussians (finite, unit quaternions; opacity "
              "logits clamped to +-20).", "",
              "| model | count | all finite | median opacity | median anisotropy (largest / smallest scale) |",
              "|---|---|---|---|---|"]
        for name, g in ge.items():
            L.append(f"| {name} | {g['count']} | {g['finite']} | {g['median_opacity']:.3f} | "
                     f"{g['median_anisotropy']:.2f} |")
        L += ["", f"![generation]({rel(out / 'generation.png', md)})", ""]
    if "dataset" in r:
        ds = r["dataset"]
        L += ["## Latents as a dataset", "",
              "`save_latents(latents, path, labels=...)` writes the `Latents.save` file plus a labels array; "
              "`LatentDataset(paths, labels=None, as_dict=False)` loads one or several files as a "
              "`torch.utils.data.Dataset` of `(z, label)` (or dicts with z / center / log_size / label).", "",
              "```python",
              "for label, scene in enumerate([fruit_drops, tile_lod2]):",
              "    save_latents(codec.encode(scene), f'{label}.npz', labels=label)",
              "ds = LatentDataset(['0.npz', '1.npz'])",
              "loader = DataLoader(ds, batch_size=256, shuffle=True)   # (z (B, D), label (B,))",
              "```", "",
              f"Worked example: which scene does a Gaussian come from (`{ds['scenes'][0]}` vs `{ds['scenes'][1]}`)? "
              "An MLP D -> 64 -> 64 -> 2 (Adam 3e-3, 20 epochs, batch 256) on an 80 / 20 split:", "",
              "| input | test accuracy | majority class |", "|---|---|---|"]
        for name in [n for n in ds if n != "scenes"]:
            L.append(f"| {name} | {ds[name]['test_accuracy']:.3f} | {ds[name]['majority_baseline']:.3f} |")
        L += [""]
    return "\n".join(L) + "\n"


# ---------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sfvae", default="sfvae-sh0")
    p.add_argument("--param", default="param-sh0")
    p.add_argument("--out", type=Path, default=Path("docs/latent"))
    p.add_argument("--markdown", type=Path, default=None, help="Write the markdown here (default: stdout).")
    p.add_argument("--robust-scene", default=str(SCENES / "biker.compressed.ply"))
    p.add_argument("--robust-subsample", type=int, default=0, help="Development only: a random subset (0: all).")
    p.add_argument("--sigmas", type=lambda s: [float(v) for v in s.split(",")], default=list(ls.DEFAULT_SIGMAS))
    p.add_argument("--views", type=int, default=4)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--interp-scene", default="fruit_drops_sh3.ply")
    p.add_argument("--pairs", type=int, default=64)
    p.add_argument("--steps", type=int, default=9)
    p.add_argument("--strips", type=int, default=3)
    p.add_argument("--cluster-scenes", nargs=2, default=["fruit_drops_sh3.ply", "tile_lod2_sh3.ply"])
    p.add_argument("--uniq-n", type=int, default=1000)
    p.add_argument("--gen-n", type=int, default=64)
    p.add_argument("--skip", nargs="*", default=[], choices=["robustness", "interpolation", "clustering", "uniqueness",
                                                             "generation", "dataset"])
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default).")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    codecs = {"sfvae": vae.load(args.sfvae), "param": vae.load(args.param)}
    import platform

    results: dict = {"models": {n: c.model_id for n, c in codecs.items()},
                     "command": " ".join([".venv/bin/python", "benchmarks/latent_report.py", *(argv or sys.argv[1:])]),
                     "machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} threads"}
    t0 = time.perf_counter()
    steps = [("uniqueness", lambda: run_uniqueness(codecs, args)),
             ("interpolation", lambda: run_interpolation(codecs, args, args.out)),
             ("clustering", lambda: run_clustering(codecs, args, args.out)),
             ("generation", lambda: run_generation(codecs, args, args.out)),
             ("dataset", lambda: run_dataset_example(codecs, args)),
             ("robustness", lambda: run_robustness(codecs, args, args.out))]
    for name, fn in steps:
        if name in args.skip:
            continue
        log(f"{name} ...")
        t = time.perf_counter()
        results[name] = fn()
        log(f"{name}: {time.perf_counter() - t:.0f} s")
    results["seconds"] = time.perf_counter() - t0
    (args.out / "results.json").write_text(json.dumps(results, indent=1))
    text = markdown(results, args.out, args.markdown)
    if args.markdown is None:
        print(text)
    else:
        args.markdown.write_text(text)
        log(f"wrote {args.markdown}")
    return results


if __name__ == "__main__":
    main()
