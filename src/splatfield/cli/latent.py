"""`splatfield vae robustness / interpolate / cluster / uniqueness / sample`: the latent-space studies of
``splatfield.vae.latent_space`` from the command line (docs/LATENT.md)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from ._app import (
    CamerasOption,
    SpzFrame,
    SpzFrameOption,
    _cameras,
    _check_destination,
    _load,
    _progress,
    _save,
    console,
)
from .vae import vae_app

SfvaeOption = Annotated[str | None, typer.Option(
    "--sfvae", help="SF-VAE: shipped name, model file or training folder; default sfvae-sh0 / sfvae-sh3 "
    "by the scene's SH degree.")]
ParamOption = Annotated[str | None, typer.Option(
    "--param", help="Parametric baseline: shipped name, model file or training folder; default param-sh0 / "
    "param-sh3 by the scene's SH degree.")]
JsonOption = Annotated[bool, typer.Option("--json", help="Print the results as one JSON object on stdout.")]


def _codecs(sfvae: str | None, param: str | None, sh_degree: int) -> dict:
    from .. import vae

    tag = "sh0" if sh_degree == 0 else "sh3"
    return {"sfvae": vae.load(sfvae or f"sfvae-{tag}"), "param": vae.load(param or f"param-{tag}")}


class _StageBars:
    """A rich progress bar per stage label, as ``latent_space.StageProgress`` reports them."""

    def __init__(self, progress) -> None:
        self.progress = progress
        self.tasks: dict[str, int] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage not in self.tasks:
            self.tasks[stage] = self.progress.add_task(stage, total=total)
        self.progress.update(self.tasks[stage], completed=done, total=total)


def _parse_sigmas(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or any(v < 0 for v in values):
        raise typer.BadParameter(f"--sigmas must be comma-separated non-negative numbers such as 0,0.1,0.3; "
                                 f"got {text!r}")
    return values


def _print_json(obj: dict) -> None:
    print(json.dumps(obj, indent=1))


@vae_app.command("robustness")
def robustness_cmd(
    scene: Annotated[Path, typer.Argument(help="Scene to encode, perturb and decode.")],
    sigmas: Annotated[str, typer.Option(help="Noise sizes, comma-separated, in units of each latent dimension's "
                                             "spread over the scene.")] = "0,0.05,0.1,0.2,0.3,0.5",
    sfvae: SfvaeOption = None,
    param: ParamOption = None,
    views: Annotated[int, typer.Option(help="Orbit views, framed on the scene (as `compare`).")] = 8,
    width: Annotated[int, typer.Option(help="Render width.")] = 640,
    height: Annotated[int, typer.Option(help="Render height.")] = 480,
    cameras: CamerasOption = None,
    seed: Annotated[int, typer.Option(help="Seed of the noise draw (the same draw is scaled by every sigma).")] = 0,
    out: Annotated[Path | None, typer.Option(help="Write robustness.png (both curves) and robustness.json here.")]
    = None,
    as_json: JsonOption = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Scene PSNR vs the original render after Gaussian noise on every latent, SF-VAE and baseline.

    Example: [bold]splatfield vae robustness biker.compressed.ply --views 4 --width 320 --height 240 --out rob/[/bold]
    """
    from ..vae.latent_outputs import write_robustness
    from ..vae.latent_space import robustness

    values = _parse_sigmas(sigmas)
    splats = _load(scene, spz_frame)
    codecs = _codecs(sfvae, param, splats.sh_degree)
    cams = _cameras(splats, cameras, views, width, height)
    with _progress() as progress:
        result = robustness(codecs, splats, cams, values, seed, progress=_StageBars(progress))
    result["scene"] = str(scene)
    result["models"] = {name: codec.model_id for name, codec in codecs.items()}
    if out is not None:
        write_robustness(result, list(codecs), out, f"latent noise robustness: {scene.name}")
    if as_json:
        _print_json(result)
        return
    for name in codecs:
        console.print(f"{name}: " + ", ".join(f"sigma {s:g}: {p:.2f} dB" for s, p in zip(values, result[name],
                                                                                          strict=True)))


