"""`splatfield compress`: a scene into an .sfz file, with its size and measured fidelity."""

from __future__ import annotations

import json
import warnings
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from ..errors import SplatfieldWarning
from ._app import CamerasOption, SpzFrame, SpzFrameOption, _check_destination, _load, _progress, app, console


class PresetName(str, Enum):
    small = "small"
    balanced = "balanced"
    high = "high"


class CodecName(str, Enum):
    quantized = "quantized"
    latent = "latent"


@app.command()
def compress(
    src: Annotated[Path, typer.Argument(help="Input splat file (any format).")],
    dst: Annotated[Path, typer.Argument(help="Output .sfz file.")],
    preset: Annotated[PresetName, typer.Option(
        help="Fidelity target: small (38.5 dB), balanced (45.5 dB), high (62 dB); PSNR against the input on "
        "compare's default views, plus an LPIPS bound.")] = PresetName.balanced,
    target_psnr: Annotated[float | None, typer.Option(
        "--target-psnr", help="Smallest file whose decoded scene reaches this PSNR (dB) instead of a preset.")] = None,
    max_lpips: Annotated[float | None, typer.Option(
        "--max-lpips", help="With --target-psnr: also keep the mean LPIPS at or below this.")] = None,
    finetune: Annotated[int | None, typer.Option(
        help="Self-distillation steps after quantisation (through the renderer, against the input's renders); "
        "default 400 with --preset small, else 0.", min=0)] = None,
    cameras: CamerasOption = None,
    codec: Annotated[CodecName, typer.Option(
        help="quantized (the default) or latent (SF-VAE latents; see docs/COMPRESSION.md).")] = CodecName.quantized,
    as_json: Annotated[bool, typer.Option("--json", help="Print the figures as one JSON object.")] = False,
    spz_frame: SpzFrameOption = SpzFrame.rdf,
) -> None:
    """Compress a scene into .sfz; print its size, ratio to PLY and fidelity (PSNR / SSIM / LPIPS).

    Decompress with [bold]splatfield convert scene.sfz scene.ply[/bold].

    Example: [bold]splatfield compress scene.ply scene.sfz --preset small --json[/bold]
    """
    from ..compress.pipeline import compress as run
    from ..compress.pipeline import write
    from ..io.cameras import load_cameras

    if _check_destination(dst) != "sfz":
        raise typer.BadParameter(f"the output must be an .sfz file, got {dst.name}")
    if max_lpips is not None and target_psnr is None:
        raise typer.BadParameter("--max-lpips needs --target-psnr (each preset has its own LPIPS bound)")
    splats = _load(src, spz_frame)
    extra_cameras = load_cameras(cameras) if cameras is not None else []
    with _progress() as progress:
        task = progress.add_task("compressing", total=None)
        result = run(splats, preset=preset.value, target_psnr=target_psnr, max_lpips=max_lpips, finetune=finetune,
                     cameras=extra_cameras, codec_name=codec.value,
                     on_stage=lambda name: progress.update(task, description=name))
    write(result, str(dst))
    summary = result.summary()
    if summary["met_target"] is False:
        bound = f" and LPIPS <= {summary['max_lpips']}" if summary["max_lpips"] is not None else ""
        warnings.warn(f"the target ({summary['target_psnr']} dB{bound}) was not reached even at the highest "
                      f"quality; the file holds {summary['psnr']:.2f} dB, LPIPS {summary['lpips']:.4f}",
                      SplatfieldWarning, stacklevel=1)
    if as_json:
        print(json.dumps({"file": str(dst), **summary}, indent=1))
        return
    table = Table(title=f"{src.name} -> {dst.name}", show_header=False)
    table.add_row("bytes", f"{summary['bytes']:,}")
    table.add_row("bytes / splat", f"{summary['bytes_per_splat']:.2f} ({summary['kept_splats']:,} of "
                  f"{summary['splats']:,} splats kept)")
    table.add_row("ratio vs PLY", f"{summary['ratio_vs_ply']:.1f}x ({summary['ply_bytes']:,} bytes)")
    table.add_row("PSNR / SSIM / LPIPS", f"{summary['psnr']:.2f} dB / {summary['ssim']:.4f} / {summary['lpips']:.4f}")
    table.add_row("quality", f"{summary['quality']:.3f}")
    Console().print(table)
    console.print(f"wrote {dst}")
