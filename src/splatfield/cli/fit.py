"""``splatfield fit`` (posed photos -> a scene) and ``splatfield eval`` (a scene against the photos)."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from ._app import _check_destination, _load, _save, app, console


class StrategyName(str, Enum):
    auto = "auto"
    mcmc = "mcmc"
    default = "default"


class DeviceName(str, Enum):
    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"


class SplitName(str, Enum):
    test = "test"
    train = "train"
    all = "all"


DataArgument = Annotated[Path, typer.Argument(
    help="A COLMAP folder (images/ + sparse/ or sparse/0/), a transforms.json or its folder, or a Middlebury "
         "folder (its *_par.txt inside).")]
DownscaleOption = Annotated[float | None, typer.Option(
    "--downscale", help="Train / evaluate at the photos' size divided by this.")]
MaxSideOption = Annotated[int | None, typer.Option(
    "--max-side", help="Train / evaluate with the longer side at most this many pixels (default 512).")]
TestEveryOption = Annotated[int, typer.Option(
    "--test-every", help="Hold out every k-th view (0, k, 2k, ...: the 3DGS convention); 0 holds out none.")]
TestViewsOption = Annotated[str | None, typer.Option(
    "--test-views", help="Comma-separated names of the views to hold out (instead of --test-every).")]
BackgroundOption = Annotated[str, typer.Option(
    "--background", help="The colour behind the subject: black, white, r,g,b in [0, 1], or random (photos with "
                         "alpha: a new colour every step).")]


def _views(text: str | None) -> list[str] | None:
    return None if text is None else [v.strip() for v in text.split(",") if v.strip()]


@app.command()
def fit(
    data: DataArgument,
    out: Annotated[Path, typer.Argument(help="Output scene file (.ply, .spz, ...; the format from the extension).")],
    iterations: Annotated[int | None, typer.Option(
        "--iterations", help="Optimiser steps (default: 3000 on a CPU, 30000 on CUDA).")] = None,
    downscale: DownscaleOption = None,
    max_side: MaxSideOption = None,
    strategy: Annotated[StrategyName, typer.Option(
        "--strategy", help="Densification: default (clone / split / prune, graphdeco's), mcmc (3DGS as MCMC), or "
                           "auto (default: it did better on the validation scenes).")] = StrategyName.auto,
    max_splats: Annotated[int, typer.Option(
        "--max-splats", help="The budget of Gaussians (MCMC grows to it; default densification stops at it).")]
    = 100_000,
    test_every: TestEveryOption = 8,
    test_views: TestViewsOption = None,
    background: BackgroundOption = "black",
    sh_degree: Annotated[int, typer.Option("--sh-degree", help="Highest SH degree (0-3).")] = 3,
    exposure: Annotated[bool | None, typer.Option(
        "--exposure/--no-exposure", help="Learn a gain and offset per photo and channel (photos whose exposure "
        "or white balance differ); the scene is written without them. Default: FitConfig's.")] = None,
    device: Annotated[DeviceName, typer.Option(
        "--device", help="auto (CUDA with gsplat when present), cpu (every core) or cuda.")] = DeviceName.auto,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random draw.")] = 0,
    work_dir: Annotated[Path | None, typer.Option(
        "--work-dir", help="Where the log, checkpoints and report go (default: OUT's name + _fit, beside it).")]
    = None,
    checkpoint_every: Annotated[int, typer.Option("--checkpoint-every", help="Steps between checkpoints.")] = 500,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue from the work folder's last checkpoint (same settings).")] = False,
) -> None:
    """Fit a 3DGS scene to posed photos; write it, with cameras.json, log.csv and report.md in the work folder.

    Example: [bold]splatfield fit data/garden garden.ply --downscale 4 --iterations 3000[/bold]
    """
    from ..fit import FitConfig, load_dataset
    from ..fit import fit as fit_scene

    _check_destination(out)
    config = FitConfig(iterations=iterations, downscale=downscale, max_side=max_side, strategy=strategy.value,
                       max_splats=max_splats, test_every=test_every, test_views=_views(test_views),
                       background=background, sh_degree=sh_degree, device=device.value, seed=seed,
                       checkpoint_every=checkpoint_every, **({} if exposure is None else {"exposure": exposure}))
    dataset = load_dataset(data)
    folder = work_dir if work_dir is not None else out.with_name(out.name.split(".")[0] + "_fit")
    splats = fit_scene(dataset, config, folder, progress=console.is_terminal, resume=resume)
    console.print(f"wrote {_save(splats, out)}", highlight=False)
    summary = json.loads((folder / "eval.json").read_text())
    for split in ("test", "train"):
        if split in summary:
            r = summary[split]
            lp = "n/a" if r["lpips"] is None else f"{r['lpips']:.4f}"
            console.print(f"{split}: {len(r['views'])} views, PSNR {r['psnr']:.2f} dB, SSIM {r['ssim']:.4f}, "
                          f"LPIPS {lp}", highlight=False)
    console.print(f"{summary['wall_s']:.0f} s; report: {folder / 'report.md'}", highlight=False)


@app.command("eval")
def eval_(
    scene: Annotated[Path, typer.Argument(help="The fitted scene (any splat file).")],
    data: DataArgument,
    split: Annotated[SplitName, typer.Option("--split", help="The views to score.")] = SplitName.test,
    downscale: DownscaleOption = None,
    max_side: MaxSideOption = None,
    test_every: TestEveryOption = 8,
    test_views: TestViewsOption = None,
    background: BackgroundOption = "black",
    as_json: Annotated[bool, typer.Option("--json", help="Print {psnr, ssim, lpips, views} as JSON.")] = False,
) -> None:
    """Score a scene against a dataset's photos: PSNR, SSIM and LPIPS per view and their means, with the split and
    resolution options of `fit`.

    Example: [bold]splatfield eval garden.ply data/garden --downscale 4 --json[/bold]
    """
    from rich.console import Console
    from rich.table import Table

    from ..fit import FitConfig, evaluate, load_dataset

    config = FitConfig(downscale=downscale, max_side=max_side, test_every=test_every, test_views=_views(test_views),
                       background=background)
    dataset = load_dataset(data)
    result = evaluate(_load(scene), dataset, config, split.value)
    if as_json:
        print(json.dumps(result.to_dict(), indent=1))
        return
    table = Table(title=f"{scene.name} on {len(result.views)} {split.value} views ({result.width}x{result.height})")
    for col in ("view", "PSNR (dB)", "SSIM", "LPIPS"):
        table.add_column(col, justify="right")

    def lp(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.4f}"

    for v in result.views:
        table.add_row(v.name, f"{v.psnr:.2f}", f"{v.ssim:.4f}", lp(v.lpips))
    table.add_row("[bold]mean", f"[bold]{result.psnr:.2f}", f"[bold]{result.ssim:.4f}", f"[bold]{lp(result.lpips)}")
    Console().print(table)