@vae_app.command("interpolate")
def interpolate_cmd(
    a: Annotated[Path, typer.Argument(help="Splat file A (start).")],
    b: Annotated[Path, typer.Argument(help="Splat file B (end): as many splats as A, unless --index-a/-b are given.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder: strip.png and interpolate.json.")],
    steps: Annotated[int, typer.Option(help="Frames, both ends included.")] = 9,
    index_a: Annotated[int | None, typer.Option(help="Morph only Gaussian INDEX_A of A (with --index-b).")] = None,
    index_b: Annotated[int | None, typer.Option(help="... into Gaussian INDEX_B of B.")] = None,
    pairs: Annotated[int, typer.Option(help="Scene mode: corresponding pairs (random indices) measured.")] = 64,
    sfvae: SfvaeOption = None,
    param: ParamOption = None,
    lam: Annotated[float, typer.Option(help="Colour / opacity weight of the W2 ground cost.")] = 1.0,
    seed: Annotated[int, typer.Option(help="Seed of the measured pairs.")] = 0,
    tile: Annotated[int, typer.Option(help="Strip tile size in pixels.")] = 128,
    as_json: JsonOption = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Morph A into B in SF latent space, baseline latent space and theta space; smoothness of each.

    Smoothness: largest step / mean step of the exact W2 between the normalised fields of consecutive
    frames (1.0 = perfectly even). The strip shows one row per method. Without --index-a/-b the smoothness
    is measured on --pairs random corresponding splats and the strip morphs the whole scenes (every splat
    is decoded per frame: slow for large scenes with the SF-VAE).

    Example: [bold]splatfield vae interpolate a.ply b.ply --index-a 3 --index-b 17 --steps 9 --out morph/[/bold]
    """
    import torch

    from ..vae.latent_outputs import scene_morph_strip, write_interpolation
    from ..vae.latent_space import LatentSpaceError, interpolation_study, morph_strip

    sa, sb = _load(a, spz_frame), _load(b, spz_frame)
    if (index_a is None) != (index_b is None):
        raise typer.BadParameter("give both --index-a and --index-b, or neither")
    single = index_a is not None
    if single:
        for name, idx, s in (("--index-a", index_a, sa), ("--index-b", index_b, sb)):
            if not 0 <= idx < len(s):
                raise typer.BadParameter(f"{name} {idx} is out of range for {len(s)} splats")
        sa, sb = sa[index_a], sb[index_b]
    elif len(sa) != len(sb):
        raise LatentSpaceError(f"{a.name} has {len(sa):,} splats and {b.name} {len(sb):,}: scene interpolation "
                               "morphs splat i into splat i, so give scenes of equal count or pick one Gaussian "
                               "of each with --index-a/--index-b")
    codecs = _codecs(sfvae, param, max(sa.sh_degree, sb.sh_degree))
    if single:
        ma, mb = sa, sb
    else:
        idx = torch.randperm(len(sa), generator=torch.Generator().manual_seed(seed))[:pairs]
        ma, mb = sa[idx], sb[idx]
    with _progress() as progress:
        task = progress.add_task("interpolating", total=None)
        study = interpolation_study(ma, mb, codecs, steps, lam=lam)
        progress.update(task, completed=1, total=1)
    frames = study.pop("frames")
    strip = morph_strip(frames, index=0, tile=tile) if single else scene_morph_strip(sa, sb, codecs, steps, tile)
    study.update({"a": str(a), "b": str(b), "index_a": index_a, "index_b": index_b,
                  "models": {name: codec.model_id for name, codec in codecs.items()}})
    write_interpolation(study, strip, out)
    if as_json:
        _print_json(study)
        return
    for name, s in study["smoothness"].items():
        console.print(f"{name}: smoothness median {s['median']:.3f}, p90 {s['p90']:.3f} (1.0 = even steps)")
    console.print(f"wrote {out / 'strip.png'} and {out / 'interpolate.json'}")


@vae_app.command("cluster")
def cluster_cmd(
    a: Annotated[Path, typer.Argument(help="Scene A (ground-truth group 0).")],
    b: Annotated[Path, typer.Argument(help="Scene B (group 1), placed beside A.")],
    k: Annotated[int | None, typer.Option(help="Clusters (default: the number of ground-truth groups, 2).")] = None,
    position_weight: Annotated[float, typer.Option(help="Weight of position in the '+position' variant (1: the "
                                                        "same total variance as the features).")] = 1.0,
    normalise: Annotated[bool, typer.Option(help="Scale each scene to unit extent before compositing.")] = True,
    sfvae: SfvaeOption = None,
    param: ParamOption = None,
    seed: Annotated[int, typer.Option(help="k-means seed.")] = 0,
    out: Annotated[Path | None, typer.Option(help="Write clusters_<method>.ply (property int cluster), "
                                             "composite.ply and clusters.png here.")] = None,
    width: Annotated[int, typer.Option(help="Figure tile width.")] = 320,
    height: Annotated[int, typer.Option(help="Figure tile height.")] = 240,
    as_json: JsonOption = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """k-means on SF latents, baseline latents and raw theta of two scenes side by side; ARI vs the truth.

    Example: [bold]splatfield vae cluster fruit_drops_sh3.ply tile_lod2_sh3.ply --out clusters/ --json[/bold]
    """
    from ..edit import side_by_side
    from ..vae.latent_outputs import write_clusters
    from ..vae.latent_space import cluster_study

    sa, sb = _load(a, spz_frame), _load(b, spz_frame)
    splats, truth = side_by_side([sa, sb], normalise=normalise)
    codecs = _codecs(sfvae, param, splats.sh_degree)
    with _progress() as progress:
        task = progress.add_task("clustering", total=None)
        study = cluster_study(splats, truth, codecs, k, seed, position_weight)
        progress.update(task, completed=1, total=1)
    labels = study.pop("labels")
    result = {**study, "a": str(a), "b": str(b), "count": len(splats), "normalise": normalise,
              "models": {name: codec.model_id for name, codec in codecs.items()}}
    if out is not None:
        write_clusters(out, splats, truth, labels, width, height)
    if as_json:
        _print_json(result)
        return
    for name, ari in study["ari"].items():
        console.print(f"{name}: ARI {ari['features']:.3f} (features), {ari['features+position']:.3f} (+position)")


@vae_app.command("uniqueness")
def uniqueness_cmd(
    n: Annotated[int, typer.Option(help="Random Gaussians (training distribution).")] = 512,
    sh_degree: Annotated[int, typer.Option(help="SH degree of the Gaussians (and the default models).")] = 0,
    seed: Annotated[int, typer.Option(help="Seed of the Gaussians.")] = 0,
    sfvae: SfvaeOption = None,
    param: ParamOption = None,
    as_json: JsonOption = False,
) -> None:
    """Embedding collisions: latent distance of re-parameterised copies of a Gaussian / median distance.

    Example: [bold]splatfield vae uniqueness --n 1000 --json[/bold]
    """
    from ..vae.latent_space import uniqueness

    if not 0 <= sh_degree <= 3:
        raise typer.BadParameter(f"--sh-degree must be 0..3, got {sh_degree}")
    codecs = _codecs(sfvae, param, sh_degree)
    result = uniqueness(codecs, n, seed, sh_degree)
    result["models"] = {name: codec.model_id for name, codec in codecs.items()}
    if as_json:
        _print_json(result)
        return
    for name, m in result["methods"].items():
        console.print(f"{name}: re-parameterised copies at median {m['all']['median']:.3g}, max "
                      f"{m['all']['max']:.3g} x the median inter-Gaussian distance")


def _read_centers(path: Path, spz_frame: SpzFrame):
    import numpy as np
    import torch

    if path.suffix == ".npy":
        arr = np.load(path)
    elif path.suffix in (".txt", ".csv"):
        arr = np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None, ndmin=2)
    else:
        return _load(path, spz_frame).means
    return torch.as_tensor(np.asarray(arr, dtype=np.float32))


@vae_app.command("sample")
def sample_cmd(
    n: Annotated[int, typer.Argument(help="Number of Gaussians to generate.")],
    out: Annotated[Path, typer.Argument(help="Output splat file.")],
    model: Annotated[str, typer.Option(help="Model: shipped name, model file or training folder.")] = "sfvae-sh0",
    seed: Annotated[int, typer.Option(help="Seed of z ~ N(0, I).")] = 0,
    log_size: Annotated[float, typer.Option(help="Log of each Gaussian's size (its largest standard deviation).")]
    = -2.0,
    spacing: Annotated[float | None, typer.Option(help="Grid spacing (default 6 sizes).")] = None,
    centers: Annotated[Path | None, typer.Option(help="Centres instead of a grid: .npy / .txt / .csv (N, 3), or a "
                                                 "splat file whose means are used.")] = None,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Generate Gaussians by decoding z ~ N(0, I), placed on a grid (or at given centres).

    Example: [bold]splatfield vae sample 64 samples.ply --model sfvae-sh0 --seed 1[/bold]
    """
    from .. import vae
    from ..vae.latent_space import generate

    if n < 1:
        raise typer.BadParameter(f"N must be positive, got {n}")
    _check_destination(out)
    pos = _read_centers(centers, spz_frame) if centers is not None else None
    splats = generate(vae.load(model), n, seed, pos, log_size, spacing)
    console.print(f"wrote {out}: {_save(splats, out, spz_frame)} (generated)")
