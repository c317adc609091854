"""Commands of the Gaussian-embedding codec: encode / decode / reconstruct, and `splatfield vae ...`."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from ._app import CamerasOption, SpzFrame, SpzFrameOption, _check_destination, _load, _progress, app, console

vae_app = typer.Typer(help="Train and evaluate Gaussian-embedding models (SF-VAE and the parametric baseline).",
                      no_args_is_help=True)
app.add_typer(vae_app, name="vae")

ModelOption = Annotated[
    str | None,
    typer.Option("--model", help="Shipped name (sfvae-sh0, sfvae-sh3, param-sh0, param-sh3), model file or "
                 "training folder; default: the shipped SF-VAE matching the scene's SH degree."),
]


class Precision(str, Enum):
    auto = "auto"
    float32 = "float32"
    bfloat16 = "bfloat16"


PrecisionOption = Annotated[
    Precision,
    typer.Option("--precision", help="Network precision: auto (bfloat16 where the CPU has bfloat16 matrix units, "
                 "or on a GPU), float32 or bfloat16."),
]


def _default_model(sh_degree: int) -> str:
    return "sfvae-sh0" if sh_degree == 0 else "sfvae-sh3"


def _codec(model: str | None, sh_degree: int, precision: Precision = Precision.auto):
    from .. import vae

    return vae.load(model or _default_model(sh_degree), precision=precision.value)


def _with_progress(label: str, fn, *args, **kwargs):
    with _progress() as progress:
        task = progress.add_task(label, total=None)

        def update(done: int, total: int) -> None:
            progress.update(task, completed=done, total=total)

        return fn(*args, progress=update, **kwargs)


def _frame_options(path: Path, spz_frame: SpzFrame, reading: bool) -> dict:
    from ..io import detect_format, output_format

    fmt = (detect_format(path) if path.exists() else None) if reading else output_format(path)
    return {"frame": spz_frame.value} if fmt == "spz" else {}


SplatRangeOption = Annotated[
    str | None,
    typer.Option("--splats", metavar="START:STOP", help="Only splats START..STOP-1 of the scene (how `splatfield "
                 "batch` splits a huge scene into parts)."),
]


def _splat_range(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    start, sep, stop = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return int(start), int(stop)
    except ValueError:
        raise typer.BadParameter(f"--splats expects START:STOP (two integers), got {text!r}") from None


def _scene_sh_degree(path: Path) -> int:
    from ..io import file_info

    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    return file_info(path).sh_degree


@app.command()
def encode(
    src: Annotated[Path, typer.Argument(help="Input splat file.")],
    dst: Annotated[Path, typer.Argument(help="Output latents (.npz: centers, log_size, z, sh_degree, model_id).")],
    model: ModelOption = None,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
    precision: PrecisionOption = Precision.auto,
    splats: SplatRangeOption = None,
) -> None:
    """Encode every Gaussian of a scene into a latent vector (PLY / SPZ scenes are read a chunk at a time).

    Example: [bold]splatfield encode scene.ply scene.latents.npz --model sfvae-sh0[/bold]
    """
    from ..vae.files import encode_file

    codec = _codec(model, _scene_sh_degree(src), precision)
    latents = _with_progress("encoding", encode_file, codec, src, dst,
                             read_options=_frame_options(src, spz_frame, True), splat_range=_splat_range(splats))
    console.print(f"wrote {dst}: {len(latents):,} latents of dimension {latents.z.shape[1]} ({codec.model_id})")


@app.command()
def decode(
    src: Annotated[Path, typer.Argument(help="Latents written by `splatfield encode`.")],
    dst: Annotated[Path, typer.Argument(help="Output splat file.")],
    model: ModelOption = None,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
    precision: PrecisionOption = Precision.auto,
) -> None:
    """Decode latents back into Gaussians (with the model that encoded them).

    Example: [bold]splatfield decode scene.latents.npz decoded.ply[/bold]
    """
    from .. import vae
    from ..vae.files import decode_file

    _check_destination(dst)
    latents = vae.Latents.load(src)
    name = model or latents.model_id.split("@")[0]
    codec = vae.load(name, precision=precision.value)
    info = _with_progress("decoding", decode_file, codec, latents, dst,
                          write_options=_frame_options(dst, spz_frame, False))
    console.print(f"wrote {dst}: {info}")


@app.command()
def reconstruct(
    src: Annotated[Path, typer.Argument(help="Input splat file.")],
    dst: Annotated[Path, typer.Argument(help="Output splat file.")],
    model: ModelOption = None,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
    precision: PrecisionOption = Precision.auto,
    splats: SplatRangeOption = None,
) -> None:
    """Encode and decode a scene (the codec's round trip), a chunk at a time in bounded memory.

    Example: [bold]splatfield reconstruct scene.ply recon.ply && splatfield compare scene.ply recon.ply[/bold]
    """
    from ..vae.files import reconstruct_file

    _check_destination(dst)
    codec = _codec(model, _scene_sh_degree(src), precision)
    info = _with_progress("reconstructing", reconstruct_file, codec, src, dst,
                          read_options=_frame_options(src, spz_frame, True),
                          write_options=_frame_options(dst, spz_frame, False), splat_range=_splat_range(splats))
    console.print(f"wrote {dst}: {info} ({codec.model_id})")


def _parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


@vae_app.command("train")
def train_cmd(
    out: Annotated[Path, typer.Option("--out", help="Run folder: config.json, log.csv, val.csv, checkpoints.")],
    config: Annotated[Path | None, typer.Option(help="TrainConfig JSON; options below override it.")] = None,
    model: Annotated[str | None, typer.Option(help="sfvae or param.")] = None,
    sh_degree: Annotated[int | None, typer.Option(help="SH degree of the training Gaussians.")] = None,
    loss: Annotated[str | None, typer.Option(help="w2, chamfer or none (param on theta only).")] = None,
    steps: Annotated[int | None, typer.Option(help="Optimiser steps.")] = None,
    batch_size: Annotated[int | None, typer.Option(help="Gaussians per step.")] = None,
    lr: Annotated[float | None, typer.Option(help="Peak learning rate (AdamW, cosine schedule).")] = None,
    beta: Annotated[float | None, typer.Option(help="KL weight.")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed: same seed, same run.")] = None,
    device: Annotated[str | None, typer.Option(help="auto, cpu or cuda.")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="Any other TrainConfig field, KEY=VALUE (JSON).")]
    = None,
    resume: Annotated[bool, typer.Option(help="Continue the run in --out if it has a checkpoint.")] = True,
    stop_after: Annotated[int | None, typer.Option(help="Stop (with a checkpoint) after this step.")] = None,
    nproc: Annotated[int, typer.Option(min=1, help="Processes to train on (data-parallel: each draws its share "
                                       "of the batch; gloo on CPU, NCCL on GPUs). torchrun works too.")] = 1,
) -> None:
    """Train an SF-VAE or parametric VAE on random Gaussians; resumable, deterministic under a seed.

    Example: [bold]splatfield vae train --out runs/sf0 --model sfvae --sh-degree 0 --loss chamfer --steps 3000
    --nproc 2[/bold]
    """
    from ..vae.train import TrainConfig, train

    fields = json.loads(config.read_text()) if config is not None else {}
    given = {"model": model, "sh_degree": sh_degree, "loss": loss, "steps": steps, "batch_size": batch_size,
             "lr": lr, "beta": beta, "seed": seed, "device": device}
    fields.update({k: v for k, v in given.items() if v is not None})
    for item in set_ or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise typer.BadParameter(f"--set expects KEY=VALUE, got {item!r}")
        fields[key.strip().replace("-", "_")] = _parse_value(value)
    try:
        cfg = TrainConfig.from_dict(fields)
    except (TypeError, ValueError) as e:
        raise typer.BadParameter(str(e)) from None
    path = train(cfg, out, resume=resume, progress=console.is_terminal, stop_after=stop_after, nproc=nproc)
    console.print(f"model: {path}")


@vae_app.command("eval")
def eval_cmd(
    scenes: Annotated[list[Path], typer.Argument(help="Scenes to evaluate (zero-shot).")],
    model: Annotated[list[str] | None, typer.Option("--model", help="Models to compare (repeatable); default: "
                     "the shipped SF-VAE and parametric model of each scene's SH degree.")] = None,
    views: Annotated[int, typer.Option(help="Orbit views per scene (as `compare`).")] = 8,
    width: Annotated[int, typer.Option(help="Render width.")] = 640,
    height: Annotated[int, typer.Option(help="Render height.")] = 480,
    cameras: CamerasOption = None,
    field_samples: Annotated[int, typer.Option(help="Gaussians per scene for the field W2 (random subset).")] = 2000,
    out: Annotated[Path | None, typer.Option(help="Write report.md and figures here.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the results as JSON.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Zero-shot evaluation: per-Gaussian field W2 and scene PSNR / SSIM / LPIPS, models side by side.

    Example: [bold]splatfield vae eval biker.compressed.ply --out reports/biker --json[/bold]
    """
    from ..vae.report import evaluate_scenes

    results = evaluate_scenes(
        [(p, _load(p, spz_frame)) for p in scenes], models=model, views=views, width=width, height=height,
        cameras_path=cameras, field_samples=field_samples, out_dir=out, console=console)
    if as_json:
        print(json.dumps(results, indent=1))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title="zero-shot reconstruction")
    for col in ("scene", "model", "field W2", "PSNR (dB)", "SSIM", "LPIPS", "SH R² DC", "SH R² 1-3", "s"):
        table.add_column(col, justify="right")
    for r in results["rows"]:
        r2 = {k: "-" if v != v else f"{v:.3f}" for k, v in r["sh_r2"].items()}  # NaN: a constant band
        table.add_row(r["scene"], r["model"], f"{r['field_w2']:.4g}", f"{r['psnr']:.2f}", f"{r['ssim']:.4f}",
                      f"{r['lpips']:.4f}", r2.get("dc", "-"), r2.get("rest", "-"), f"{r['seconds']:.0f}")
    Console().print(table)
    if out is not None:
        console.print(f"report: {out / 'report.md'}")
